//! The boat emulator (`sailmpc physics`): the 4-DOF model behind the MAVLink face of an ArduPilot
//! Rover flight controller on a sailboat, component 1, MAV_TYPE_SURFACE_BOAT.
//!
//! - [`vehicle`]: the socket-free emulated vehicle (model, servos, streams, sensors, clock).
//! - [`streams`]: which telemetry goes out, its defaults and groups: the face's table over the
//!   one scheduler, [`crate::protocol::streams`] (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM).
//! - [`sensors`]: seeded noise and the local-to-global position conversion.
//! - [`telemetry`]: the messages themselves, where SI units meet MAVLink's.
//! - [`params`]: the `SIM_*` parameters (slew limits, noise levels).
//! - [`server`]: TCP/UDP sockets and the clock, the only part that does I/O.
//! - [`json`]: the same boat behind the real ArduPilot firmware instead, as SITL's JSON
//!   physics backend (its own socket-free state machine and UDP edge).
//!
//! What the emulator shares with the flight controller and the companion lives below both, in
//! [`crate::protocol`]: the command decoder (`commands`) and the stream scheduler (`streams`),
//! the servo map and slew limits (`servo`), the SERVOn_FUNCTION rules and
//! the companion's MAV_CMD_USER_1 contract (`outputs`), the lockstep handshake (`lockstep`)
//! and NAMED_VALUE_FLOAT names (`named_value`).

pub mod json;
pub mod params;
pub mod sensors;
pub mod server;
pub mod streams;
pub mod telemetry;
pub mod vehicle;

pub use crate::protocol::lockstep::{Lockstep, Marker};
pub use server::{Server, TimeMode};
pub use vehicle::{Vehicle, VehicleConfig};
