//! ArduPilot Rover's real SITL firmware as the flight controller (`sailmpc sim --ardupilot`):
//! the firmware on our boat physics through its JSON backend, a ground station that uploads the
//! mission, arms and starts it, and the companion behind it, as on a boat.
//!
//! - [`process`]: the firmware binary, its working folder, its ports, the child process.
//! - [`gcs`]: the ground station as a socket-free state machine on the firmware's clock.

pub mod gcs;
pub mod metrics;
pub mod process;
pub mod report;
pub mod run;
