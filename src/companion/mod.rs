//! The companion computer's side of the boat: everything between the sailing controller and
//! the flight controller (the built-in emulator or a real ArduPilot Rover).
//!
//! On the vehicle link the companion is component 191 (MAV_COMP_ID_ONBOARD_COMPUTER),
//! HEARTBEAT type MAV_TYPE_ONBOARD_CONTROLLER, autopilot MAV_AUTOPILOT_INVALID.
//!
//! - [`estimator`]: pure code folding the vehicle's telemetry into the model's state and wind
//!   ([`estimator::VehicleView`]), on the vehicle's clock.
//! - [`vehicle_link`]: the socket edge (tokio): connect, ask for streams, tick the control
//!   loop on the vehicle's clock (lockstep or real time), send servo commands, tap the raw
//!   frames for a `.tlog`.

pub mod estimator;
pub mod vehicle_link;
