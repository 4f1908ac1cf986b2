//! The boat emulator (`sailmpc sitl`): the 4-DOF model behind the MAVLink face of an ArduPilot
//! Rover flight controller on a sailboat, component 1, MAV_TYPE_SURFACE_BOAT.
//!
//! - [`vehicle`]: the socket-free emulated vehicle (model, servos, streams, sensors, clock).
//! - [`servo`]: SERVO1 rudder / SERVO4 mainsail PWM mapping and slew limits.
//! - [`streams`]: which telemetry goes out how often (SET_MESSAGE_INTERVAL,
//!   REQUEST_DATA_STREAM).
//! - [`sensors`]: seeded noise and the local-to-global position conversion.
//! - [`telemetry`]: the messages themselves, where SI units meet MAVLink's.
//! - [`outputs`]: SERVOn_FUNCTION rules (DO_SET_SERVO) and the companion's MAV_CMD_USER_1.
//! - [`params`]: the `SIM_*` parameters (slew limits, noise levels), SERVOn_FUNCTION and
//!   SYSID_MYGCS.
//! - [`lockstep`]: the handshake that makes runs deterministic and CPU-bound.
//! - [`server`]: TCP/UDP sockets and the clock, the only part that does I/O.

pub mod lockstep;
pub mod outputs;
pub mod params;
pub mod sensors;
pub mod server;
pub mod servo;
pub mod streams;
pub mod telemetry;
pub mod vehicle;

pub use lockstep::{Lockstep, Marker};
pub use server::{Server, TimeMode};
pub use vehicle::{Vehicle, VehicleConfig};
