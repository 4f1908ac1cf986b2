//! Mission protocol, vehicle side: the flight plan (mission type 0) a GCS uploads and downloads.
//!
//! [`MissionServer`] follows <https://mavlink.io/en/services/mission.html> with ArduPilot's
//! conventions (seq 0 is home). [`Mission`] and [`MissionItem`] are the stored plan, which also
//! reads and writes QGC WPL 110 files. Choices where the spec leaves room:
//!
//! - Upload timeouts are the spec's recommendation, the defaults of [`MissionConfig`]: 1500 ms
//!   for item 0, 250 ms for each later item, 5 re-requests, then MISSION_ACK
//!   OPERATION_CANCELLED. (ArduPilot re-requests after 1 s and gives up after 8 s; raise the
//!   values for slow radios.)
//! - The spec says an out-of-sequence item is dropped and the expected one re-requested, and that
//!   this is not an error, so no INVALID_SEQUENCE NACK (ArduPilot sends one; but the spec makes
//!   every NACK final, so a GCS may well abort on it).
//!   An item *ahead* of the expected seq is re-requested at once (counted as a retry). An item
//!   *behind* it is a stale duplicate and ignored: answering it would double every later
//!   request once a re-request crossed an item in flight. A repeated *final* item is answered
//!   with the ACK again, as the partner evidently lost it.
//! - The old mission stays until the last item arrived and validated; any refusal keeps it.
//! - Downloads are answered for any seq in any order. A download blocks changes by *other*
//!   partners, and ends with the GCS's ACK, once every item was sent (MAVProxy sends no ACK) or
//!   after `download_idle_ms` of silence, so it cannot block anyone for long.
//! - opaque_id is a checksum of the plan, never 0, so an unchanged plan keeps its id across
//!   reboots and a GCS need not upload it again.
//! - Unknown MAV_CMD or MAV_FRAME numbers never reach this code: the `mavlink` crate refuses to
//!   decode such messages, so the GCS sees a timeout rather than UNSUPPORTED for them.
//! - The commands a plan may hold are ArduPilot's ([`super::mission_commands`]).
//! - Fence and rally plans are empty (see `is_fence_or_rally`); a MISSION_REQUEST gets a float
//!   MISSION_ITEM; a lone item with current = 2 is a GUIDED target, current = 3 an altitude
//!   change, as in ArduPilot's GCS_MAVLINK::handle_mission_item.

// The spec requires serving MISSION_ITEM, MISSION_REQUEST, MISSION_SET_CURRENT and the _INT
// frames that the crate marks deprecated: GCSs still send them.
#![allow(deprecated)]
mod download;
mod messages;
mod plan;
mod server;
mod upload;
mod wpl;

pub(super) use messages::{ack_mission, request};
pub use plan::{InvalidItem, Mission, MissionItem};
pub use server::{MissionConfig, MissionEvent, MissionMode, MissionServer, SeqOutOfRange};
pub use wpl::WplError;

#[cfg(test)]
mod tests;
