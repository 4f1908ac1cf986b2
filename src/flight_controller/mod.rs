//! The flight controller's role (ArduPilot Rover's, system 1 component 1): what `sailmpc sim`
//! runs in front of the physics, and `sailmpc companion` (without `--behind-fc`) in front of
//! `sailmpc physics`. It owns the mission, the modes and arming, the failsafes, persistence, the
//! ground-station link with its signing, and (with a companion port) the routing to the
//! companion and the gate on the companion's servo pulses.
//!
//! - [`run`] joins them: the control loop on the vehicle's clock (`control_loop`) and the GCS
//!   task on the wall clock (`gcs_task`), sharing the [`crate::autopilot::Autopilot`] and the GCS session
//!   behind one lock (`shared`); `companion_port` waits for the companion in lockstep and lays
//!   its pulses over the outputs, `status_line` is the live line on stderr.
//! - [`gcs`] is the ground-station session, socket-free (mission, parameter and command
//!   microservices and the telemetry schedule); [`telemetry`] builds its messages and
//!   [`streams`] schedules them; [`gcs_link`] is the UDP socket with its peer table;
//!   [`gcs_signing`] MAVLink 2 signing on that link (what passes, SETUP_SIGNING, the stored key
//!   and timestamps).
//! - [`routing`] forwards between the ground-station link and the companion port as
//!   ArduPilot's `MAVLink_routing` does; [`servo_gate`] lays the companion's MAV_CMD_USER_1
//!   pulses over the flight controller's outputs only while armed in AUTO.
//! - [`persist`] keeps the mission and parameters across restarts, [`resume`] the mission
//!   progress (carrying on after a crash); [`summary`]
//!   writes a run's track and report, [`outcome`] says how a run ended and why a mission did
//!   not complete.
//!
//! It reaches the physics (or any vehicle stand-in) through [`crate::vehicle_link`]; it never
//! imports [`crate::companion`].

mod companion_port;
mod control_loop;
pub mod gcs;
pub mod gcs_link;
pub mod gcs_signing;
mod gcs_task;
pub mod outcome;
pub mod persist;
pub mod resume;
pub mod routing;
pub mod run;
pub mod servo_gate;
mod shared;
mod status_line;
pub mod streams;
pub mod summary;
pub mod telemetry;
