//! MAVLink microservices of the vehicle side as explicit state machines, and the conventions
//! the emulator, the flight controller and the companion share (servo map, output rules and
//! the servo contract, the lockstep handshake, NAMED_VALUE_FLOAT names). The command decoder
//! ([`commands`]) and the stream scheduler ([`streams`]) are the one copy of each for every
//! MAVLink face: the flight controller's and the boat physics'.
//!
//! Nothing here touches sockets, clocks or tasks: inputs are decoded messages with the sender's
//! `(system, component)` id and the time as `now_ms`, outputs are [`Outgoing`] messages for the
//! caller to frame and send. That keeps every protocol rule unit-testable without a network.

use mavlink::dialects::ardupilotmega::{MavMessage, MavSeverity, STATUSTEXT_DATA};

pub mod commands;
pub mod ftp;
pub mod lockstep;
pub mod mission;
pub mod mission_client;
pub mod mission_commands;
pub mod mission_sequence;
pub mod mission_upload;
pub mod named_value;
pub mod outputs;
pub mod param_pack;
pub mod params;
pub mod servo;
pub mod streams;
pub mod text_limit;
pub use crate::params::parm_file;

/// A MAVLink `(system id, component id)` pair.
pub type Address = (u8, u8);

/// Target of messages meant for everyone on the link.
pub const BROADCAST: Address = (0, 0);

/// A message to send, and to whom; the caller fills the MAVLink header with its own ids.
#[derive(Debug, Clone, PartialEq)]
pub struct Outgoing {
    /// Receiver of the message; [`BROADCAST`] for all.
    pub target: Address,
    /// The message itself.
    pub msg: MavMessage,
}

impl Outgoing {
    /// A message for `target`.
    pub fn to(target: Address, msg: MavMessage) -> Self {
        Outgoing { target, msg }
    }

    /// A message for everyone on the link.
    pub fn broadcast(msg: MavMessage) -> Self {
        Outgoing::to(BROADCAST, msg)
    }
}

/// Whether a message with these target fields is meant for `own` (0 is the wildcard).
pub(crate) fn addressed_to(own: Address, target_system: u8, target_component: u8) -> bool {
    (target_system == 0 || target_system == own.0)
        && (target_component == 0 || target_component == own.1)
}

/// A STATUSTEXT for everyone, cut to the 50 bytes the message holds.
pub(crate) fn status_text(severity: MavSeverity, text: &str) -> Outgoing {
    let mut end = text.len().min(50);
    // Cutting inside a UTF-8 sequence would leave the GCS an invalid string.
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    Outgoing::broadcast(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: text[..end].into(),
        id: 0,
        chunk_seq: 0,
    }))
}
