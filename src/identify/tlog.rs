//! Reads a `.tlog` (each record: a big-endian u64 timestamp, then one MAVLink frame) into the
//! fit's log. The messages are folded by the companion's own `VehicleView` (ATTITUDE,
//! GLOBAL_POSITION_INT / LOCAL_POSITION_NED, WIND, NAMED_VALUE_FLOAT AppWndSpd / AppWndDir,
//! SERVO_OUTPUT_RAW), so a log is read exactly as the companion reads the live link; the
//! servo pulses become angles through the emulator's (ArduPilot sailboat SITL's) servo maps.
//! The rudder's and the sail's outputs come from the log's PARAM_VALUEs (`servo_outputs`; a
//! ground station fetches every parameter when it connects, so ArduPilot's tlogs hold them).
//! A sample is taken when attitude and velocity have
//! both been updated, at most one every `SAMPLE_INTERVAL_MS`, from the first instant every
//! stream has been heard; a channel that stops or never comes is NaN, which the log check
//! reports.
//!
//! The inputs are placed by their vehicle time, not by the order of the records. A ground
//! station's SERVO_OUTPUT_RAW comes at 1 to 4 Hz (the flight controller's RC_CHANNELS rate),
//! too seldom for a rudder that moves every control period: between two reports the fit would
//! integrate a stale rudder, and on a `sailmpc sim` log of Fujin that put the scales at 0.95
//! to 2.16 (README "System identification"). Where the companion sails, it logs each command it
//! sends (NAMED_VALUE_FLOAT SmpcRud / SmpcSail from component 191, stamped with the vehicle
//! time it was computed for, in force from then on). A command is used as the input from its
//! time on while the flight controller's outputs show that it passes the companion's commands
//! through: its last SERVO_OUTPUT_RAW holds the newest command or the one before (a report
//! can go out before the newest command reaches the outputs). Elsewhere the SERVO_OUTPUT_RAW
//! pulses are the input, timed by each report's own `time_usec` and averaged over each
//! sample's interval (`reported_inputs`), and a log that leans on reports sparser than
//! `MAX_SERVO_INTERVAL_MS` is refused with the stream to raise.

use mavlink::dialects::ardupilotmega::MavMessage;

use crate::companion::behind::{COMMANDED_RUDDER, COMMANDED_SAIL};
use crate::link::Decoder;
use crate::model::{Input, State, TrueWind};
use crate::protocol::named_value::float_name;
use crate::protocol::params::param_name;
use crate::protocol::servo::ServoMap;
use crate::vehicle_link::view::{VehicleView, AUTOPILOT_COMPONENT};
use crate::vehicle_link::COMPANION_COMPONENT;

use super::log::{FitLog, LogSample};
use super::reported_inputs::{interval_inputs, Reported};
use super::servo_outputs::{NoServoFunction, OutputFunctions, Pulses};

/// Shortest time between two samples, ms (the CSV logs' interval).
pub const SAMPLE_INTERVAL_MS: u64 = 100;
/// Longest median interval between SERVO_OUTPUT_RAW reports the fit accepts as its only record
/// of the inputs, ms (the MPC's control period is 500 ms).
pub const MAX_SERVO_INTERVAL_MS: u64 = 250;
/// Share of the samples that may lean on sparser reports (a log's first instants, before the
/// companion's first command, or a short manual stretch), 5 %.
const SPARSE_SHARE: f64 = 0.05;
/// A companion command older than this is not taken as the input in force, ms.
const COMMAND_FRESH_MS: u64 = 2000;
/// Two pulses within this many us are the same command.
const PULSE_MATCH_US: f64 = 2.0;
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
    /// The inputs are known only from SERVO_OUTPUT_RAW reports too far apart.
    #[error("tlog: the rudder and sail are known only from SERVO_OUTPUT_RAW, one report every {interval_s:.2} s (median), in {samples} of {total} samples; the fit needs one at least every {max_s:.2} s, or the commands the sailmpc companion logs (NAMED_VALUE_FLOAT SmpcRud / SmpcSail). Ask the flight controller for SERVO_OUTPUT_RAW at 10 Hz before logging (MAVProxy `set streamrate 10`, or MAV_CMD_SET_MESSAGE_INTERVAL for message 36, or SRn_RC_CHAN = 10)")]
    SparseInputs {
        /// Median interval between reports, s.
        interval_s: f64,
        /// Samples whose input came from the reports alone.
        samples: usize,
        /// Samples in the log.
        total: usize,
        /// The longest interval accepted, s.
        max_s: f64,
    },
    /// The log's SERVOn_FUNCTION parameters give no output the rudder's or the sail's function.
    #[error("tlog: {0}")]
    NoServoFunction(#[from] NoServoFunction),
}

/// Two pulse pairs within `PULSE_MATCH_US` of each other: the same command.
fn same(a: &Pulses, b: &Pulses) -> bool {
    (a.rudder - b.rudder).abs() <= PULSE_MATCH_US && (a.sail - b.sail).abs() <= PULSE_MATCH_US
}

/// The companion's commands (time order), paired rudder and sail by their time stamp.
#[derive(Debug, Default)]
struct Commands {
    done: Vec<Pulses>,
    /// A command whose other half has not come yet: (time, rudder, sail).
    partial: Option<(u64, Option<f64>, Option<f64>)>,
}

impl Commands {
    fn fold(&mut self, t_ms: u64, name: &str, value: f64) {
        let is_rudder = name == COMMANDED_RUDDER;
        if !(is_rudder || name == COMMANDED_SAIL) || !value.is_finite() {
            return;
        }
        let mut p = match self.partial.take() {
            Some(p) if p.0 == t_ms => p,
            _ => (t_ms, None, None),
        };
        if is_rudder {
            p.1 = Some(value);
        } else {
            p.2 = Some(value);
        }
        match p {
            (t_ms, Some(rudder), Some(sail)) => {
                // Commands arrive in time order; one out of order is dropped, not reordered.
                if self.done.last().is_none_or(|l| l.t_ms < t_ms) {
                    self.done.push(Pulses { t_ms, rudder, sail });
                }
            }
            p => self.partial = Some(p),
        }
    }

    /// The newest command at or before `t_ms`, by index.
    fn latest(&self, t_ms: u64) -> Option<usize> {
        self.done.partition_point(|c| c.t_ms <= t_ms).checked_sub(1)
    }

    /// True when `report` shows the newest command at its time or the one before.
    fn passed_through(&self, report: &Pulses) -> bool {
        let Some(k) = self.latest(report.t_ms) else {
            return false;
        };
        self.done[k.saturating_sub(1)..=k]
            .iter()
            .any(|c| same(c, report))
    }

    /// The command in force at `t_ms`, if the outputs last said they pass commands through.
    fn in_force(&self, t_ms: u64, reports: &[Pulses]) -> Option<&Pulses> {
        let r = reports.partition_point(|r| r.t_ms <= t_ms).checked_sub(1)?;
        if !self.passed_through(&reports[r]) {
            return None;
        }
        let c = &self.done[self.latest(t_ms)?];
        (t_ms - c.t_ms <= COMMAND_FRESH_MS).then_some(c)
    }
}

/// A SERVO_OUTPUT_RAW's own time, ms since boot. The view stamps a report with the latest
/// attitude or position time, which is up to a sample interval before the outputs it shows
/// (ArduPilot sends the streams at their own moments); the report carries its time in
/// microseconds in a u32, which wraps every 71.6 min, so it is widened to the value nearest
/// the view's clock `near_ms`.
fn report_time_ms(time_usec: u32, near_ms: u64) -> u64 {
    const WRAP_MS: f64 = 4_294_967.296;
    let raw = f64::from(time_usec) / 1000.0;
    let wraps = ((near_ms as f64 - raw) / WRAP_MS).round();
    (raw + wraps * WRAP_MS).max(0.0).round() as u64
}

/// Median interval between consecutive reports, ms (None with fewer than two).
fn median_interval_ms(reports: &[Pulses]) -> Option<u64> {
    let mut d: Vec<u64> = reports
        .windows(2)
        .map(|w| w[1].t_ms.saturating_sub(w[0].t_ms))
        .collect();
    d.sort_unstable();
    d.get(d.len() / 2).copied()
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
    // The outputs from the whole log's parameters first: a ground station fetches them while
    // the telemetry already streams, so the first reports come before them.
    let mut functions = OutputFunctions::default();
    for (h, m) in &messages {
        if let MavMessage::PARAM_VALUE(p) = m {
            let from_autopilot = u8::try_from(h.system_id).ok() == Some(sysid)
                && h.component_id == AUTOPILOT_COMPONENT;
            if let Some(name) = param_name(&p.param_id).filter(|_| from_autopilot) {
                functions.fold(name, f64::from(p.param_value));
            }
        }
    }
    let channels = functions.channels("SERVO_OUTPUT_RAW")?;
    let mut view = VehicleView::new(sysid);
    let (rudder_map, sail_map) = (ServoMap::rudder(), ServoMap::mainsail());
    let mut samples = Vec::new();
    let mut times = Vec::new();
    let mut reports: Vec<Pulses> = Vec::new();
    let mut commands = Commands::default();
    let mut last_ms: Option<u64> = None;
    for (h, m) in &messages {
        // A system id above 255 (MAVLink 2 only) cannot be the autopilot the view follows.
        let Ok(system) = u8::try_from(h.system_id) else {
            continue;
        };
        let from = (system, h.component_id);
        if let MavMessage::NAMED_VALUE_FLOAT(n) = m {
            if from == (sysid, COMPANION_COMPONENT) {
                commands.fold(
                    u64::from(n.time_boot_ms),
                    float_name(&n.name),
                    f64::from(n.value),
                );
            }
        }
        view.fold(from, m);
        if !view.is_from_vehicle(from) {
            continue;
        }
        if let (MavMessage::SERVO_OUTPUT_RAW(raw), Some(p)) = (m, view.servo_pwm()) {
            let pwm = |ch: u8| f64::from(p.value[usize::from(ch - 1)]);
            reports.push(Pulses {
                t_ms: report_time_ms(raw.time_usec, p.time_ms),
                rudder: pwm(channels.rudder),
                sail: pwm(channels.sail),
            });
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
        let input = match reports.last() {
            Some(p) => p.input(&rudder_map, &sail_map),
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
        times.push(now);
    }
    // Where only the reports know the inputs, each sample holds their average over its
    // interval (`reported_inputs`: a change shown by a report just after a sample belongs to
    // that sample's interval, not the next one's).
    let reported: Vec<Reported> = reports
        .iter()
        .map(|p| Reported {
            t_ms: p.t_ms,
            input: p.input(&rudder_map, &sail_map),
        })
        .collect();
    let over_intervals = interval_inputs(&reported, &times, SAMPLE_INTERVAL_MS);
    // The companion's command in force at each sample, where the outputs pass them through (a
    // command stamped at a sample's time is logged after the sample's state, so this waits for
    // the whole log).
    let mut commanded = Vec::with_capacity(samples.len());
    for ((s, &t), reported) in samples.iter_mut().zip(&times).zip(over_intervals) {
        let c = commands.in_force(t, &reports);
        match (c, reported) {
            (Some(c), _) => s.input = c.input(&rudder_map, &sail_map),
            (None, Some(input)) => s.input = input,
            (None, None) => {}
        }
        commanded.push(c.is_some());
    }
    // A log the companion sails starts with its first command: before it the outputs hold
    // whatever was there, and the next report is up to a second away.
    let first = commanded.iter().position(|&c| c).unwrap_or(0);
    samples.drain(..first);
    let from_reports = commanded[first..].iter().filter(|&&c| !c).count();
    let interval = median_interval_ms(&reports).unwrap_or(u64::MAX);
    if interval > MAX_SERVO_INTERVAL_MS && from_reports as f64 > SPARSE_SHARE * samples.len() as f64
    {
        return Err(TlogError::SparseInputs {
            interval_s: interval as f64 / 1000.0,
            samples: from_reports,
            total: samples.len(),
            max_s: MAX_SERVO_INTERVAL_MS as f64 / 1000.0,
        });
    }
    Ok(FitLog { samples })
}

/// True when every channel of `s` has a value: a log starts at its first such sample.
pub(super) fn complete(s: &LogSample) -> bool {
    s.state.is_finite()
        && s.input.sail.is_finite()
        && s.input.rudder.is_finite()
        && s.wind.speed.is_finite()
        && s.wind.from.is_finite()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::Framer;
    use crate::protocol::params::param_id;
    use mavlink::dialects::ardupilotmega::{
        MavParamType, ATTITUDE_DATA, LOCAL_POSITION_NED_DATA, PARAM_VALUE_DATA,
        SERVO_OUTPUT_RAW_DATA, WIND_DATA,
    };
    use mavlink::MavHeader;

    fn record(out: &mut Vec<u8>, t_ms: u64, msg: &MavMessage) {
        let header = MavHeader {
            system_id: 1,
            component_id: AUTOPILOT_COMPONENT,
            sequence: 0,
        };
        out.extend_from_slice(&(t_ms * 1000).to_be_bytes());
        out.extend_from_slice(&Framer::frame_as(header, msg));
    }

    /// 3 s of a boat at 1 m/s with SERVO_OUTPUT_RAW at 10 Hz: 1000 us on SERVO1, 1700 on
    /// SERVO2, 2000 on SERVO4, 1500 on SERVO6; then (as a ground station's parameter fetch
    /// comes after the first telemetry) the PARAM_VALUEs `params`.
    fn log(params: &[(&str, f32)]) -> Vec<u8> {
        let mut out = Vec::new();
        for k in 0..30u32 {
            let t = k * 100;
            let at = u64::from(t);
            let msgs = [
                MavMessage::ATTITUDE(ATTITUDE_DATA {
                    time_boot_ms: t,
                    yaw: 0.5,
                    ..Default::default()
                }),
                MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: t,
                    vx: 1.0,
                    ..Default::default()
                }),
                MavMessage::WIND(WIND_DATA {
                    direction: 270.0,
                    speed: 3.0,
                    speed_z: 0.0,
                }),
                MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                    time_usec: t * 1000,
                    servo1_raw: 1000,
                    servo2_raw: 1700,
                    servo4_raw: 2000,
                    servo6_raw: 1500,
                    ..Default::default()
                }),
            ];
            for m in &msgs {
                record(&mut out, at, m);
            }
        }
        for (i, (name, value)) in params.iter().enumerate() {
            let m = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                param_value: *value,
                param_count: 1000,
                param_index: i as u16,
                param_id: param_id(name),
                param_type: MavParamType::MAV_PARAM_TYPE_INT8,
            });
            record(&mut out, 3000, &m);
        }
        out
    }

    fn inputs_deg(bytes: &[u8]) -> Vec<(f64, f64)> {
        let log = parse_tlog(bytes).expect("the log parses");
        assert!(log.samples.len() > 20, "{} samples", log.samples.len());
        log.samples
            .iter()
            .map(|s| (s.input.rudder.to_degrees(), s.input.sail.to_degrees()))
            .collect()
    }

    #[test]
    fn outputs_follow_the_servo_function_parameters() {
        let bytes = log(&[
            ("SERVO1_FUNCTION", 0.0),
            ("SERVO2_FUNCTION", 26.0),
            ("SERVO4_FUNCTION", 0.0),
            ("SERVO6_FUNCTION", 89.0),
        ]);
        // SERVO2 1700 us: 0.4 of the rudder's +35 deg; SERVO6 1500 us: boom at 45 deg.
        for (rudder, sail) in inputs_deg(&bytes) {
            assert!((rudder - 14.0).abs() < 1e-9, "rudder {rudder} deg");
            assert!((sail - 45.0).abs() < 1e-9, "sail {sail} deg");
        }
    }

    #[test]
    fn without_parameters_servo1_is_the_rudder_and_servo4_the_sail() {
        for (rudder, sail) in inputs_deg(&log(&[])) {
            assert!((rudder + 35.0).abs() < 1e-9, "rudder {rudder} deg");
            assert!((sail - 90.0).abs() < 1e-9, "sail {sail} deg");
        }
    }

    #[test]
    fn the_sitl_sailboat_parameters_keep_servo1_and_servo4() {
        let bytes = log(&[
            ("SERVO1_FUNCTION", 26.0),
            ("SERVO3_FUNCTION", 70.0),
            ("SERVO4_FUNCTION", 89.0),
            ("SERVO5_FUNCTION", 137.0),
        ]);
        for (rudder, sail) in inputs_deg(&bytes) {
            assert!((rudder + 35.0).abs() < 1e-9 && (sail - 90.0).abs() < 1e-9);
        }
    }

    #[test]
    fn a_log_whose_rudder_output_does_something_else_is_refused() {
        let bytes = log(&[("SERVO1_FUNCTION", 70.0), ("SERVO4_FUNCTION", 89.0)]);
        match parse_tlog(&bytes) {
            Err(TlogError::NoServoFunction(NoServoFunction {
                function: 26,
                default: 1,
                found: 70,
                ..
            })) => {}
            other => panic!("expected NoServoFunction, got {other:?}"),
        }
        let msg = parse_tlog(&bytes).map(|_| ()).unwrap_err().to_string();
        assert!(
            msg.contains("SERVOn_FUNCTION 26") && msg.contains("SERVO1_FUNCTION is 70"),
            "{msg}"
        );
    }

    #[test]
    fn parameters_of_another_component_are_not_the_autopilot_s() {
        let mut bytes = log(&[]);
        let header = MavHeader {
            system_id: 1,
            component_id: COMPANION_COMPONENT,
            sequence: 0,
        };
        let m = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: 70.0,
            param_count: 1,
            param_index: 0,
            param_id: param_id("SERVO1_FUNCTION"),
            param_type: MavParamType::MAV_PARAM_TYPE_INT8,
        });
        bytes.extend_from_slice(&3_000_000u64.to_be_bytes());
        bytes.extend_from_slice(&Framer::frame_as(header, &m));
        assert!(parse_tlog(&bytes).is_ok());
    }
}
