//! MAVLink transport pieces shared by every socket edge: endpoint strings, framing and
//! MAVLink 2 message signing.
//!
//! The `mavlink` crate is used for framing only (its `udpin` mixes peers and answers whoever
//! sent last), so each server owns its sockets and feeds bytes through
//! [`framing::Decoder`].

pub mod endpoint;
pub mod framing;
pub mod signing;

pub use endpoint::Endpoint;
pub use framing::{Decoder, Frame, Framer, RawFrame};
