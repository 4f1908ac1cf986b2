//! The companion: the program between a ground station and the boat's flight controller (the
//! built-in emulator or a real ArduPilot Rover), flying guidance and the MPC.
//!
//! - Vehicle side (component 191, MAV_TYPE_ONBOARD_CONTROLLER): [`estimator`] folds the
//!   vehicle's telemetry into the model's state and wind on the vehicle's clock;
//!   [`vehicle_link`] is the socket edge that connects, asks for streams, ticks the control
//!   loop (lockstep or real time) and sends the servo commands.
//! - GCS side (component 1, MAV_TYPE_SURFACE_BOAT, ArduPilot Rover's conventions):
//!   [`autopilot`] (arming, modes, mission execution), [`gcs`] (the mission, parameter and
//!   command microservices and the telemetry schedule, socket-free), [`gcs_link`] (the UDP
//!   socket with its peer table), [`gcs_signing`] (MAVLink 2 signing on that link: what passes,
//!   SETUP_SIGNING, the stored key and timestamps), [`telemetry`], [`streams`].
//! - [`run`] joins them: the control loop and the GCS task; [`persist`] keeps the mission and
//!   parameters across restarts, [`resume`] the mission progress (carrying on after a crash);
//!   [`tlog`] writes the telemetry log.

pub mod autopilot;
pub mod behind;
pub mod estimator;
pub mod failsafe;
pub mod follow;
pub mod gcs;
pub mod gcs_link;
pub mod gcs_signing;
pub mod persist;
pub mod resume;
pub mod routing;
pub mod rudder_watch;
pub mod run;
pub mod servo_gate;
pub mod streams;
pub mod summary;
pub mod telemetry;
pub mod tlog;
pub mod vehicle_link;
