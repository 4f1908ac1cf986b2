//! MAVLink transport pieces shared by every socket edge: endpoint strings and their opening,
//! the table of peers behind an endpoint, framing, MAVLink 2 message signing, the `.tlog`
//! record, and the size bound of every output file (LOG_FILE_MAX_MB).
//!
//! The `mavlink` crate is used for framing only (its `udpin` mixes peers and answers whoever
//! sent last), so each edge owns its sockets, opens them with [`Endpoint::bind`] or
//! [`Endpoint::connect`], and feeds what it reads through a [`PeerTable`] (a decoder per peer,
//! the rules for who is one, where replies go).

pub mod capped;
pub mod endpoint;
pub mod framing;
pub mod peers;
pub mod signing;
pub mod tlog;

pub use capped::{CappedFile, Full, LOG_FILE_MAX_MB};
pub use endpoint::{nodelay, Bound, Endpoint};
pub use framing::{Decoder, Frame, Framer, RawFrame};
pub use peers::{Match, PeerRules, PeerTable, Received, Routing, Unknown};
pub use tlog::Tlog;
