//! Reads a `.tlog` (each record: a big-endian u64 timestamp, then one MAVLink frame) into the
//! fit's log. The messages are folded by the companion's own `VehicleView` (ATTITUDE,
//! GLOBAL_POSITION_INT / LOCAL_POSITION_NED, WIND, NAMED_VALUE_FLOAT AppWndSpd / AppWndDir,
//! SERVO_OUTPUT_RAW), so a log is read exactly as the companion reads the live link; the
//! servo pulses become angles through the emulator's (ArduPilot sailboat SITL's) servo maps,
//! SERVO1 the rudder and SERVO4 the mainsail. A sample is taken when attitude and velocity have
//! both been updated, at most one every `SAMPLE_INTERVAL_MS`, from the first instant every
//! stream has been heard; a channel that stops or never comes is NaN, which the log check
//! reports.

use mavlink::dialects::ardupilotmega::MavMessage;

use crate::link::Decoder;
use crate::model::{Input, State, TrueWind};
use crate::protocol::servo::{ServoMap, RUDDER_CHANNEL, SAIL_CHANNEL};
use crate::vehicle_link::view::{VehicleView, AUTOPILOT_COMPONENT};

use super::log::{FitLog, LogSample};

/// Shortest time between two samples, ms (the CSV logs' interval).
pub const SAMPLE_INTERVAL_MS: u64 = 100;

/// Why a tlog was refused.
#[derive(Debug, thiserror::Error)]
pub enum TlogError {
    /// A record is cut short or a frame does not start with a MAVLink magic byte.
    #[error("tlog: record {record} at byte {offset}: {what}")]
    Corrupt {
        /// Record number (from 0).
        record: usize,
        /// Byte offset of the record.
        offset: usize,
        /// What is wrong.
        what: &'static str,
    },
    /// No ATTITUDE from any autopilot.
    #[error("tlog has no ATTITUDE message from an autopilot: nothing to fit")]
    NoAttitude,
}

/// The length of the MAVLink frame starting at `b` (None if `b` does not start one).
fn frame_len(b: &[u8]) -> Option<usize> {
    match b.first()? {
        0xFD => {
            let len = *b.get(1)? as usize;
            let signed = b.get(2)? & 0x01 != 0;
            Some(12 + len + if signed { 13 } else { 0 })
        }
        0xFE => Some(8 + *b.get(1)? as usize),
        _ => None,
    }
}

/// Parses a tlog's bytes.
pub fn parse_tlog(bytes: &[u8]) -> Result<FitLog, TlogError> {
    let mut frames = Vec::new();
    let mut at = 0usize;
    while at < bytes.len() {
        let record = frames.len();
        let corrupt = |what| TlogError::Corrupt {
            record,
            offset: at,
            what,
        };
        let frame = bytes.get(at + 8..).ok_or(corrupt("timestamp cut short"))?;
        let n = frame_len(frame).ok_or(corrupt("no MAVLink frame after the timestamp"))?;
        let frame = frame.get(..n).ok_or(corrupt("frame cut short"))?;
        frames.push(frame);
        at += 8 + n;
    }
    let mut decoder = Decoder::new();
    let mut messages = Vec::with_capacity(frames.len());
    for f in frames {
        decoder.push(f);
        // A frame the decoder does not know (another dialect) or with a bad checksum is skipped.
        while let Some(m) = decoder.next_message() {
            messages.push(m);
        }
    }
    let sysid = messages
        .iter()
        .find(|(h, m)| {
            h.component_id == AUTOPILOT_COMPONENT && matches!(m, MavMessage::ATTITUDE(_))
        })
        .and_then(|(h, _)| u8::try_from(h.system_id).ok())
        .ok_or(TlogError::NoAttitude)?;
    let mut view = VehicleView::new(sysid);
    let (rudder_map, sail_map) = (ServoMap::rudder(), ServoMap::mainsail());
    let mut samples = Vec::new();
    let mut last_ms: Option<u64> = None;
    for (h, m) in &messages {
        // A system id above 255 (MAVLink 2 only) cannot be the autopilot the view follows.
        let Ok(system) = u8::try_from(h.system_id) else {
            continue;
        };
        let from = (system, h.component_id);
        view.fold(from, m);
        if !view.is_from_vehicle(from) {
            continue;
        }
        // A sample once both attitude and velocity are newer than the last sample's: sampling
        // on one message alone would pair it with the other's previous report.
        let Some(now) = view.state_time_ms() else {
            continue;
        };
        if last_ms.is_some_and(|l| now < l + SAMPLE_INTERVAL_MS) {
            continue;
        }
        let Some(att) = view.attitude() else { continue };
        last_ms = Some(now);
        let nan = f64::NAN;
        let state = view.state().unwrap_or(State {
            heading: att.value.heading,
            heel: att.value.roll,
            yaw_rate: att.value.yaw_rate,
            roll_rate: att.value.roll_rate,
            surge: nan,
            sway: nan,
            ..State::default()
        });
        let input = match view.servo_pwm() {
            Some(p) => {
                let pwm = |ch: u8| f64::from(p.value[usize::from(ch - 1)]);
                let (r, s) = (pwm(RUDDER_CHANNEL), pwm(SAIL_CHANNEL));
                Input {
                    rudder: if rudder_map.accepts(r) {
                        rudder_map.angle(r)
                    } else {
                        nan
                    },
                    sail: if sail_map.accepts(s) {
                        sail_map.angle(s)
                    } else {
                        nan
                    },
                }
            }
            None => Input {
                sail: nan,
                rudder: nan,
            },
        };
        let wind = view.wind().unwrap_or(TrueWind {
            speed: nan,
            from: nan,
        });
        let sample = LogSample {
            t: now as f64 / 1000.0,
            state,
            input,
            wind,
        };
        // Until every stream has been heard once the log has not started: a log opens with a
        // few messages of one kind before the others, and that is not a sensor missing.
        if samples.is_empty() && !complete(&sample) {
            continue;
        }
        samples.push(sample);
    }
    Ok(FitLog { samples })
}

fn complete(s: &LogSample) -> bool {
    s.state.is_finite()
        && s.input.sail.is_finite()
        && s.input.rudder.is_finite()
        && s.wind.speed.is_finite()
        && s.wind.from.is_finite()
}
