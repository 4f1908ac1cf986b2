//! The companion: component 191 behind the boat's flight controller (`sim`'s or ArduPilot
//! Rover), sailing the flight controller's current leg with LOS and the MPC while it lets it.
//!
//! - [`behind`] is the loop (`sailmpc companion --behind-fc`): the vehicle link to the flight
//!   controller, its parameter server as component 191, the mission download.
//! - [`follow`] holds the rules, socket-free: when the companion may command, which leg it
//!   sails, what it says when it stands by.
//! - [`rudder_watch`] hands control back when the rudder goes stop to stop.
//!
//! It reads the flight controller through [`crate::vehicle_link`] and mirrors it into an
//! [`crate::autopilot::Autopilot`]; it never imports [`crate::flight_controller`].

pub mod behind;
pub mod follow;
pub mod rudder_watch;
