//! The stored flight plan: [`MissionItem`], [`Mission`] and the rules an item must meet to be
//! sailed (commands, frames, coordinates, params), plus the conversions to and from the wire
//! items, so the server, the client and the WPL reader all validate the same way.

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavFrame, MavMissionResult, MavMissionType, MISSION_ITEM_DATA, MISSION_ITEM_INT_DATA,
};
use thiserror::Error;

use super::super::mission_commands::{has_location, needs_number, role};
use super::super::Address;

/// Scale of latitude and longitude in MISSION_ITEM_INT (degrees * 1e7).
pub(super) const E7: f64 = 1e7;
const LAT_LIMIT_E7: i32 = 900_000_000;
const LON_LIMIT_E7: i32 = 1_800_000_000;

// ---------------------------------------------------------------------------------------------
// The stored plan
// ---------------------------------------------------------------------------------------------

/// One mission item as stored; `x`/`y` are latitude/longitude in degE7 in global frames.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionItem {
    /// Position in the mission; 0 is home.
    pub seq: u16,
    /// Frame of `x`, `y`, `z`.
    pub frame: MavFrame,
    /// One of the commands of [`super::super::mission_commands::role`].
    pub command: MavCmd,
    /// The author's "current" mark; the server reports its own current item instead.
    pub current: bool,
    /// Whether to go on to the next item once this one is done.
    pub autocontinue: bool,
    /// Param 1 (NAV_WAYPOINT, NAV_LOITER_TIME: hold time in s; NAV_DELAY: delay in s).
    pub param1: f32,
    /// Param 2 (NAV_WAYPOINT: acceptance radius in m, 0 = the vehicle's default).
    pub param2: f32,
    /// Param 3 (pass radius or loiter radius).
    pub param3: f32,
    /// Param 4 (yaw; NaN = vehicle's choice).
    pub param4: f32,
    /// Latitude in degE7 (param 5).
    pub x: i32,
    /// Longitude in degE7 (param 6).
    pub y: i32,
    /// Altitude in m (param 7), ignored by a boat.
    pub z: f32,
}

/// MISSION_ITEM_INT or MISSION_ITEM from a [`MissionItem`]: the two messages have the same
/// fields but for the type of x and y, given here already converted.
macro_rules! wire_item {
    ($message:ident, $item:expr, $target:expr, $x:expr, $y:expr) => {
        $message {
            param1: $item.param1,
            param2: $item.param2,
            param3: $item.param3,
            param4: $item.param4,
            x: $x,
            y: $y,
            z: $item.z,
            seq: $item.seq,
            command: $item.command,
            target_system: $target.0,
            target_component: $target.1,
            frame: $item.frame,
            current: u8::from($item.current),
            autocontinue: u8::from($item.autocontinue),
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }
    };
}

impl MissionItem {
    /// A NAV_WAYPOINT at `lat_e7`, `lon_e7` with the default acceptance radius.
    pub fn waypoint(seq: u16, lat_e7: i32, lon_e7: i32) -> Self {
        MissionItem {
            seq,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            current: false,
            autocontinue: true,
            param1: 0.0,
            param2: 0.0,
            param3: 0.0,
            param4: 0.0,
            x: lat_e7,
            y: lon_e7,
            z: 0.0,
        }
    }

    /// Whether `x`/`y` hold a position the vehicle will sail to.
    pub fn has_position(&self) -> bool {
        role(self.command).is_some_and(|r| r.sails_to_position())
    }

    /// Checks the item is one this vehicle can sail; `Err` is the MAV_MISSION_RESULT to send.
    ///
    /// The commands are those ArduPilot stores ([`super::super::mission_commands`]). Items with a
    /// location need a global frame and coordinates in range; the others may have any frame,
    /// as in AP_Mission. NaN is allowed where MISSION_ITEM_INT lets it mean "use the default"
    /// (params the boat ignores, yaw), not in a hold time, delay or jump; infinity never means
    /// anything and is refused in every param.
    pub fn validate(&self) -> Result<(), MavMissionResult> {
        use MavMissionResult::*;
        if role(self.command).is_none() {
            return Err(MAV_MISSION_UNSUPPORTED);
        }
        let located = has_location(self.command);
        if located && !is_global(self.frame) {
            return Err(MAV_MISSION_UNSUPPORTED_FRAME);
        }
        let params = [
            (self.param1, MAV_MISSION_INVALID_PARAM1),
            (self.param2, MAV_MISSION_INVALID_PARAM2),
            (self.param3, MAV_MISSION_INVALID_PARAM3),
            (self.param4, MAV_MISSION_INVALID_PARAM4),
            (self.z, MAV_MISSION_INVALID_PARAM7),
        ];
        if let Some(&(_, result)) = params.iter().find(|(value, _)| value.is_infinite()) {
            return Err(result);
        }
        let (number1, number2) = needs_number(self.command);
        if number1 && self.param1.is_nan() {
            return Err(MAV_MISSION_INVALID_PARAM1);
        }
        if number2 && self.param2.is_nan() {
            return Err(MAV_MISSION_INVALID_PARAM2);
        }
        // Guidance uses the acceptance radius, so it must be a real distance.
        if self.command == MavCmd::MAV_CMD_NAV_WAYPOINT
            && !(self.param2.is_finite() && self.param2 >= 0.0)
        {
            return Err(MAV_MISSION_INVALID_PARAM2);
        }
        if located && !(-LAT_LIMIT_E7..=LAT_LIMIT_E7).contains(&self.x) {
            return Err(MAV_MISSION_INVALID_PARAM5_X);
        }
        if located && !(-LON_LIMIT_E7..=LON_LIMIT_E7).contains(&self.y) {
            return Err(MAV_MISSION_INVALID_PARAM6_Y);
        }
        Ok(())
    }

    /// The item as MISSION_ITEM_INT addressed to `target`.
    pub fn to_mavlink(&self, target: Address) -> MISSION_ITEM_INT_DATA {
        wire_item!(MISSION_ITEM_INT_DATA, self, target, self.x, self.y)
    }

    /// The item as the deprecated float MISSION_ITEM for `target`: degE7 become degrees in
    /// global frames, as AP_Mission's `convert_MISSION_ITEM_INT_to_MISSION_ITEM` (and the
    /// inverse of the conversion below).
    pub fn to_mavlink_float(&self, target: Address) -> MISSION_ITEM_DATA {
        let scale = if is_global(self.frame) { 1.0 / E7 } else { 1.0 };
        let degrees = |v: i32| (f64::from(v) * scale) as f32;
        wire_item!(
            MISSION_ITEM_DATA,
            self,
            target,
            degrees(self.x),
            degrees(self.y)
        )
    }
}

/// A [`MissionItem`] from MISSION_ITEM_INT or MISSION_ITEM, the inverse of `wire_item!`, with
/// x and y given already converted.
macro_rules! item_from_wire {
    ($m:expr, $x:expr, $y:expr) => {
        MissionItem {
            seq: $m.seq,
            frame: $m.frame,
            command: $m.command,
            current: $m.current != 0,
            autocontinue: $m.autocontinue != 0,
            param1: $m.param1,
            param2: $m.param2,
            param3: $m.param3,
            param4: $m.param4,
            x: $x,
            y: $y,
            z: $m.z,
        }
    };
}

impl From<&MISSION_ITEM_INT_DATA> for MissionItem {
    fn from(m: &MISSION_ITEM_INT_DATA) -> Self {
        item_from_wire!(m, m.x, m.y)
    }
}

/// The deprecated float item: degrees become degE7 in global frames. A coordinate that does
/// not fit becomes `i32::MAX`, which [`MissionItem::validate`] refuses for positional items.
impl From<&MISSION_ITEM_DATA> for MissionItem {
    fn from(m: &MISSION_ITEM_DATA) -> Self {
        let scale = if is_global(m.frame) { E7 } else { 1.0 };
        let fixed = |v: f32| to_fixed(f64::from(v) * scale).unwrap_or(i32::MAX);
        item_from_wire!(m, fixed(m.x), fixed(m.y))
    }
}

/// Rounds to an `i32`, or `None` when the value is not finite or does not fit.
pub(super) fn to_fixed(value: f64) -> Option<i32> {
    let rounded = value.round();
    let fits = rounded >= f64::from(i32::MIN) && rounded <= f64::from(i32::MAX);
    fits.then_some(rounded as i32)
}

/// Frames whose x/y are latitude/longitude.
fn is_global(frame: MavFrame) -> bool {
    matches!(
        frame,
        MavFrame::MAV_FRAME_GLOBAL
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_INT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    )
}

/// Why a mission was refused: the first bad item and the result that names the problem.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
#[error("mission item {seq} refused: {result:?}")]
pub struct InvalidItem {
    /// Seq of the offending item.
    pub seq: u16,
    /// What is wrong with it.
    pub result: MavMissionResult,
}

/// A flight plan: `items[0]` is home, `items[i].seq == i`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mission {
    /// The items in order, home first.
    pub items: Vec<MissionItem>,
}

impl Mission {
    /// A mission of these items (not validated; see [`Mission::validate`]).
    pub fn new(items: Vec<MissionItem>) -> Self {
        Mission { items }
    }

    /// Number of items, home included.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether there are no items at all, not even home.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Checks that seqs run 0, 1, 2, ... and that every item validates.
    pub fn validate(&self) -> Result<(), InvalidItem> {
        if self.items.len() > usize::from(u16::MAX) {
            let result = MavMissionResult::MAV_MISSION_NO_SPACE;
            return Err(InvalidItem {
                seq: u16::MAX,
                result,
            });
        }
        for (index, item) in self.items.iter().enumerate() {
            if usize::from(item.seq) != index {
                let result = MavMissionResult::MAV_MISSION_INVALID_SEQUENCE;
                return Err(InvalidItem {
                    seq: item.seq,
                    result,
                });
            }
            item.validate().map_err(|result| InvalidItem {
                seq: item.seq,
                result,
            })?;
        }
        Ok(())
    }

    /// The plan's opaque_id: an FNV-1a checksum of every item, never 0 ("ids unsupported").
    pub fn opaque_id(&self) -> u32 {
        let mut hash: u32 = 0x811c_9dc5;
        let mut feed = |bytes: &[u8]| {
            for &byte in bytes {
                hash = (hash ^ u32::from(byte)).wrapping_mul(0x0100_0193);
            }
        };
        for item in &self.items {
            feed(&item.seq.to_le_bytes());
            feed(&(item.command as u16).to_le_bytes());
            feed(&[item.frame as u8, u8::from(item.autocontinue)]);
            for value in [item.param1, item.param2, item.param3, item.param4, item.z] {
                feed(&value.to_bits().to_le_bytes());
            }
            feed(&item.x.to_le_bytes());
            feed(&item.y.to_le_bytes());
        }
        hash.max(1)
    }
}
