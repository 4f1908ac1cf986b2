//! The companion: the program that sits between a ground station and the boat's flight
//! controller (or the built-in emulator), flying guidance and the MPC.

pub mod autopilot;
pub mod gcs;
pub mod gcs_link;
pub mod persist;
pub mod streams;
pub mod telemetry;
pub mod tlog;
