//! QGC WPL 110, the text format QGroundControl and MAVProxy save missions in: reading one
//! (every item validated as an upload would be, errors naming line and field) and writing one
//! that reads back exactly.

use mavlink::dialects::ardupilotmega::{MavCmd, MavFrame, MavMissionResult};
use thiserror::Error;

use super::plan::{to_fixed, E7};
use super::{Mission, MissionItem};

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
    super::super::mission_commands::by_number(number)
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
