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

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType, MavResult, MavSeverity,
    MissionState, MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_CURRENT_DATA, MISSION_ITEM_DATA,
    MISSION_ITEM_INT_DATA, MISSION_ITEM_REACHED_DATA, MISSION_REQUEST_INT_DATA,
};
use thiserror::Error;

use super::mission_commands::{has_location, needs_number, role};
use super::{addressed_to, status_text, Address, Outgoing};

/// Scale of latitude and longitude in MISSION_ITEM_INT (degrees * 1e7).
const E7: f64 = 1e7;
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
    /// One of the commands of [`super::mission_commands::role`].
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
    /// The commands are those ArduPilot stores ([`super::mission_commands`]). Items with a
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

impl From<&MISSION_ITEM_INT_DATA> for MissionItem {
    fn from(m: &MISSION_ITEM_INT_DATA) -> Self {
        MissionItem {
            seq: m.seq,
            frame: m.frame,
            command: m.command,
            current: m.current != 0,
            autocontinue: m.autocontinue != 0,
            param1: m.param1,
            param2: m.param2,
            param3: m.param3,
            param4: m.param4,
            x: m.x,
            y: m.y,
            z: m.z,
        }
    }
}

/// The deprecated float item: degrees become degE7 in global frames. A coordinate that does
/// not fit becomes `i32::MAX`, which [`MissionItem::validate`] refuses for positional items.
impl From<&MISSION_ITEM_DATA> for MissionItem {
    fn from(m: &MISSION_ITEM_DATA) -> Self {
        let scale = if is_global(m.frame) { E7 } else { 1.0 };
        MissionItem {
            seq: m.seq,
            frame: m.frame,
            command: m.command,
            current: m.current != 0,
            autocontinue: m.autocontinue != 0,
            param1: m.param1,
            param2: m.param2,
            param3: m.param3,
            param4: m.param4,
            x: to_fixed(f64::from(m.x) * scale).unwrap_or(i32::MAX),
            y: to_fixed(f64::from(m.y) * scale).unwrap_or(i32::MAX),
            z: m.z,
        }
    }
}

/// Rounds to an `i32`, or `None` when the value is not finite or does not fit.
fn to_fixed(value: f64) -> Option<i32> {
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

// ---------------------------------------------------------------------------------------------
// QGC WPL 110 files
// ---------------------------------------------------------------------------------------------

const WPL_HEADER: &str = "QGC WPL 110";
const WPL_FIELDS: [&str; 12] = [
    "seq",
    "current",
    "frame",
    "command",
    "param1",
    "param2",
    "param3",
    "param4",
    "lat",
    "lon",
    "alt",
    "autocontinue",
];

/// A QGC WPL 110 file that could not be read, naming the 1-based line and the field.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum WplError {
    /// The first line is not `QGC WPL 110`.
    #[error("line 1: expected the header `{WPL_HEADER}`, found `{0}`")]
    Header(String),
    /// A line without the 12 fields of an item.
    #[error("line {line}: expected 12 fields, found {found}")]
    FieldCount {
        /// Line number.
        line: usize,
        /// Fields found on it.
        found: usize,
    },
    /// A field that does not parse or holds something the vehicle cannot sail.
    #[error("line {line}, field {field}: {reason}")]
    Field {
        /// Line number.
        line: usize,
        /// Field name as in the format: seq, current, frame, command, param1..4, lat, lon, alt,
        /// autocontinue.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
}

impl Mission {
    /// Reads a QGC WPL 110 file; only missions that pass [`Mission::validate`] are returned.
    pub fn from_wpl(text: &str) -> Result<Self, WplError> {
        let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
        match lines.next() {
            Some((_, WPL_HEADER)) => {}
            other => return Err(WplError::Header(other.map_or("", |(_, l)| l).to_string())),
        }
        let mut items = Vec::new();
        for (line, text) in lines.filter(|(_, text)| !text.is_empty()) {
            let item = parse_wpl_line(line, text)?;
            if usize::from(item.seq) != items.len() {
                let reason = format!("expected {}, found {}", items.len(), item.seq);
                return Err(WplError::Field {
                    line,
                    field: "seq",
                    reason,
                });
            }
            item.validate().map_err(|result| WplError::Field {
                line,
                field: field_of(result),
                reason: format!("refused as {result:?}"),
            })?;
            items.push(item);
        }
        Ok(Mission { items })
    }

    /// Writes the mission as a QGC WPL 110 file that [`Mission::from_wpl`] reads back exactly.
    pub fn to_wpl(&self) -> String {
        let mut out = format!("{WPL_HEADER}\n");
        for it in &self.items {
            // `{}` prints the shortest text that parses back to the same f32; seven decimals
            // hold a degE7 coordinate exactly.
            out.push_str(&format!(
                "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{:.7}\t{:.7}\t{}\t{}\n",
                it.seq,
                u8::from(it.current),
                it.frame as u8,
                it.command as u16,
                it.param1,
                it.param2,
                it.param3,
                it.param4,
                f64::from(it.x) / E7,
                f64::from(it.y) / E7,
                it.z,
                u8::from(it.autocontinue),
            ));
        }
        out
    }
}

/// One item line: fields separated by tabs (QGC) or any whitespace (hand edits).
fn parse_wpl_line(line: usize, text: &str) -> Result<MissionItem, WplError> {
    let fields: Vec<&str> = text.split_whitespace().collect();
    if fields.len() != WPL_FIELDS.len() {
        return Err(WplError::FieldCount {
            line,
            found: fields.len(),
        });
    }
    let bad = |index: usize, reason: String| WplError::Field {
        line,
        field: WPL_FIELDS[index],
        reason,
    };
    let number = |index: usize| -> Result<f64, WplError> {
        fields[index]
            .parse::<f64>()
            .map_err(|_| bad(index, format!("`{}` is not a number", fields[index])))
    };
    let integer = |index: usize| -> Result<u16, WplError> {
        fields[index].parse::<u16>().map_err(|_| {
            bad(
                index,
                format!("`{}` is not an integer 0-65535", fields[index]),
            )
        })
    };
    let flag = |index: usize| -> Result<bool, WplError> {
        match fields[index] {
            "0" => Ok(false),
            "1" => Ok(true),
            other => Err(bad(index, format!("`{other}` is not 0 or 1"))),
        }
    };
    let degrees = |index: usize| -> Result<i32, WplError> {
        to_fixed(number(index)? * E7)
            .ok_or_else(|| bad(index, format!("`{}` is out of range", fields[index])))
    };
    let frame_number = integer(2)?;
    let frame = supported_frame(frame_number)
        .ok_or_else(|| bad(2, format!("frame {frame_number} is not supported")))?;
    let command_number = integer(3)?;
    let command = supported_command(command_number)
        .ok_or_else(|| bad(3, format!("command {command_number} is not supported")))?;
    // f32 is the precision of the wire format; the cast rounds to nearest.
    Ok(MissionItem {
        seq: integer(0)?,
        current: flag(1)?,
        frame,
        command,
        param1: number(4)? as f32,
        param2: number(5)? as f32,
        param3: number(6)? as f32,
        param4: number(7)? as f32,
        x: degrees(8)?,
        y: degrees(9)?,
        z: number(10)? as f32,
        autocontinue: flag(11)?,
    })
}

/// The frame with this number, if the vehicle accepts it anywhere.
fn supported_frame(number: u16) -> Option<MavFrame> {
    [
        MavFrame::MAV_FRAME_GLOBAL,
        MavFrame::MAV_FRAME_MISSION,
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        MavFrame::MAV_FRAME_GLOBAL_INT,
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    ]
    .into_iter()
    .find(|frame| *frame as u16 == number)
}

/// The command with this number, if a mission may hold it.
fn supported_command(number: u16) -> Option<MavCmd> {
    super::mission_commands::by_number(number)
}

/// The WPL field a validation result points at.
fn field_of(result: MavMissionResult) -> &'static str {
    use MavMissionResult::*;
    match result {
        MAV_MISSION_UNSUPPORTED => "command",
        MAV_MISSION_UNSUPPORTED_FRAME => "frame",
        MAV_MISSION_INVALID_PARAM1 => "param1",
        MAV_MISSION_INVALID_PARAM2 => "param2",
        MAV_MISSION_INVALID_PARAM3 => "param3",
        MAV_MISSION_INVALID_PARAM4 => "param4",
        MAV_MISSION_INVALID_PARAM5_X => "lat",
        MAV_MISSION_INVALID_PARAM6_Y => "lon",
        MAV_MISSION_INVALID_PARAM7 => "alt",
        _ => "seq",
    }
}

// ---------------------------------------------------------------------------------------------
// The protocol
// ---------------------------------------------------------------------------------------------

/// Timeouts and limits of the mission protocol; the defaults are the spec's recommendation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MissionConfig {
    /// Wait for item 0 after MISSION_COUNT before asking again (1500 ms).
    pub first_item_timeout_ms: u64,
    /// Wait for each later item before asking again (250 ms).
    pub item_timeout_ms: u64,
    /// Requests repeated for one item before the upload is cancelled (5).
    pub max_retries: u8,
    /// Silence after which a download stops blocking other partners (3000 ms: two of a
    /// GCS's 1500 ms re-requests).
    pub download_idle_ms: u64,
    /// Largest upload accepted, home included; more is refused with NO_SPACE.
    pub max_items: u16,
}

impl Default for MissionConfig {
    fn default() -> Self {
        MissionConfig {
            first_item_timeout_ms: 1500,
            item_timeout_ms: 250,
            max_retries: 5,
            download_idle_ms: 3000,
            max_items: 2000,
        }
    }
}

impl MissionConfig {
    fn timeout_for(&self, seq: u16) -> u64 {
        if seq == 0 {
            self.first_item_timeout_ms
        } else {
            self.item_timeout_ms
        }
    }
}

/// MISSION_CURRENT.mission_mode: whether the vehicle is in a mode that runs the mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MissionMode {
    /// Not known.
    #[default]
    Unknown = 0,
    /// In a mission mode (AUTO).
    InMissionMode = 1,
    /// Not in a mission mode; the mission is suspended.
    Suspended = 2,
}

/// Something the vehicle must act on after the server handled a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionEvent {
    /// The mission was replaced or cleared by a GCS: persist it and re-plan.
    Changed,
    /// A GCS chose the item to head for; `reset` asks to restart the mission from there.
    CurrentSet {
        /// The item now current.
        seq: u16,
        /// Whether the mission restarts (seq 0, or DO_SET_MISSION_CURRENT param2 = 1).
        reset: bool,
    },
    /// A "go to here" item (current = 2): sail to this point if in GUIDED, and answer
    /// `partner` with [`MissionServer::guided_ack`].
    GoTo {
        /// Who asked, for the ACK.
        partner: Address,
        /// Latitude, degE7.
        lat_e7: i32,
        /// Longitude, degE7.
        lon_e7: i32,
    },
}

/// A seq that names no item the vehicle can head for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("mission seq {seq} out of range ({len} items)")]
pub struct SeqOutOfRange {
    /// The seq asked for.
    pub seq: u16,
    /// Items in the mission, home included.
    pub len: usize,
}

/// An upload in progress: the partner's items so far and when to ask again.
#[derive(Debug)]
struct Upload {
    partner: Address,
    count: u16,
    items: Vec<MissionItem>,
    retries: u8,
    deadline_ms: u64,
}

impl Upload {
    fn next_seq(&self) -> u16 {
        // Below `count`, a u16, so the cast is exact.
        self.items.len() as u16
    }
}

/// A download in progress: how many items the partner still lacks, and when it goes stale.
#[derive(Debug)]
struct Download {
    partner: Address,
    sent: Vec<bool>,
    missing: usize,
    idle_deadline_ms: u64,
}

/// The vehicle's side of the mission protocol, holding the stored mission.
#[derive(Debug)]
pub struct MissionServer {
    own: Address,
    config: MissionConfig,
    mission: Mission,
    opaque_id: u32,
    current_seq: u16,
    state: MissionState,
    mode: MissionMode,
    upload: Option<Upload>,
    downloads: Vec<Download>,
    /// Partner and final seq of the last completed upload, to re-ACK a repeated final item.
    last_upload: Option<(Address, u16)>,
    events: Vec<MissionEvent>,
    /// Whether the hint to use MISSION_REQUEST_INT went out already (once, as ArduPilot).
    float_request_warned: bool,
}

impl MissionServer {
    /// A server for the vehicle `own`, with an empty mission and the default config.
    pub fn new(own: Address) -> Self {
        let mission = Mission::default();
        MissionServer {
            own,
            config: MissionConfig::default(),
            opaque_id: mission.opaque_id(),
            mission,
            current_seq: 0,
            state: MissionState::MISSION_STATE_UNKNOWN,
            mode: MissionMode::Unknown,
            upload: None,
            downloads: Vec::new(),
            last_upload: None,
            events: Vec::new(),
            float_request_warned: false,
        }
    }

    /// The same server with other timeouts and limits.
    pub fn with_config(mut self, config: MissionConfig) -> Self {
        self.config = config;
        self
    }

    /// The stored mission.
    pub fn mission(&self) -> &Mission {
        &self.mission
    }

    /// The stored mission's opaque_id, as sent in MISSION_ACK, MISSION_COUNT, MISSION_CURRENT.
    pub fn opaque_id(&self) -> u32 {
        self.opaque_id
    }

    /// The item the vehicle heads for (0 when there is no mission).
    pub fn current_seq(&self) -> u16 {
        self.current_seq
    }

    /// Whether an upload is under way.
    pub fn is_uploading(&self) -> bool {
        self.upload.is_some()
    }

    /// Installs a mission from storage or a file; an invalid one is refused and the old kept.
    pub fn set_mission(&mut self, mission: Mission) -> Result<(), InvalidItem> {
        mission.validate()?;
        self.replace(mission);
        Ok(())
    }

    /// Records what guidance is doing, for MISSION_CURRENT.
    pub fn set_status(&mut self, state: MissionState, mode: MissionMode) {
        self.state = state;
        self.mode = mode;
    }

    /// Events since the last call, oldest first.
    pub fn take_events(&mut self) -> Vec<MissionEvent> {
        std::mem::take(&mut self.events)
    }

    /// MISSION_CURRENT as streamed at 1 Hz and broadcast whenever the current item changes.
    pub fn mission_current(&self) -> Outgoing {
        let has_items = self.mission.len() > 1;
        Outgoing::broadcast(MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: self.current_seq,
            // Home is not counted, so the last item's seq equals total.
            total: if has_items {
                (self.mission.len() - 1) as u16
            } else {
                u16::MAX
            },
            mission_state: if has_items {
                self.state
            } else {
                MissionState::MISSION_STATE_NO_MISSION
            },
            mission_mode: self.mode as u8,
            mission_id: self.opaque_id,
            fence_id: 0,
            rally_points_id: 0,
        }))
    }

    /// MISSION_ITEM_REACHED for everyone, sent by guidance on each arrival.
    pub fn item_reached(seq: u16) -> Outgoing {
        Outgoing::broadcast(MavMessage::MISSION_ITEM_REACHED(
            MISSION_ITEM_REACHED_DATA { seq },
        ))
    }

    /// Makes `seq` current (guidance advancing) and returns the MISSION_CURRENT to broadcast;
    /// seq 0 means item 1, as in ArduPilot. Queues no event: the caller knows.
    pub fn set_current(&mut self, seq: u16) -> Result<Outgoing, SeqOutOfRange> {
        let (seq, _) = self.resolve(seq)?;
        self.current_seq = seq;
        Ok(self.mission_current())
    }

    /// Carries out MAV_CMD_DO_SET_MISSION_CURRENT (param1: seq or -1 for the current one,
    /// param2: 1 to reset): `Ok` is the MISSION_CURRENT to broadcast, `Err` the COMMAND_ACK
    /// result (DENIED for malformed params, FAILED for a seq out of range, as the spec says).
    pub fn do_set_mission_current(
        &mut self,
        param1: f32,
        param2: f32,
    ) -> Result<Outgoing, MavResult> {
        let reset = match param2 {
            0.0 => false,
            1.0 => true,
            _ => return Err(MavResult::MAV_RESULT_DENIED),
        };
        let seq = if param1 == -1.0 {
            self.current_seq
        } else if param1 >= 0.0 && param1.fract() == 0.0 {
            // Saturates above u16::MAX, which is out of range anyway.
            param1 as u16
        } else {
            return Err(MavResult::MAV_RESULT_DENIED);
        };
        let (seq, restart) = self
            .resolve(seq)
            .map_err(|_| MavResult::MAV_RESULT_FAILED)?;
        self.current_seq = seq;
        let reset = reset || restart;
        self.events.push(MissionEvent::CurrentSet { seq, reset });
        Ok(self.mission_current())
    }

    /// Answers one message; anything that is not a mission message for us yields nothing.
    pub fn handle(&mut self, now_ms: u64, from: Address, msg: &MavMessage) -> Vec<Outgoing> {
        self.expire_downloads(now_ms);
        let own = self.own;
        let for_us = |system, component| addressed_to(own, system, component);
        match msg {
            MavMessage::MISSION_COUNT(m) if for_us(m.target_system, m.target_component) => {
                self.on_count(now_ms, from, m.count, m.mission_type)
            }
            MavMessage::MISSION_ITEM_INT(m) if for_us(m.target_system, m.target_component) => {
                let item = MissionItem::from(m);
                self.on_item(now_ms, from, m.mission_type, m.current, item)
            }
            MavMessage::MISSION_ITEM(m) if for_us(m.target_system, m.target_component) => {
                let item = MissionItem::from(m);
                self.on_item(now_ms, from, m.mission_type, m.current, item)
            }
            MavMessage::MISSION_REQUEST_LIST(m) if for_us(m.target_system, m.target_component) => {
                self.on_request_list(now_ms, from, m.mission_type)
            }
            MavMessage::MISSION_REQUEST_INT(m) if for_us(m.target_system, m.target_component) => {
                self.on_request(now_ms, from, m.seq, m.mission_type, false)
            }
            MavMessage::MISSION_REQUEST(m) if for_us(m.target_system, m.target_component) => {
                self.on_request(now_ms, from, m.seq, m.mission_type, true)
            }
            MavMessage::MISSION_ACK(m) if for_us(m.target_system, m.target_component) => {
                self.on_ack(from, m.mission_type)
            }
            MavMessage::MISSION_CLEAR_ALL(m) if for_us(m.target_system, m.target_component) => {
                self.on_clear_all(from, m.mission_type)
            }
            MavMessage::MISSION_SET_CURRENT(m) if for_us(m.target_system, m.target_component) => {
                self.on_set_current(m.seq)
            }
            _ => Vec::new(),
        }
    }

    /// An item from `from` that the MAVLink layer could not even decode (a command or frame
    /// number unknown to the dialect): when it is the one the upload expects, the upload ends
    /// with `result` and the old mission stays, as for an item that decodes but is refused.
    pub fn refuse_item(
        &mut self,
        from: Address,
        seq: u16,
        result: MavMissionResult,
    ) -> Vec<Outgoing> {
        match &self.upload {
            Some(u) if u.partner == from && u.next_seq() == seq => {
                self.upload = None;
                vec![ack_mission(from, result)]
            }
            _ => Vec::new(),
        }
    }

    /// Asks again for overdue items, cancels exhausted uploads, forgets stale downloads.
    pub fn poll(&mut self, now_ms: u64) -> Vec<Outgoing> {
        self.expire_downloads(now_ms);
        match &self.upload {
            Some(upload) if now_ms >= upload.deadline_ms => self.rerequest(now_ms),
            _ => Vec::new(),
        }
    }

    fn on_count(
        &mut self,
        now_ms: u64,
        from: Address,
        count: u16,
        mission_type: MavMissionType,
    ) -> Vec<Outgoing> {
        use MavMissionResult::*;
        if is_fence_or_rally(mission_type) {
            // An empty plan is what this vehicle holds; an empty upload changes nothing.
            let result = if count == 0 {
                MAV_MISSION_ACCEPTED
            } else {
                MAV_MISSION_UNSUPPORTED
            };
            return vec![ack(from, result, mission_type, 0)];
        }
        if mission_type != MavMissionType::MAV_MISSION_TYPE_MISSION {
            return vec![ack(from, MAV_MISSION_UNSUPPORTED, mission_type, 0)];
        }
        if self.busy_for(from) {
            return vec![ack_mission(from, MAV_MISSION_DENIED)];
        }
        // A partner that starts uploading is done downloading; a repeated COUNT restarts, and
        // a refused one still ends the partner's previous upload, as every error does.
        self.downloads.retain(|d| d.partner != from);
        self.upload = None;
        if count > self.config.max_items {
            return vec![ack_mission(from, MAV_MISSION_NO_SPACE)];
        }
        if count == 0 {
            return self.accept(from, Mission::default());
        }
        self.upload = Some(Upload {
            partner: from,
            count,
            items: Vec::with_capacity(usize::from(count)),
            retries: 0,
            deadline_ms: now_ms + self.config.timeout_for(0),
        });
        vec![request(from, 0)]
    }

    fn on_item(
        &mut self,
        now_ms: u64,
        from: Address,
        mission_type: MavMissionType,
        current: u8,
        item: MissionItem,
    ) -> Vec<Outgoing> {
        use MavMissionResult::*;
        let is_mission = mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION;
        if is_mission && matches!(current, 2 | 3) {
            return self.on_guided_item(from, current, &item);
        }
        if !is_mission {
            return vec![ack(from, MAV_MISSION_UNSUPPORTED, mission_type, 0)];
        }
        let Some(upload) = self.upload.as_mut() else {
            return self.repeat_final_ack(from, item.seq);
        };
        if upload.partner != from {
            return vec![ack_mission(from, MAV_MISSION_DENIED)];
        }
        let expected = upload.next_seq();
        if item.seq < expected {
            return Vec::new();
        }
        if item.seq > expected {
            return self.rerequest(now_ms);
        }
        if let Err(result) = item.validate() {
            self.upload = None;
            return vec![ack_mission(from, result)];
        }
        upload.items.push(item);
        upload.retries = 0;
        if upload.items.len() < usize::from(upload.count) {
            upload.deadline_ms = now_ms + self.config.timeout_for(expected + 1);
            return vec![request(from, expected + 1)];
        }
        let items = std::mem::take(&mut upload.items);
        self.upload = None;
        let out = self.accept(from, Mission { items });
        self.last_upload = Some((from, expected));
        out
    }

    /// Why a download request cannot be served now, if it cannot: another mission type, or an
    /// upload in progress (the mission is about to change under any reader; ArduPilot refuses
    /// too).
    fn refuse_download(
        &self,
        from: Address,
        mission_type: MavMissionType,
    ) -> Option<Vec<Outgoing>> {
        if mission_type != MavMissionType::MAV_MISSION_TYPE_MISSION {
            return Some(vec![ack(
                from,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                mission_type,
                0,
            )]);
        }
        if self.upload.is_some() {
            return Some(vec![ack_mission(
                from,
                MavMissionResult::MAV_MISSION_DENIED,
            )]);
        }
        None
    }

    fn on_request_list(
        &mut self,
        now_ms: u64,
        from: Address,
        mission_type: MavMissionType,
    ) -> Vec<Outgoing> {
        if is_fence_or_rally(mission_type) {
            return vec![count_message(from, 0, mission_type, 0)];
        }
        if let Some(refusal) = self.refuse_download(from, mission_type) {
            return refusal;
        }
        let len = self.mission.len();
        self.downloads.retain(|d| d.partner != from);
        if len > 0 {
            self.downloads.push(Download {
                partner: from,
                sent: vec![false; len],
                missing: len,
                idle_deadline_ms: now_ms + self.config.download_idle_ms,
            });
        }
        // Validation keeps missions within u16.
        let count = len as u16;
        vec![count_message(
            from,
            count,
            MavMissionType::MAV_MISSION_TYPE_MISSION,
            self.opaque_id,
        )]
    }

    fn on_request(
        &mut self,
        now_ms: u64,
        from: Address,
        seq: u16,
        mission_type: MavMissionType,
        float: bool,
    ) -> Vec<Outgoing> {
        use MavMissionResult::*;
        if is_fence_or_rally(mission_type) {
            // The plan is empty: every seq is beyond it.
            return vec![ack(from, MAV_MISSION_INVALID_SEQUENCE, mission_type, 0)];
        }
        if let Some(refusal) = self.refuse_download(from, mission_type) {
            return refusal;
        }
        let Some(item) = self.mission.items.get(usize::from(seq)) else {
            return vec![ack_mission(from, MAV_MISSION_INVALID_SEQUENCE)];
        };
        let mut item = item.clone();
        item.current = seq == self.current_seq;
        self.note_sent(now_ms, from, seq);
        if !float {
            return vec![Outgoing::to(
                from,
                MavMessage::MISSION_ITEM_INT(item.to_mavlink(from)),
            )];
        }
        // The deprecated request gets the deprecated item, and the client a hint once, as
        // ArduPilot's MissionItemProtocol::handle_mission_request does.
        let mut out = vec![Outgoing::to(
            from,
            MavMessage::MISSION_ITEM(item.to_mavlink_float(from)),
        )];
        if !std::mem::replace(&mut self.float_request_warned, true) {
            out.push(status_text(
                MavSeverity::MAV_SEVERITY_WARNING,
                "got MISSION_REQUEST; use MISSION_REQUEST_INT!",
            ));
        }
        out
    }

    /// A single item with current = 2 ("go to here" of QGC and Mission Planner: sail there in
    /// GUIDED) or 3 (change altitude, nothing for a boat), outside any upload. As ArduPilot's
    /// GCS_MAVLINK::handle_mission_item: the item is checked as an uploaded one would be
    /// (refused with that result), an altitude change is ACCEPTED at once, and the go-to is
    /// queued as [`MissionEvent::GoTo`] for the vehicle, which answers with
    /// [`MissionServer::guided_ack`].
    fn on_guided_item(&mut self, from: Address, current: u8, item: &MissionItem) -> Vec<Outgoing> {
        if let Err(result) = item.validate() {
            return vec![ack_mission(from, result)];
        }
        if current == 3 {
            return vec![ack_mission(from, MavMissionResult::MAV_MISSION_ACCEPTED)];
        }
        self.events.push(MissionEvent::GoTo {
            partner: from,
            lat_e7: item.x,
            lon_e7: item.y,
        });
        Vec::new()
    }

    /// The answer to a [`MissionEvent::GoTo`]: ACCEPTED when the vehicle took the target,
    /// MAV_MISSION_ERROR when not (ArduPilot's result when Rover is not in GUIDED).
    pub fn guided_ack(to: Address, taken: bool) -> Outgoing {
        let result = if taken {
            MavMissionResult::MAV_MISSION_ACCEPTED
        } else {
            MavMissionResult::MAV_MISSION_ERROR
        };
        ack_mission(to, result)
    }

    fn on_ack(&mut self, from: Address, mission_type: MavMissionType) -> Vec<Outgoing> {
        if mission_type != MavMissionType::MAV_MISSION_TYPE_MISSION {
            return Vec::new();
        }
        // Any ACK from the uploader ends its upload: that is how the spec cancels.
        if self.upload.as_ref().is_some_and(|u| u.partner == from) {
            self.upload = None;
        }
        self.downloads.retain(|d| d.partner != from);
        Vec::new()
    }

    fn on_clear_all(&mut self, from: Address, mission_type: MavMissionType) -> Vec<Outgoing> {
        use MavMissionResult::*;
        if is_fence_or_rally(mission_type) {
            return vec![ack(from, MAV_MISSION_ACCEPTED, mission_type, 0)];
        }
        // There is no fence or rally plan, so clearing "all" clears the mission.
        if !matches!(
            mission_type,
            MavMissionType::MAV_MISSION_TYPE_MISSION | MavMissionType::MAV_MISSION_TYPE_ALL
        ) {
            return vec![ack(from, MAV_MISSION_UNSUPPORTED, mission_type, 0)];
        }
        if self.busy_for(from) {
            return vec![ack_mission(from, MAV_MISSION_DENIED)];
        }
        self.upload = None;
        self.accept(from, Mission::default())
    }

    fn on_set_current(&mut self, seq: u16) -> Vec<Outgoing> {
        match self.resolve(seq) {
            Ok((seq, reset)) => {
                self.current_seq = seq;
                self.events.push(MissionEvent::CurrentSet { seq, reset });
                vec![self.mission_current()]
            }
            // The spec's answer to a failed MISSION_SET_CURRENT is a broadcast STATUSTEXT.
            Err(err) => vec![status_text(
                MavSeverity::MAV_SEVERITY_WARNING,
                &err.to_string(),
            )],
        }
    }

    /// The item `seq` selects and whether that restarts the mission.
    fn resolve(&self, seq: u16) -> Result<(u16, bool), SeqOutOfRange> {
        let len = self.mission.len();
        if len <= 1 || usize::from(seq) >= len {
            return Err(SeqOutOfRange { seq, len });
        }
        Ok(if seq == 0 { (1, true) } else { (seq, false) })
    }

    /// Whether a change from `from` would disturb another partner's transfer.
    fn busy_for(&self, from: Address) -> bool {
        // Only another partner's upload: ArduPilot's `MissionItemProtocol::handle_mission_count`
        // refuses a second upload while one is `receiving`, and keeps no state for downloads,
        // so a companion reading the mission never blocks a ground station's upload.
        self.upload.as_ref().is_some_and(|u| u.partner != from)
    }

    /// Asks again for the expected item, or cancels once the retries are spent.
    fn rerequest(&mut self, now_ms: u64) -> Vec<Outgoing> {
        let Some(upload) = self.upload.as_mut() else {
            return Vec::new();
        };
        if upload.retries >= self.config.max_retries {
            let partner = upload.partner;
            self.upload = None;
            return vec![ack_mission(
                partner,
                MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
            )];
        }
        upload.retries += 1;
        let seq = upload.next_seq();
        upload.deadline_ms = now_ms + self.config.timeout_for(seq);
        vec![request(upload.partner, seq)]
    }

    /// Re-sends ACCEPTED when the partner repeats the final item: our ACK was lost.
    fn repeat_final_ack(&self, from: Address, seq: u16) -> Vec<Outgoing> {
        if self.last_upload == Some((from, seq)) {
            vec![self.accepted(from)]
        } else {
            Vec::new()
        }
    }

    /// Installs the mission a partner uploaded or cleared, and tells it so.
    fn accept(&mut self, partner: Address, mission: Mission) -> Vec<Outgoing> {
        self.replace(mission);
        self.events.push(MissionEvent::Changed);
        vec![self.accepted(partner)]
    }

    fn accepted(&self, partner: Address) -> Outgoing {
        ack(
            partner,
            MavMissionResult::MAV_MISSION_ACCEPTED,
            MavMissionType::MAV_MISSION_TYPE_MISSION,
            self.opaque_id,
        )
    }

    /// Installs `mission`; the current item stays if it still exists (as in ArduPilot).
    fn replace(&mut self, mission: Mission) {
        self.opaque_id = mission.opaque_id();
        self.mission = mission;
        let len = self.mission.len();
        if len <= 1 {
            self.current_seq = 0;
        } else if !(1..len).contains(&usize::from(self.current_seq)) {
            self.current_seq = 1;
        }
        // Readers of the old plan would get a mix; they see the new opaque_id instead.
        self.downloads.clear();
        self.last_upload = None;
    }

    /// Records that `from` now has item `seq`; a download with every item stops blocking.
    fn note_sent(&mut self, now_ms: u64, from: Address, seq: u16) {
        let idle_deadline_ms = now_ms + self.config.download_idle_ms;
        if let Some(download) = self.downloads.iter_mut().find(|d| d.partner == from) {
            download.idle_deadline_ms = idle_deadline_ms;
            let first_time = download
                .sent
                .get_mut(usize::from(seq))
                .is_some_and(|sent| !std::mem::replace(sent, true));
            if first_time {
                download.missing -= 1;
            }
        }
        self.downloads.retain(|d| d.missing > 0);
    }

    fn expire_downloads(&mut self, now_ms: u64) {
        self.downloads.retain(|d| now_ms < d.idle_deadline_ms);
    }
}

fn ack(
    to: Address,
    result: MavMissionResult,
    mission_type: MavMissionType,
    opaque_id: u32,
) -> Outgoing {
    Outgoing::to(
        to,
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: to.0,
            target_component: to.1,
            mavtype: result,
            mission_type,
            opaque_id,
        }),
    )
}

/// Fence and rally plans: this vehicle holds none and keeps none. As ArduPilot with empty
/// ones (GCS_Common.cpp, MissionItemProtocol): a download is MISSION_COUNT 0, and clearing or
/// an upload of 0 items is ACCEPTED. An upload with items is MAV_MISSION_UNSUPPORTED, the
/// answer ArduPilot gives for a plan type it has no store for: a fence that is not enforced
/// must not look accepted.
fn is_fence_or_rally(mission_type: MavMissionType) -> bool {
    matches!(
        mission_type,
        MavMissionType::MAV_MISSION_TYPE_FENCE | MavMissionType::MAV_MISSION_TYPE_RALLY
    )
}

fn count_message(
    to: Address,
    count: u16,
    mission_type: MavMissionType,
    opaque_id: u32,
) -> Outgoing {
    Outgoing::to(
        to,
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count,
            target_system: to.0,
            target_component: to.1,
            mission_type,
            opaque_id,
        }),
    )
}

/// An ACK for the flight plan that carries no plan id (errors and denials).
pub(super) fn ack_mission(to: Address, result: MavMissionResult) -> Outgoing {
    ack(to, result, MavMissionType::MAV_MISSION_TYPE_MISSION, 0)
}

/// MISSION_REQUEST_INT for item `seq` of the flight plan.
pub(super) fn request(to: Address, seq: u16) -> Outgoing {
    Outgoing::to(
        to,
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: to.0,
            target_component: to.1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{
        MISSION_CLEAR_ALL_DATA, MISSION_REQUEST_DATA, MISSION_REQUEST_LIST_DATA,
        MISSION_SET_CURRENT_DATA,
    };

    const OWN: Address = (1, 1);
    const GCS: Address = (255, 190);
    const OTHER: Address = (254, 1);
    const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;

    /// Home plus `n` waypoints, a few hundred metres apart.
    fn plan(n: u16, offset: i32) -> Mission {
        let items = (0..=n)
            .map(|seq| {
                MissionItem::waypoint(
                    seq,
                    356_000_000 + offset + i32::from(seq) * 3000,
                    1_397_000_000,
                )
            })
            .collect();
        Mission::new(items)
    }

    fn count(n: u16) -> MavMessage {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: n,
            target_system: OWN.0,
            target_component: OWN.1,
            mission_type: MISSION,
            opaque_id: 0,
        })
    }

    fn item(it: &MissionItem) -> MavMessage {
        MavMessage::MISSION_ITEM_INT(it.to_mavlink(OWN))
    }

    fn request_int(seq: u16) -> MavMessage {
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: OWN.0,
            target_component: OWN.1,
            mission_type: MISSION,
        })
    }

    fn request_list() -> MavMessage {
        MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: OWN.0,
            target_component: OWN.1,
            mission_type: MISSION,
        })
    }

    fn gcs_ack() -> MavMessage {
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: OWN.0,
            target_component: OWN.1,
            mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
            mission_type: MISSION,
            opaque_id: 0,
        })
    }

    /// Seqs requested with MISSION_REQUEST_INT in `out`.
    fn requested(out: &[Outgoing]) -> Vec<u16> {
        out.iter()
            .filter_map(|o| match &o.msg {
                MavMessage::MISSION_REQUEST_INT(m) => Some(m.seq),
                _ => None,
            })
            .collect()
    }

    /// The single MISSION_ACK in `out`.
    fn ack_in(out: &[Outgoing]) -> Option<MISSION_ACK_DATA> {
        match out {
            [Outgoing {
                msg: MavMessage::MISSION_ACK(m),
                ..
            }] => Some(m.clone()),
            _ => None,
        }
    }

    fn result_of(out: &[Outgoing]) -> Option<MavMissionResult> {
        ack_in(out).map(|a| a.mavtype)
    }

    /// Uploads `mission` item by item, answering exactly what is requested.
    fn upload(server: &mut MissionServer, now_ms: u64, mission: &Mission) -> Vec<Outgoing> {
        let mut out = server.handle(now_ms, GCS, &count(mission.len() as u16));
        while let [seq] = requested(&out)[..] {
            out = server.handle(now_ms, GCS, &item(&mission.items[usize::from(seq)]));
        }
        out
    }

    fn server_with(mission: Mission) -> MissionServer {
        let mut server = MissionServer::new(OWN);
        server.set_mission(mission).expect("test mission is valid");
        server
    }

    #[test]
    fn in_order_upload_replaces_mission_and_acks_with_its_id() {
        let mut server = MissionServer::new(OWN);
        let mission = plan(3, 0);
        let out = server.handle(0, GCS, &count(4));
        assert_eq!(requested(&out), [0]);
        assert_eq!(out[0].target, GCS);
        let out = upload(&mut server, 0, &mission);
        let ack = ack_in(&out).expect("final ack");
        assert_eq!(ack.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
        assert_eq!(ack.opaque_id, mission.opaque_id());
        assert_ne!(ack.opaque_id, 0);
        assert_eq!(server.mission(), &mission);
        assert_eq!(server.take_events(), [MissionEvent::Changed]);
        assert!(!server.is_uploading());
    }

    #[test]
    fn item_ahead_of_sequence_is_dropped_and_expected_one_requested() {
        let mut server = MissionServer::new(OWN);
        let mission = plan(3, 0);
        server.handle(0, GCS, &count(4));
        server.handle(0, GCS, &item(&mission.items[0]));
        let out = server.handle(0, GCS, &item(&mission.items[2]));
        assert_eq!(requested(&out), [1]);
        let out = server.handle(0, GCS, &item(&mission.items[1]));
        assert_eq!(requested(&out), [2]);
        server.handle(0, GCS, &item(&mission.items[2]));
        let out = server.handle(0, GCS, &item(&mission.items[3]));
        assert_eq!(
            result_of(&out),
            Some(MavMissionResult::MAV_MISSION_ACCEPTED)
        );
        assert_eq!(server.mission(), &mission);
    }

    #[test]
    fn duplicate_item_is_ignored() {
        let mut server = MissionServer::new(OWN);
        let mission = plan(2, 0);
        server.handle(0, GCS, &count(3));
        server.handle(0, GCS, &item(&mission.items[0]));
        assert!(server.handle(0, GCS, &item(&mission.items[0])).is_empty());
        server.handle(0, GCS, &item(&mission.items[1]));
        let out = server.handle(0, GCS, &item(&mission.items[2]));
        assert_eq!(
            result_of(&out),
            Some(MavMissionResult::MAV_MISSION_ACCEPTED)
        );
    }

    #[test]
    fn missing_item_is_requested_again_after_its_timeout() {
        let mut server = MissionServer::new(OWN);
        let mission = plan(2, 0);
        server.handle(0, GCS, &count(3));
        // The first item gets the long timeout.
        assert!(server.poll(1499).is_empty());
        assert_eq!(requested(&server.poll(1500)), [0]);
        server.handle(1600, GCS, &item(&mission.items[0]));
        // Later items get the short one.
        assert!(server.poll(1849).is_empty());
        assert_eq!(requested(&server.poll(1850)), [1]);
        assert!(server.poll(1851).is_empty());
        server.handle(1900, GCS, &item(&mission.items[1]));
        let out = server.handle(1900, GCS, &item(&mission.items[2]));
        assert_eq!(
            result_of(&out),
            Some(MavMissionResult::MAV_MISSION_ACCEPTED)
        );
        assert_eq!(server.mission(), &mission);
    }

    #[test]
    fn exhausted_retries_cancel_the_upload_and_keep_the_old_mission() {
        let old = plan(1, 0);
        let mut server = server_with(old.clone());
        let new = plan(2, 50_000);
        server.handle(0, GCS, &count(3));
        server.handle(0, GCS, &item(&new.items[0]));
        let mut now = 0;
        for _ in 0..5 {
            now += 250;
            assert_eq!(requested(&server.poll(now)), [1]);
        }
        now += 250;
        let out = server.poll(now);
        assert_eq!(out[0].target, GCS);
        assert_eq!(
            result_of(&out),
            Some(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED)
        );
        assert!(!server.is_uploading());
        assert_eq!(server.mission(), &old);
        assert!(server.take_events().is_empty());
        // A late item after the cancel is not part of any transaction.
        assert!(server.handle(now, GCS, &item(&new.items[1])).is_empty());
    }

    fn refused_upload(bad: MissionItem) -> (MissionServer, Vec<Outgoing>) {
        let old = plan(1, 0);
        let mut server = server_with(old);
        let mut new = plan(2, 50_000);
        new.items[1] = bad;
        let out = upload(&mut server, 0, &new);
        (server, out)
    }

    #[test]
    fn unsupported_command_is_refused_and_the_old_mission_kept() {
        // A local-frame take-off: not among the commands ArduPilot stores.
        let mut bad = MissionItem::waypoint(1, 356_000_000, 1_397_000_000);
        bad.command = MavCmd::MAV_CMD_NAV_TAKEOFF_LOCAL;
        let (server, out) = refused_upload(bad);
        assert_eq!(
            result_of(&out),
            Some(MavMissionResult::MAV_MISSION_UNSUPPORTED)
        );
        assert_eq!(server.mission(), &plan(1, 0));
        assert!(!server.is_uploading());
    }

    #[test]
    fn unsupported_frame_is_refused_and_the_old_mission_kept() {
        let mut bad = MissionItem::waypoint(1, 356_000_000, 1_397_000_000);
        bad.frame = MavFrame::MAV_FRAME_LOCAL_NED;
        let (server, out) = refused_upload(bad);
        assert_eq!(
            result_of(&out),
            Some(MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME)
        );
        assert_eq!(server.mission(), &plan(1, 0));
    }

    #[test]
    fn bad_positions_and_params_name_the_field() {
        use MavMissionResult::*;
        let wp = || MissionItem::waypoint(1, 356_000_000, 1_397_000_000);
        let cases = [
            (
                MissionItem {
                    x: 900_000_001,
                    ..wp()
                },
                MAV_MISSION_INVALID_PARAM5_X,
            ),
            (
                MissionItem {
                    y: -1_800_000_001,
                    ..wp()
                },
                MAV_MISSION_INVALID_PARAM6_Y,
            ),
            (
                MissionItem {
                    param1: f32::INFINITY,
                    ..wp()
                },
                MAV_MISSION_INVALID_PARAM1,
            ),
            (
                MissionItem {
                    param2: f32::NAN,
                    ..wp()
                },
                MAV_MISSION_INVALID_PARAM2,
            ),
            (
                MissionItem {
                    param2: -1.0,
                    ..wp()
                },
                MAV_MISSION_INVALID_PARAM2,
            ),
            (
                MissionItem {
                    param4: f32::NEG_INFINITY,
                    ..wp()
                },
                MAV_MISSION_INVALID_PARAM4,
            ),
            (
                MissionItem {
                    z: f32::INFINITY,
                    ..wp()
                },
                MAV_MISSION_INVALID_PARAM7,
            ),
        ];
        for (bad, expected) in cases {
            let (server, out) = refused_upload(bad);
            assert_eq!(result_of(&out), Some(expected));
            assert_eq!(server.mission(), &plan(1, 0));
        }
        // NaN yaw means "vehicle's choice"; RTL carries no position and may use frame MISSION.
        assert_eq!(
            MissionItem {
                param4: f32::NAN,
                ..wp()
            }
            .validate(),
            Ok(())
        );
        let rtl = MissionItem {
            command: MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            frame: MavFrame::MAV_FRAME_MISSION,
            x: i32::MAX,
            ..wp()
        };
        assert_eq!(rtl.validate(), Ok(()));
        let loiter = MissionItem {
            command: MavCmd::MAV_CMD_NAV_LOITER_UNLIM,
            ..wp()
        };
        assert_eq!(loiter.validate(), Ok(()));
        let loiter_in_mission_frame = MissionItem {
            frame: MavFrame::MAV_FRAME_MISSION,
            ..loiter
        };
        assert_eq!(
            loiter_in_mission_frame.validate(),
            Err(MAV_MISSION_UNSUPPORTED_FRAME)
        );
    }

    #[test]
    fn too_long_a_mission_is_refused_and_ends_the_partners_upload() {
        let config = MissionConfig {
            max_items: 3,
            ..MissionConfig::default()
        };
        let mut server = MissionServer::new(OWN).with_config(config);
        server.handle(0, GCS, &count(3));
        let out = server.handle(0, GCS, &count(4));
        assert_eq!(
            result_of(&out),
            Some(MavMissionResult::MAV_MISSION_NO_SPACE)
        );
        assert!(!server.is_uploading());
    }

    #[test]
    fn count_zero_clears_the_mission() {
        let mut server = server_with(plan(2, 0));
        let out = server.handle(0, GCS, &count(0));
        let ack = ack_in(&out).expect("ack");
        assert_eq!(ack.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
        assert_eq!(ack.opaque_id, Mission::default().opaque_id());
        assert!(server.mission().is_empty());
        assert_eq!(server.current_seq(), 0);
        assert_eq!(server.take_events(), [MissionEvent::Changed]);
    }

    #[test]
    fn clear_all_clears_the_mission() {
        let mut server = server_with(plan(2, 0));
        let clear = MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: OWN.0,
            target_component: OWN.1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_ALL,
        });
        let out = server.handle(0, GCS, &clear);
        assert_eq!(
            result_of(&out),
            Some(MavMissionResult::MAV_MISSION_ACCEPTED)
        );
        assert!(server.mission().is_empty());
    }

    #[test]
    fn download_answers_any_seq_in_any_order_repeatedly() {
        let mission = plan(3, 0);
        let mut server = server_with(mission.clone());
        let out = server.handle(0, GCS, &request_list());
        match &out[..] {
            [Outgoing {
                target: GCS,
                msg: MavMessage::MISSION_COUNT(m),
            }] => {
                assert_eq!(m.count, 4);
                assert_eq!(m.opaque_id, mission.opaque_id());
                assert_eq!((m.target_system, m.target_component), GCS);
            }
            other => panic!("expected MISSION_COUNT, got {other:?}"),
        }
        for seq in [0, 1, 2, 3, 2, 0, 3, 3] {
            match &server.handle(10, GCS, &request_int(seq))[..] {
                [Outgoing {
                    target: GCS,
                    msg: MavMessage::MISSION_ITEM_INT(m),
                }] => {
                    let expected = MissionItem {
                        current: seq == 1,
                        ..mission.items[usize::from(seq)].clone()
                    };
                    assert_eq!(MissionItem::from(m), expected);
                    assert_eq!((m.target_system, m.target_component), GCS);
                }
                other => panic!("expected MISSION_ITEM_INT, got {other:?}"),
            }
        }
        assert!(server.handle(20, GCS, &gcs_ack()).is_empty());
    }

    #[test]
    fn request_beyond_the_mission_is_an_invalid_sequence() {
        let mut server = server_with(plan(1, 0));
        let out = server.handle(0, GCS, &request_int(2));
        assert_eq!(
            result_of(&out),
            Some(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE)
        );
    }

    #[test]
    fn deprecated_mission_request_is_answered_with_a_float_mission_item_and_a_hint_once() {
        let mut server = server_with(plan(2, 0));
        // mission_type's default is MISSION.
        let request = |seq| {
            let (target_system, target_component) = OWN;
            let data = MISSION_REQUEST_DATA {
                seq,
                target_system,
                target_component,
                ..Default::default()
            };
            MavMessage::MISSION_REQUEST(data)
        };
        let out = server.handle(0, GCS, &request(1));
        let want = &server.mission().items[1];
        let Some(MavMessage::MISSION_ITEM(m)) = out.first().map(|o| &o.msg) else {
            panic!("expected MISSION_ITEM, got {out:?}");
        };
        assert_eq!(
            (m.seq, m.target_system, m.target_component),
            (1, GCS.0, GCS.1)
        );
        // Degrees in the float item, back to the same degE7 within f32's precision.
        assert!(
            (f64::from(m.x) * 1e7 - f64::from(want.x)).abs() < 10.0,
            "{}",
            m.x
        );
        assert!(
            (f64::from(m.y) * 1e7 - f64::from(want.y)).abs() < 100.0,
            "{}",
            m.y
        );
        assert_eq!(MissionItem::from(m).command, want.command);
        let hints = |out: &[Outgoing]| {
            out.iter()
                .filter(|o| matches!(&o.msg, MavMessage::STATUSTEXT(t) if t.text.to_str().is_ok_and(|x| x.contains("MISSION_REQUEST_INT"))))
                .count()
        };
        assert_eq!(hints(&out), 1);
        let again = server.handle(0, GCS, &request(2));
        assert!(
            matches!(&again[..], [Outgoing { msg: MavMessage::MISSION_ITEM(m), .. }] if m.seq == 2)
        );
        // The INT request still gets the INT item.
        let int = server.handle(0, GCS, &request_int(1));
        assert!(
            matches!(&int[..], [Outgoing { msg: MavMessage::MISSION_ITEM_INT(m), .. }] if m.seq == 1)
        );
    }

    #[test]
    fn deprecated_mission_item_in_degrees_is_accepted() {
        let mut server = MissionServer::new(OWN);
        server.handle(0, GCS, &count(2));
        for (seq, lat) in [(0u16, 35.6_f32), (1, 35.6003)] {
            let msg = MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                seq,
                x: lat,
                y: 139.7,
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                target_system: OWN.0,
                target_component: OWN.1,
                autocontinue: 1,
                ..Default::default()
            });
            server.handle(0, GCS, &msg);
        }
        let item = &server.mission().items[1];
        // f32 degrees carry about 7 digits: a few decimetres.
        assert!((item.x - 356_003_000).abs() < 10, "x = {}", item.x);
        assert!((item.y - 1_397_000_000).abs() < 100, "y = {}", item.y);
        let nan = MissionItem::from(&MISSION_ITEM_DATA {
            x: f32::NAN,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            ..Default::default()
        });
        assert_eq!(
            nan.validate(),
            Err(MavMissionResult::MAV_MISSION_INVALID_PARAM5_X)
        );
    }

    #[test]
    fn fence_and_rally_are_empty_plans_that_only_an_empty_upload_changes() {
        use MavMissionResult::*;
        let mut server = server_with(plan(1, 0));
        for kind in [
            MavMissionType::MAV_MISSION_TYPE_FENCE,
            MavMissionType::MAV_MISSION_TYPE_RALLY,
        ] {
            let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system: OWN.0,
                target_component: OWN.1,
                mission_type: kind,
            });
            let out = server.handle(0, GCS, &list);
            assert!(
                matches!(&out[..], [Outgoing { msg: MavMessage::MISSION_COUNT(c), target }]
                    if c.count == 0 && c.mission_type == kind && *target == GCS),
                "{out:?}"
            );
            let count_of = |count| {
                MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    count,
                    target_system: OWN.0,
                    target_component: OWN.1,
                    mission_type: kind,
                    opaque_id: 0,
                })
            };
            for (count, want) in [(0, MAV_MISSION_ACCEPTED), (3, MAV_MISSION_UNSUPPORTED)] {
                let ack = ack_in(&server.handle(0, GCS, &count_of(count))).expect("ack");
                assert_eq!(
                    (ack.mavtype, ack.mission_type),
                    (want, kind),
                    "count {count}"
                );
            }
            let clear = MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
                target_system: OWN.0,
                target_component: OWN.1,
                mission_type: kind,
            });
            let ack = ack_in(&server.handle(0, GCS, &clear)).expect("ack");
            assert_eq!(
                (ack.mavtype, ack.mission_type),
                (MAV_MISSION_ACCEPTED, kind)
            );
        }
        // None of it touched the flight plan.
        assert_eq!(server.mission(), &plan(1, 0));
        assert!(!server.is_uploading());
        let all = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: OWN.0,
            target_component: OWN.1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_ALL,
        });
        assert_eq!(
            result_of(&server.handle(0, GCS, &all)),
            Some(MAV_MISSION_UNSUPPORTED)
        );
    }

    #[test]
    fn plans_with_do_commands_jumps_and_timed_holds_are_accepted() {
        let mut mission = plan(3, 0);
        let extra = [
            (
                MavCmd::MAV_CMD_DO_CHANGE_SPEED,
                MavFrame::MAV_FRAME_MISSION,
                1.0,
                2.0,
            ),
            (
                MavCmd::MAV_CMD_NAV_LOITER_TIME,
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                30.0,
                0.0,
            ),
            (
                MavCmd::MAV_CMD_NAV_DELAY,
                MavFrame::MAV_FRAME_MISSION,
                10.0,
                -1.0,
            ),
            (
                MavCmd::MAV_CMD_DO_JUMP,
                MavFrame::MAV_FRAME_MISSION,
                1.0,
                2.0,
            ),
            (
                MavCmd::MAV_CMD_CONDITION_DELAY,
                MavFrame::MAV_FRAME_LOCAL_NED,
                5.0,
                0.0,
            ),
        ];
        for (command, frame, param1, param2) in extra {
            let seq = mission.items.len() as u16;
            let mut it = MissionItem::waypoint(seq, 356_010_000, 1_397_000_000);
            (it.command, it.frame, it.param1, it.param2) = (command, frame, param1, param2);
            if !crate::protocol::mission_commands::has_location(command) {
                (it.x, it.y) = (0, 0);
            }
            mission.items.push(it);
        }
        let mut server = MissionServer::new(OWN);
        let out = upload(&mut server, 0, &mission);
        assert_eq!(
            result_of(&out),
            Some(MavMissionResult::MAV_MISSION_ACCEPTED)
        );
        assert_eq!(server.mission(), &mission);
        // A delay or jump needs its numbers.
        let mut jump = mission.items[7].clone();
        jump.param1 = f32::NAN;
        assert_eq!(
            jump.validate(),
            Err(MavMissionResult::MAV_MISSION_INVALID_PARAM1)
        );
        jump.param1 = 1.0;
        jump.param2 = f32::NAN;
        assert_eq!(
            jump.validate(),
            Err(MavMissionResult::MAV_MISSION_INVALID_PARAM2)
        );
        // A located item in a local frame is still refused.
        let mut loiter = mission.items[5].clone();
        loiter.frame = MavFrame::MAV_FRAME_LOCAL_NED;
        assert_eq!(
            loiter.validate(),
            Err(MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME)
        );
    }

    fn guided_item(current: u8, command: MavCmd) -> MavMessage {
        let mut data = MissionItem::waypoint(0, 356_010_000, 1_397_000_000).to_mavlink(OWN);
        data.current = current;
        data.command = command;
        MavMessage::MISSION_ITEM_INT(data)
    }

    #[test]
    fn a_go_to_here_item_is_handed_to_the_vehicle_and_not_stored() {
        let mut server = server_with(plan(2, 0));
        let out = server.handle(0, GCS, &guided_item(2, MavCmd::MAV_CMD_NAV_WAYPOINT));
        assert!(out.is_empty(), "the vehicle answers: {out:?}");
        assert_eq!(
            server.take_events(),
            vec![MissionEvent::GoTo {
                partner: GCS,
                lat_e7: 356_010_000,
                lon_e7: 1_397_000_000
            }]
        );
        assert_eq!(server.mission(), &plan(2, 0));
        assert!(!server.is_uploading());
        let ack = |taken| match MissionServer::guided_ack(GCS, taken).msg {
            MavMessage::MISSION_ACK(a) => a.mavtype,
            other => panic!("{other:?}"),
        };
        assert_eq!(ack(true), MavMissionResult::MAV_MISSION_ACCEPTED);
        assert_eq!(ack(false), MavMissionResult::MAV_MISSION_ERROR);
        // An item ArduPilot would refuse gets that refusal; an altitude change is accepted.
        let bad = server.handle(0, GCS, &guided_item(2, MavCmd::MAV_CMD_NAV_TAKEOFF_LOCAL));
        assert_eq!(
            result_of(&bad),
            Some(MavMissionResult::MAV_MISSION_UNSUPPORTED)
        );
        let alt = server.handle(0, GCS, &guided_item(3, MavCmd::MAV_CMD_NAV_WAYPOINT));
        assert_eq!(
            result_of(&alt),
            Some(MavMissionResult::MAV_MISSION_ACCEPTED)
        );
        assert!(server.take_events().is_empty());
    }

    #[test]
    fn busy_with_one_partner_denies_another_and_same_partner_restarts() {
        let mut server = MissionServer::new(OWN);
        let mission = plan(2, 0);
        server.handle(0, GCS, &count(5));
        server.handle(0, GCS, &item(&mission.items[0]));
        let out = server.handle(0, OTHER, &count(2));
        assert_eq!(out[0].target, OTHER);
        assert_eq!(result_of(&out), Some(MavMissionResult::MAV_MISSION_DENIED));
        let out = server.handle(0, OTHER, &item(&mission.items[1]));
        assert_eq!(result_of(&out), Some(MavMissionResult::MAV_MISSION_DENIED));
        // A new COUNT from the uploader starts over, with the new count.
        let out = upload(&mut server, 0, &mission);
        assert_eq!(
            result_of(&out),
            Some(MavMissionResult::MAV_MISSION_ACCEPTED)
        );
        assert_eq!(server.mission(), &mission);
    }

    #[test]
    fn a_download_does_not_block_another_partners_upload() {
        // ArduPilot keeps no state for a download (MissionItemProtocol answers each request
        // as it comes): a companion reading the mission must not lock a ground station out.
        let mut server = server_with(plan(2, 0));
        server.handle(0, GCS, &request_list());
        server.handle(10, GCS, &request_int(0));
        assert_eq!(requested(&server.handle(20, OTHER, &count(2))), [0]);
    }

    #[test]
    fn download_during_an_upload_is_denied() {
        let mut server = server_with(plan(1, 0));
        server.handle(0, GCS, &count(3));
        let out = server.handle(0, OTHER, &request_list());
        assert_eq!(result_of(&out), Some(MavMissionResult::MAV_MISSION_DENIED));
        let out = server.handle(0, OTHER, &request_int(0));
        assert_eq!(result_of(&out), Some(MavMissionResult::MAV_MISSION_DENIED));
    }

    #[test]
    fn ack_from_the_uploader_cancels_its_upload() {
        let mut server = server_with(plan(1, 0));
        server.handle(0, GCS, &count(3));
        assert!(server.handle(0, GCS, &gcs_ack()).is_empty());
        assert!(!server.is_uploading());
        assert!(server.poll(10_000).is_empty());
        assert_eq!(server.mission(), &plan(1, 0));
    }

    #[test]
    fn repeated_final_item_gets_the_ack_again() {
        let mut server = MissionServer::new(OWN);
        let mission = plan(1, 0);
        let first = upload(&mut server, 0, &mission);
        let again = server.handle(100, GCS, &item(&mission.items[1]));
        assert_eq!(again, first);
        assert!(server
            .handle(100, OTHER, &item(&mission.items[1]))
            .is_empty());
    }

    #[test]
    fn opaque_id_follows_the_plan() {
        let a = plan(2, 0);
        let b = plan(2, 10);
        assert_ne!(a.opaque_id(), b.opaque_id());
        assert_eq!(a.opaque_id(), a.clone().opaque_id());
        let mut server = MissionServer::new(OWN);
        let empty_id = server.opaque_id();
        assert_ne!(empty_id, 0);
        upload(&mut server, 0, &a);
        let id_a = server.opaque_id();
        assert_ne!(id_a, empty_id);
        upload(&mut server, 0, &b);
        assert_ne!(server.opaque_id(), id_a);
        match &server.mission_current().msg {
            MavMessage::MISSION_CURRENT(m) => assert_eq!(m.mission_id, b.opaque_id()),
            other => panic!("expected MISSION_CURRENT, got {other:?}"),
        }
    }

    #[test]
    fn messages_for_another_vehicle_are_ignored() {
        let mut server = server_with(plan(1, 0));
        let msg = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 7,
            target_component: 1,
            mission_type: MISSION,
        });
        assert!(server.handle(0, GCS, &msg).is_empty());
    }

    fn current(out: &Outgoing) -> MISSION_CURRENT_DATA {
        match &out.msg {
            MavMessage::MISSION_CURRENT(m) => m.clone(),
            other => panic!("expected MISSION_CURRENT, got {other:?}"),
        }
    }

    #[test]
    fn mission_current_counts_items_without_home() {
        let mut server = server_with(plan(3, 0));
        server.set_status(
            MissionState::MISSION_STATE_ACTIVE,
            MissionMode::InMissionMode,
        );
        let m = current(&server.mission_current());
        assert_eq!((m.seq, m.total), (1, 3));
        assert_eq!(m.mission_state, MissionState::MISSION_STATE_ACTIVE);
        assert_eq!(m.mission_mode, 1);
        let m = current(&MissionServer::new(OWN).mission_current());
        assert_eq!((m.seq, m.total), (0, u16::MAX));
        assert_eq!(m.mission_state, MissionState::MISSION_STATE_NO_MISSION);
        let reached = MissionServer::item_reached(2);
        assert_eq!(reached.target, crate::protocol::BROADCAST);
    }

    #[test]
    fn set_current_broadcasts_mission_current_or_a_warning() {
        let mut server = server_with(plan(3, 0));
        let set = |seq| {
            MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
                seq,
                target_system: OWN.0,
                target_component: OWN.1,
            })
        };
        let out = server.handle(0, GCS, &set(2));
        assert_eq!(current(&out[0]).seq, 2);
        assert_eq!(out[0].target, crate::protocol::BROADCAST);
        assert_eq!(
            server.take_events(),
            [MissionEvent::CurrentSet {
                seq: 2,
                reset: false
            }]
        );
        let out = server.handle(0, GCS, &set(0));
        assert_eq!(current(&out[0]).seq, 1);
        assert_eq!(
            server.take_events(),
            [MissionEvent::CurrentSet {
                seq: 1,
                reset: true
            }]
        );
        let out = server.handle(0, GCS, &set(4));
        assert!(matches!(
            &out[..],
            [Outgoing {
                msg: MavMessage::STATUSTEXT(_),
                ..
            }]
        ));
        assert_eq!(server.current_seq(), 1);
        assert!(server.take_events().is_empty());

        assert_eq!(current(&server.set_current(3).expect("in range")).seq, 3);
        assert_eq!(server.set_current(4), Err(SeqOutOfRange { seq: 4, len: 4 }));
    }

    #[test]
    fn do_set_mission_current_follows_the_command_spec() {
        let mut server = server_with(plan(3, 0));
        assert_eq!(
            current(&server.do_set_mission_current(3.0, 0.0).expect("ok")).seq,
            3
        );
        let out = server.do_set_mission_current(-1.0, 1.0).expect("ok");
        assert_eq!(current(&out).seq, 3);
        assert_eq!(
            server.take_events(),
            [
                MissionEvent::CurrentSet {
                    seq: 3,
                    reset: false
                },
                MissionEvent::CurrentSet {
                    seq: 3,
                    reset: true
                },
            ]
        );
        assert_eq!(
            server.do_set_mission_current(9.0, 0.0),
            Err(MavResult::MAV_RESULT_FAILED)
        );
        assert_eq!(
            server.do_set_mission_current(1.5, 0.0),
            Err(MavResult::MAV_RESULT_DENIED)
        );
        assert_eq!(
            server.do_set_mission_current(1.0, 2.0),
            Err(MavResult::MAV_RESULT_DENIED)
        );
        let mut empty = MissionServer::new(OWN);
        assert_eq!(
            empty.do_set_mission_current(-1.0, 0.0),
            Err(MavResult::MAV_RESULT_FAILED)
        );
    }

    #[test]
    fn new_mission_keeps_the_current_item_when_it_still_exists() {
        let mut server = server_with(plan(3, 0));
        server.set_current(3).expect("in range");
        upload(&mut server, 0, &plan(4, 7));
        assert_eq!(server.current_seq(), 3);
        upload(&mut server, 0, &plan(2, 7));
        assert_eq!(server.current_seq(), 1);
    }

    #[test]
    fn set_mission_refuses_an_invalid_plan() {
        let mut server = server_with(plan(1, 0));
        let mut bad = plan(2, 0);
        bad.items[2].seq = 5;
        let err = server.set_mission(bad).expect_err("bad seq");
        assert_eq!(err.result, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE);
        assert_eq!(server.mission(), &plan(1, 0));
    }

    #[test]
    fn wpl_round_trip_is_exact() {
        let mut mission = plan(2, -123);
        mission.items[0].current = true;
        mission.items[1].param2 = 7.5;
        mission.items[1].param4 = f32::NAN;
        mission.items[1].z = 0.1;
        mission.items[2].x = -1;
        mission.items[2].y = -1_799_999_999;
        mission.items.push(MissionItem {
            seq: 3,
            command: MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            frame: MavFrame::MAV_FRAME_MISSION,
            x: 0,
            y: 0,
            ..mission.items[1].clone()
        });
        let text = mission.to_wpl();
        assert!(text.starts_with("QGC WPL 110\n0\t1\t3\t16\t"));
        let back = Mission::from_wpl(&text).expect("round trip");
        // NaN != NaN, so compare through the text form.
        assert_eq!(back.to_wpl(), text);
        assert!(back.items[1].param4.is_nan());
        assert_eq!(back.items[2].x, -1);
        assert_eq!(back.opaque_id(), mission.opaque_id());
    }

    #[test]
    fn wpl_reads_what_qgc_writes() {
        let text = "QGC WPL 110\r\n\
            0\t1\t0\t16\t0\t0\t0\t0\t-35.363262\t149.165237\t584.090027\t1\r\n\
            1\t0\t3\t16\t0.00000000\t0.00000000\t0.00000000\t0.00000000\t-35.36129145\t149.16151047\t100.000000\t1\r\n\
            2 0 2 20 0 0 0 0 0 0 0 1\n\n";
        let mission = Mission::from_wpl(text).expect("valid file");
        assert_eq!(mission.len(), 3);
        assert_eq!(mission.items[1].x, -353_612_915);
        assert_eq!(mission.items[1].y, 1_491_615_105);
        assert_eq!(
            mission.items[2].command,
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH
        );
    }

    #[test]
    fn wpl_errors_name_line_and_field() {
        let header = "QGC WPL 110\n";
        let home = "0\t1\t0\t16\t0\t0\t0\t0\t35.6\t139.7\t0\t1\n";
        let parse = |body: &str| Mission::from_wpl(&format!("{header}{home}{body}"));
        let field_error = |body: &str| match parse(body) {
            Err(WplError::Field { line, field, .. }) => (line, field),
            other => panic!("expected a field error, got {other:?}"),
        };
        assert_eq!(
            field_error("1\t0\t3\t16\t0\t0\t0\t0\tabc\t139.7\t0\t1\n"),
            (3, "lat")
        );
        assert_eq!(
            field_error("1\t0\t3\t16\t0\t0\t0\t0\t95\t139.7\t0\t1\n"),
            (3, "lat")
        );
        assert_eq!(
            field_error("1\t0\t3\t16\t0\t0\t0\t0\t35\t190\t0\t1\n"),
            (3, "lon")
        );
        assert_eq!(
            field_error("1\t0\t3\t24\t0\t0\t0\t0\t35\t139\t0\t1\n"),
            (3, "command")
        );
        assert_eq!(
            field_error("1\t0\t1\t16\t0\t0\t0\t0\t35\t139\t0\t1\n"),
            (3, "frame")
        );
        assert_eq!(
            field_error("1\t0\t2\t16\t0\t0\t0\t0\t35\t139\t0\t1\n"),
            (3, "frame")
        );
        assert_eq!(
            field_error("1\t0\t3\t16\t0\t-5\t0\t0\t35\t139\t0\t1\n"),
            (3, "param2")
        );
        assert_eq!(
            field_error("1\t2\t3\t16\t0\t0\t0\t0\t35\t139\t0\t1\n"),
            (3, "current")
        );
        assert_eq!(
            field_error("2\t0\t3\t16\t0\t0\t0\t0\t35\t139\t0\t1\n"),
            (3, "seq")
        );
        assert_eq!(
            parse("1\t0\t3\t16\t0\t0\t0\n"),
            Err(WplError::FieldCount { line: 3, found: 7 })
        );
        assert!(matches!(
            Mission::from_wpl("QGC WPL 120\n"),
            Err(WplError::Header(_))
        ));
        assert!(matches!(Mission::from_wpl(""), Err(WplError::Header(_))));
        let err = parse("1\t0\t3\t16\t0\t0\t0\t0\tabc\t139.7\t0\t1\n").expect_err("bad lat");
        assert_eq!(err.to_string(), "line 3, field lat: `abc` is not a number");
    }
}
