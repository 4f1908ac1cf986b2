//! Reads the flight controller's own DataFlash log (`.BIN`, from its SD card) into the fit's
//! log: the same samples the `.tlog` reader makes, from ArduPilot Rover's logged messages.
//!
//! - Attitude: ATT Roll and Yaw (heel and heading).
//! - Rates: IMU GyrX and GyrZ (body roll and yaw rate) of the gyro the primary EKF core runs
//!   on (XKF4 PI; core k uses the k-th IMU of EK3_IMU_MASK), less that core's gyro bias (XKF1
//!   GX, GZ): what ATTITUDE's rollspeed and yawspeed carry on the link.
//! - Velocity: XKF1 VN, VE of the primary core (EKF3's ground velocity), as surge and sway.
//! - Wind: WIND (AP_WindVane): DrTru / SpdTru, the true wind where the vane has a speed
//!   sensor; without one (SpdTru 0) the apparent DrApp / SpdApp with the boat's velocity added
//!   back, as the `.tlog` reader does with AppWndDir / AppWndSpd.
//! - Inputs: RCOU (C1..C14, RCO2 C15..C16) at its own TimeUS, the rudder and mainsail outputs
//!   from the log's PARM SERVOn_FUNCTION (`servo_outputs`), averaged over each sample's interval
//!   as the `.tlog` reader does with SERVO_OUTPUT_RAW (`reported_inputs`).
//!
//! Every message carries TimeUS from the same clock, so the time base is the flight
//! controller's own: no link latency, no ground-station stamps. A sample is taken at each ATT
//! record, one every `SAMPLE_INTERVAL_MS` (within `SAMPLE_SLACK_US`), while the boat is armed (ARM records), from
//! the first instant every channel has a value; a channel whose message is older than
//! `STALE_US` at a sample is NaN there, which the log check reports.
//!
//! A last record cut short is dropped and reported: that is how ArduPilot leaves its log (it
//! writes in 4 KiB blocks and keeps the file open after disarm unless LOG_FILE_DSRMROT is set;
//! the SITL firmware's log ended 23 bytes into an XKF4 record).
//!
//! Refused, with the reason and nothing else done: bytes that are not a DataFlash log; a file
//! cut short before it holds the flight (a message the fit needs not yet logged, under
//! `CUT_SPAN_US` of TimeUS); more than `MAX_SKIPPED_SHARE` of the bytes skipped as
//! corruption; a log written by another vehicle (VER / MSG name the firmware), or a Rover
//! without a sail (SAIL_ENABLE 0); a message the fit needs that the log lacks, named with the
//! setting that logs it (`NEEDED`); a unit the reader does not know.

use crate::model::{true_wind, wrap_2pi, ApparentWind, Input, State, TrueWind};
use crate::protocol::servo::ServoMap;
use crate::vehicle_link::view::body_velocity;

use super::dataflash::{looks_like_dataflash, DataFlash, Integrity, Record};
use super::log::{FitLog, LogSample};
use super::reported_inputs::{interval_inputs, Reported};
use super::servo_outputs::{NoServoFunction, OutputFunctions, Pulses};
use super::tlog::{complete, SAMPLE_INTERVAL_MS};

/// Largest share of a log's bytes that may be skipped as corruption (resynchronised on the
/// next header) before the log is refused, 1 %.
pub const MAX_SKIPPED_SHARE: f64 = 0.01;
/// A log cut short that spans less than this (TimeUS, us) and lacks a message the fit needs is
/// refused as cut before its flight; a longer one as lacking the message.
pub const CUT_SPAN_US: u64 = 5_000_000;
/// A message older than this at a sample gives no value there, us.
pub const STALE_US: u64 = 1_000_000;
/// A sample is due this much before `SAMPLE_INTERVAL_MS` has passed, us: ATT's TimeUS jitters
/// by a few tens of us about its period, and without slack five 20 ms periods can fall short of
/// 100 ms and the sample go to the sixth (8.4 samples a second on a 50 Hz ATT, not 10).
const SAMPLE_SLACK_US: u64 = 5_000;
/// Outputs RCOU carries (C1..C14); RCO2 carries C15.. .
const RCOU_OUTPUTS: u8 = 14;
/// Most IMUs and EKF cores followed.
const INSTANCES: usize = 8;

/// A message the fit needs, what it gives, and what makes ArduPilot log it (measured on the
/// firmware in ../shared/ardupilot: with the bit cleared the message is absent).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Needed {
    /// Message name.
    pub name: &'static str,
    /// Its columns the reader uses.
    pub columns: &'static [&'static str],
    /// What the fit takes from it.
    pub what: &'static str,
    /// The setting that logs it.
    pub setting: &'static str,
}

/// The messages read, in the order a refusal names them.
pub const NEEDED: [Needed; 5] = [
    Needed {
        name: "ATT",
        columns: &["Roll", "Yaw"],
        what: "attitude: heel and heading",
        setting: "LOG_BITMASK bit ATTITUDE_FAST (1; ATT at the loop rate) or ATTITUDE_MED (2; 10 Hz)",
    },
    Needed {
        name: "XKF1",
        columns: &["C", "VN", "VE", "GX", "GZ"],
        what: "EKF3's velocity and gyro bias",
        setting: "LOG_BITMASK bit ATTITUDE_FAST (1) or ATTITUDE_MED (2), with EKF3 running (AHRS_EKF_TYPE 3)",
    },
    Needed {
        name: "IMU",
        columns: &["I", "GyrX", "GyrZ"],
        what: "the gyro: roll and yaw rates",
        setting: "LOG_BITMASK bit IMU (128)",
    },
    Needed {
        name: "RCOU",
        columns: &["C1"],
        what: "the servo outputs: rudder and mainsail",
        setting: "LOG_BITMASK bit RC (16384)",
    },
    Needed {
        name: "WIND",
        columns: &["DrTru", "SpdTru", "DrApp", "SpdApp"],
        what: "the wind vane: apparent and true wind",
        setting: "a wind vane (WNDVN_TYPE, and WNDVN_SPEED_TYPE for its speed); AP_WindVane logs WIND whenever the vane is enabled, whatever LOG_BITMASK says",
    },
];

/// A message the log lacks.
#[derive(Debug, Clone, PartialEq)]
pub struct Lacking {
    /// What is needed.
    pub needed: Needed,
    /// The column it lacks (None: no record of the message at all).
    pub column: Option<&'static str>,
}

impl std::fmt::Display for Lacking {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = &self.needed;
        match self.column {
            None => write!(f, "{} ({}; logged with {})", n.name, n.what, n.setting),
            Some(c) => write!(
                f,
                "{}.{} ({}: the log's {} has no {} column; ArduPilot 4.x logs it)",
                n.name, c, n.what, n.name, c
            ),
        }
    }
}

/// Why a DataFlash log was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BinLogError {
    /// The bytes do not start as a DataFlash log does.
    #[error("not an ArduPilot DataFlash log: {0}")]
    NotDataFlash(String),
    /// The file ends before the flight: cut inside a record, with messages the fit needs not
    /// yet logged.
    #[error("DataFlash log cut short: it ends inside a {name} record at byte {offset} ({have} of its {need} bytes), before it holds {lacks}: the copy is incomplete; copy the whole file from the SD card again")]
    Truncated {
        /// Offset of the cut record.
        offset: usize,
        /// Its message name (empty: only part of a header).
        name: String,
        /// Bytes present.
        have: usize,
        /// Bytes needed.
        need: usize,
        /// What the log does not hold because of the cut.
        lacks: String,
    },
    /// Too much of the log is not records.
    #[error("DataFlash log corrupted: {skipped} of its {bytes} bytes ({percent:.2} %) are not records, in {runs} places from byte {first}; at most {max_percent:.1} % may be skipped: copy the file from the SD card again, or check the card")]
    Corrupt {
        /// Bytes skipped.
        skipped: usize,
        /// Bytes in the log.
        bytes: usize,
        /// Share skipped, %.
        percent: f64,
        /// Stretches skipped.
        runs: usize,
        /// Offset of the first.
        first: usize,
        /// The largest share accepted, %.
        max_percent: f64,
    },
    /// Written by another ArduPilot vehicle.
    #[error("the log was written by {firmware} (its VER / MSG records), not by ArduPilot Rover: identify fits a sailboat, which ArduPilot sails as a Rover (FRAME_CLASS 2, SAIL_ENABLE 1)")]
    OtherVehicle {
        /// The firmware string.
        firmware: String,
    },
    /// Names no firmware.
    #[error("the log does not say which firmware wrote it (no VER record, no MSG naming ArduRover, ArduCopter, ArduPlane ...): identify reads ArduPilot Rover logs only")]
    UnknownVehicle,
    /// A Rover without a sail.
    #[error("the log is {firmware}'s with SAIL_ENABLE {sail_enable}: not a sailboat; identify fits a sail and a rudder (SAIL_ENABLE 1)")]
    NotSailboat {
        /// The firmware string.
        firmware: String,
        /// SAIL_ENABLE.
        sail_enable: f64,
    },
    /// Messages the fit needs are absent.
    #[error("the DataFlash log lacks {}", .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    Lacks(Vec<Lacking>),
    /// A column in a unit the reader does not convert.
    #[error("DataFlash log: {message}.{column} is in {unit:?}; identify reads it in {expected}")]
    Unit {
        /// Message.
        message: &'static str,
        /// Column.
        column: &'static str,
        /// The log's unit.
        unit: String,
        /// The units accepted.
        expected: &'static str,
    },
    /// The SERVOn_FUNCTIONs give no rudder or sail output.
    #[error("DataFlash log: {0}")]
    NoServoFunction(#[from] NoServoFunction),
}

/// A DataFlash log read for the fit.
#[derive(Debug, Clone)]
pub struct BinLog {
    /// The samples.
    pub log: FitLog,
    /// What the reader skipped.
    pub integrity: Integrity,
    /// The firmware that wrote it (VER FWS, or its MSG).
    pub firmware: String,
    /// Median interval between RCOU records, s.
    pub rcou_interval_s: f64,
}

impl BinLog {
    /// One line on the reading: records, skipped bytes, firmware.
    pub fn summary(&self) -> String {
        let i = &self.integrity;
        let skipped = if i.skipped_bytes == 0 {
            "none skipped".to_string()
        } else {
            format!(
                "{} corrupted bytes skipped in {} places (resynchronised on the next record)",
                i.skipped_bytes, i.skipped_runs
            )
        };
        let cut = match &i.truncated {
            Some(t) => format!(
                "; the last record ({} at byte {}, {} of {} bytes) is cut short, as a log still \
                 open at power-off is, and dropped",
                t.name, t.offset, t.have, t.need
            ),
            None => String::new(),
        };
        format!(
            "DataFlash log of {}: {} records, {skipped}{cut}; RCOU every {:.2} s; {} samples over \
             {:.1} s",
            self.firmware,
            i.records,
            self.rcou_interval_s,
            self.log.samples.len(),
            self.log.duration()
        )
    }
}

/// Firmware names that start ArduPilot's firmware strings, and whether each is Rover.
const FIRMWARES: [(&str, bool); 8] = [
    ("ArduRover", true),
    ("APMrover2", true),
    ("ArduCopter", false),
    ("ArduPlane", false),
    ("ArduSub", false),
    ("AntennaTracker", false),
    ("Blimp", false),
    ("AP_Periph", false),
];

/// The firmware string: VER's FWS, else the first MSG that is one.
fn firmware(df: &DataFlash) -> Option<String> {
    let named = |s: &str| FIRMWARES.iter().any(|(n, _)| s.starts_with(n));
    df.messages("VER")
        .filter_map(|r| r.text("FWS"))
        .find(|s| named(s))
        .or_else(|| {
            df.messages("MSG")
                .filter_map(|r| r.text("Message"))
                .find(|s| named(s))
        })
}

/// Scale from a column's unit to radians (angles).
fn angle_unit(r: &Record, message: &'static str, column: &'static str) -> Result<f64, BinLogError> {
    match r.unit(column) {
        "" | "deg" | "degheading" => Ok(std::f64::consts::PI / 180.0),
        "cdeg" | "cdegheading" => Ok(std::f64::consts::PI / 18_000.0),
        "rad" => Ok(1.0),
        u => Err(unit_error(message, column, u, "deg or rad")),
    }
}

/// Scale from a column's unit to rad/s.
fn rate_unit(r: &Record, message: &'static str, column: &'static str) -> Result<f64, BinLogError> {
    match r.unit(column) {
        "" | "rad/s" => Ok(1.0),
        "deg/s" => Ok(std::f64::consts::PI / 180.0),
        u => Err(unit_error(message, column, u, "rad/s or deg/s")),
    }
}

/// Scale from a column's unit to m/s.
fn speed_unit(r: &Record, message: &'static str, column: &'static str) -> Result<f64, BinLogError> {
    match r.unit(column) {
        "" | "m/s" => Ok(1.0),
        u => Err(unit_error(message, column, u, "m/s")),
    }
}

fn unit_error(
    message: &'static str,
    column: &'static str,
    unit: &str,
    expected: &'static str,
) -> BinLogError {
    BinLogError::Unit {
        message,
        column,
        unit: unit.to_string(),
        expected,
    }
}

/// Checks the log holds every message of `NEEDED` with its columns.
fn lacking(df: &DataFlash) -> Vec<Lacking> {
    let mut out = Vec::new();
    for n in NEEDED {
        if df.messages(n.name).next().is_none() {
            out.push(Lacking {
                needed: n,
                column: None,
            });
            continue;
        }
        let format = df.format(n.name);
        if let Some(c) = n
            .columns
            .iter()
            .find(|c| format.and_then(|f| f.column(c)).is_none())
        {
            out.push(Lacking {
                needed: n,
                column: Some(c),
            });
        }
    }
    out
}

/// The IMU EKF3 core `core` runs on: the core-th set bit of EK3_IMU_MASK.
fn imu_of_core(mask: Option<u32>, core: usize) -> usize {
    match mask {
        Some(m) => (0..32)
            .filter(|b| m & (1 << b) != 0)
            .nth(core)
            .unwrap_or(core),
        None => core,
    }
}

/// A stamped value.
#[derive(Debug, Clone, Copy)]
struct At<T> {
    t_us: u64,
    v: T,
}

/// Whether an ATT at `t_us` is the next sample after one at `last_us` (ATT in time order, so
/// `t_us >= last_us`; in differences, as a TimeUS can be anything up to u64::MAX).
fn sample_due(last_us: Option<u64>, t_us: u64) -> bool {
    last_us.is_none_or(|l| t_us.saturating_sub(l) + SAMPLE_SLACK_US >= SAMPLE_INTERVAL_MS * 1000)
}

/// The last of `x` (time-ordered) stamped at or before `now_us`.
fn latest<T>(x: &[At<T>], now_us: u64) -> Option<&At<T>> {
    let k = x.partition_point(|a| a.t_us <= now_us);
    k.checked_sub(1).map(|j| &x[j])
}

/// The value of `x` at `now_us`, if its last record then is at most `STALE_US` old.
fn fresh<T: Copy>(x: &[At<T>], now_us: u64) -> Option<T> {
    latest(x, now_us)
        .filter(|a| now_us - a.t_us <= STALE_US)
        .map(|a| a.v)
}

/// The log's streams, each in time order.
#[derive(Debug, Default)]
struct Streams {
    arm: Vec<At<bool>>,
    att: Vec<At<(f64, f64)>>,
    imu: [Vec<At<(f64, f64)>>; INSTANCES],
    ekf: [Vec<At<EkfRecord>>; INSTANCES],
    primary: Vec<At<usize>>,
    wind: Vec<At<WindRecord>>,
}

impl Streams {
    /// Orders each stream by time (a log is in time order; a stable sort keeps it so).
    fn sort(&mut self) {
        fn by_time<T>(v: &mut [At<T>]) {
            v.sort_by_key(|a| a.t_us);
        }
        by_time(&mut self.arm);
        by_time(&mut self.att);
        self.imu.iter_mut().for_each(|v| by_time(v));
        self.ekf.iter_mut().for_each(|v| by_time(v));
        by_time(&mut self.primary);
        by_time(&mut self.wind);
    }
}

fn index(r: &Record, column: &str) -> Option<usize> {
    let i = r.f64(column)?;
    (i >= 0.0 && i < INSTANCES as f64).then_some(i as usize)
}

/// The wind a WIND record gives: (true direction from, rad; true speed; apparent angle, rad;
/// apparent speed).
type WindRecord = (f64, f64, f64, f64);

/// What an XKF1 record gives: (velocity north, east, m/s; gyro bias x, z, rad/s).
type EkfRecord = (f64, f64, f64, f64);

/// Parses a DataFlash log's bytes.
pub fn parse_bin(bytes: &[u8]) -> Result<BinLog, BinLogError> {
    if !looks_like_dataflash(bytes) {
        let head: Vec<String> = bytes.iter().take(4).map(|b| format!("{b:02x}")).collect();
        return Err(BinLogError::NotDataFlash(format!(
            "it starts with bytes [{}], not with a record header a3 95",
            head.join(" ")
        )));
    }
    let df = DataFlash::read(bytes);
    let integ = df.integrity.clone();
    // A cut last record is how ArduPilot leaves its log (it writes 4 KiB blocks and keeps the
    // file open after disarm): it is dropped and reported. A cut before the flight is refused:
    // a cut log shorter than `CUT_SPAN_US` that lacks what the fit needs lacks it for the cut,
    // a longer one for its settings (every message read comes at 10 Hz or more from arming on).
    let (lo, hi) = df
        .records()
        .filter_map(|r| r.time_us())
        .fold((u64::MAX, 0), |(lo, hi), t| (lo.min(t), hi.max(t)));
    let short = hi.saturating_sub(lo) < CUT_SPAN_US;
    let cut = |lacks: String| {
        let t = integ.truncated.as_ref().filter(|_| short)?;
        Some(BinLogError::Truncated {
            offset: t.offset,
            name: if t.name.is_empty() {
                "record header".to_string()
            } else {
                t.name.clone()
            },
            have: t.have,
            need: t.need,
            lacks,
        })
    };
    if df.format("FMT").is_none() || df.records().nth(1).is_none() {
        return Err(
            cut("any record past the first".to_string()).unwrap_or_else(|| {
                BinLogError::NotDataFlash("no FMT records describe its messages".to_string())
            }),
        );
    }
    let share = integ.skipped_bytes as f64 / integ.bytes.max(1) as f64;
    if share > MAX_SKIPPED_SHARE {
        return Err(BinLogError::Corrupt {
            skipped: integ.skipped_bytes,
            bytes: integ.bytes,
            percent: 100.0 * share,
            runs: integ.skipped_runs,
            first: integ.first_skip.unwrap_or(0),
            max_percent: 100.0 * MAX_SKIPPED_SHARE,
        });
    }
    let names = || {
        let l: Vec<&str> = lacking(&df).iter().map(|l| l.needed.name).collect();
        l.join(", ")
    };
    let Some(firmware) = firmware(&df) else {
        return Err(cut(format!("VER, {}", names())).unwrap_or(BinLogError::UnknownVehicle));
    };
    let is_rover = FIRMWARES
        .iter()
        .any(|(n, rover)| *rover && firmware.starts_with(n));
    if !is_rover {
        return Err(BinLogError::OtherVehicle { firmware });
    }
    // Parameters: the log opens with all of them; a later PARM (a change in flight) wins.
    let mut functions = OutputFunctions::default();
    let mut sail_enable = None;
    let mut imu_mask = None;
    for r in df.messages("PARM") {
        let (Some(name), Some(value)) = (r.text("Name"), r.f64("Value")) else {
            continue;
        };
        functions.fold(&name, value);
        match name.as_str() {
            "SAIL_ENABLE" => sail_enable = Some(value),
            "EK3_IMU_MASK" if value.is_finite() && value >= 0.0 => imu_mask = Some(value as u32),
            _ => {}
        }
    }
    if let Some(s) = sail_enable.filter(|s| *s == 0.0) {
        return Err(BinLogError::NotSailboat {
            firmware,
            sail_enable: s,
        });
    }
    let missing = lacking(&df);
    if !missing.is_empty() {
        return Err(cut(names()).unwrap_or(BinLogError::Lacks(missing)));
    }
    let channels = functions.channels("RCOU")?;
    let (rudder_map, sail_map) = (ServoMap::rudder(), ServoMap::mainsail());

    // The streams first, each in time order: a sample at an ATT's TimeUS takes the records
    // stamped at or before it, and ArduPilot writes the IMU and XKF1 of the same loop after the
    // ATT, so file order would hand every sample the previous loop's gyro and velocity.
    let mut s = Streams::default();
    let mut rcou: Option<At<[f64; RCOU_OUTPUTS as usize]>> = None;
    let mut reports: Vec<Reported> = Vec::new();
    let mut report_us: Vec<u64> = Vec::new();
    let high = channels.rudder.max(channels.sail) > RCOU_OUTPUTS;
    for r in df.records() {
        let Some(t) = r.time_us() else { continue };
        match r.format.name.as_str() {
            "ARM" => {
                if let Some(a) = r.f64("ArmState") {
                    s.arm.push(At {
                        t_us: t,
                        v: a != 0.0,
                    });
                }
            }
            "IMU" => {
                let k = rate_unit(&r, "IMU", "GyrX")?;
                let kz = rate_unit(&r, "IMU", "GyrZ")?;
                if let (Some(i), Some(x), Some(z)) = (index(&r, "I"), r.f64("GyrX"), r.f64("GyrZ"))
                {
                    s.imu[i].push(At {
                        t_us: t,
                        v: (x * k, z * kz),
                    });
                }
            }
            "XKF1" => {
                let kv = speed_unit(&r, "XKF1", "VN")?;
                let kb = rate_unit(&r, "XKF1", "GX")?;
                if let (Some(c), Some(vn), Some(ve), Some(gx), Some(gz)) = (
                    index(&r, "C"),
                    r.f64("VN"),
                    r.f64("VE"),
                    r.f64("GX"),
                    r.f64("GZ"),
                ) {
                    s.ekf[c].push(At {
                        t_us: t,
                        v: (vn * kv, ve * kv, gx * kb, gz * kb),
                    });
                }
            }
            "XKF4" => {
                if let Some(p) = index(&r, "PI") {
                    s.primary.push(At { t_us: t, v: p });
                }
            }
            "WIND" => {
                let kd = angle_unit(&r, "WIND", "DrTru")?;
                let ka = angle_unit(&r, "WIND", "DrApp")?;
                let ks = speed_unit(&r, "WIND", "SpdTru")?;
                if let (Some(d), Some(sp), Some(da), Some(sa)) = (
                    r.f64("DrTru"),
                    r.f64("SpdTru"),
                    r.f64("DrApp"),
                    r.f64("SpdApp"),
                ) {
                    s.wind.push(At {
                        t_us: t,
                        v: (d * kd, sp * ks, da * ka, sa * ks),
                    });
                }
            }
            "RCOU" => {
                let mut c = [f64::NAN; RCOU_OUTPUTS as usize];
                for (i, v) in c.iter_mut().enumerate() {
                    *v = r.f64(OUTPUT_COLUMNS[i]).unwrap_or(f64::NAN);
                }
                rcou = Some(At { t_us: t, v: c });
                if !high {
                    push_report(
                        &mut reports,
                        &mut report_us,
                        t,
                        &c,
                        &[],
                        channels,
                        &rudder_map,
                        &sail_map,
                    );
                }
            }
            "RCO2" if high => {
                if let Some(low) = rcou.filter(|l| l.t_us == t) {
                    let hi: Vec<f64> = ["C15", "C16"]
                        .iter()
                        .map(|c| r.f64(c).unwrap_or(f64::NAN))
                        .collect();
                    push_report(
                        &mut reports,
                        &mut report_us,
                        t,
                        &low.v,
                        &hi,
                        channels,
                        &rudder_map,
                        &sail_map,
                    );
                }
            }
            "ATT" => {
                let k = angle_unit(&r, "ATT", "Roll")?;
                let ky = angle_unit(&r, "ATT", "Yaw")?;
                if let (Some(roll), Some(yaw)) = (r.f64("Roll"), r.f64("Yaw")) {
                    s.att.push(At {
                        t_us: t,
                        v: (roll * k, wrap_2pi(yaw * ky)),
                    });
                }
            }
            _ => {}
        }
    }
    s.sort();
    // Before the first ARM record the boat is in the state that record leaves.
    let armed_before = s.arm.first().is_none_or(|a| !a.v);
    let mut samples: Vec<LogSample> = Vec::new();
    let mut times_us: Vec<u64> = Vec::new();
    for a in &s.att {
        let t = a.t_us;
        let armed = latest(&s.arm, t).map_or(armed_before, |x| x.v);
        if !(armed && sample_due(times_us.last().copied(), t)) {
            continue;
        }
        let primary = latest(&s.primary, t).map_or(0, |p| p.v);
        let gyro_imu = imu_of_core(imu_mask, primary);
        samples.push(sample_at(
            t,
            Some(a.v),
            s.imu.get(gyro_imu).and_then(|x| fresh(x, t)),
            fresh(&s.ekf[primary], t),
            fresh(&s.wind, t),
        ));
        times_us.push(t);
    }
    // Inputs: each sample's interval average of the RCOU outputs placed by their own time; no
    // input where the last RCOU is stale.
    let times_ms: Vec<u64> = times_us.iter().map(|t| t / 1000).collect();
    let inputs = interval_inputs(&reports, &times_ms, SAMPLE_INTERVAL_MS);
    for ((s, &t), input) in samples.iter_mut().zip(&times_us).zip(inputs) {
        let k = report_us.partition_point(|&r| r <= t);
        let last = k.checked_sub(1).map(|j| report_us[j]);
        if let (Some(i), Some(l)) = (input, last) {
            if t - l <= STALE_US {
                s.input = i;
            }
        }
    }
    let first = samples.iter().position(complete).unwrap_or(samples.len());
    samples.drain(..first);
    let mut d: Vec<u64> = report_us.windows(2).map(|w| w[1] - w[0]).collect();
    d.sort_unstable();
    let rcou_interval_s = d.get(d.len() / 2).map_or(f64::NAN, |&u| u as f64 / 1e6);
    Ok(BinLog {
        log: FitLog { samples },
        integrity: integ,
        firmware,
        rcou_interval_s,
    })
}

/// RCOU's output columns.
const OUTPUT_COLUMNS: [&str; RCOU_OUTPUTS as usize] = [
    "C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8", "C9", "C10", "C11", "C12", "C13", "C14",
];

/// The rudder's and sail's pulses of one RCOU (and RCO2 `high`: C15, C16) as a report.
#[allow(clippy::too_many_arguments)]
fn push_report(
    reports: &mut Vec<Reported>,
    report_us: &mut Vec<u64>,
    t_us: u64,
    low: &[f64],
    high: &[f64],
    channels: super::servo_outputs::ServoChannels,
    rudder_map: &ServoMap,
    sail_map: &ServoMap,
) {
    let pwm = |ch: u8| {
        let i = usize::from(ch.saturating_sub(1));
        let v = if i < low.len() {
            low.get(i)
        } else {
            high.get(i - low.len())
        };
        v.copied().unwrap_or(f64::NAN)
    };
    if report_us.last().is_some_and(|&l| t_us <= l) {
        return;
    }
    let p = Pulses {
        t_ms: t_us / 1000,
        rudder: pwm(channels.rudder),
        sail: pwm(channels.sail),
    };
    reports.push(Reported {
        t_ms: p.t_ms,
        input: p.input(rudder_map, sail_map),
    });
    report_us.push(t_us);
}

/// One sample from the latest values (None: stale or never heard); inputs come later.
fn sample_at(
    t_us: u64,
    att: Option<(f64, f64)>,
    gyro: Option<(f64, f64)>,
    ekf: Option<EkfRecord>,
    wind: Option<WindRecord>,
) -> LogSample {
    let nan = f64::NAN;
    let (heel, heading) = att.unwrap_or((nan, nan));
    let (bias_x, bias_z) = ekf.map_or((nan, nan), |e| (e.2, e.3));
    let (roll_rate, yaw_rate) = gyro.map_or((nan, nan), |g| (g.0 - bias_x, g.1 - bias_z));
    let (surge, sway) = ekf.map_or((nan, nan), |e| body_velocity(e.0, e.1, heading, heel));
    let state = State {
        north: 0.0,
        east: 0.0,
        heading,
        heel,
        surge,
        sway,
        yaw_rate,
        roll_rate,
    };
    let wind = match wind {
        Some((from, speed, _, _)) if speed > 0.0 => TrueWind {
            speed,
            from: wrap_2pi(from),
        },
        Some((_, _, angle, speed)) if speed > 0.0 => {
            true_wind(&state, &ApparentWind { speed, angle })
        }
        _ => TrueWind {
            speed: nan,
            from: nan,
        },
    };
    LogSample {
        t: t_us as f64 / 1e6,
        state,
        input: Input {
            sail: nan,
            rudder: nan,
        },
        wind,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_is_due_a_sample_interval_on_whatever_the_clock() {
        assert!(sample_due(None, 0));
        assert!(!sample_due(Some(1_000_000), 1_094_999));
        assert!(sample_due(Some(1_000_000), 1_095_000));
        // Found by the fuzz target `dataflash`: TimeUS near u64::MAX overflowed the sum.
        assert!(sample_due(Some(u64::MAX - 100_000), u64::MAX));
        assert!(!sample_due(Some(u64::MAX - 50_000), u64::MAX - 10));
    }

    #[test]
    fn ekf_cores_run_on_the_imus_of_the_mask() {
        assert_eq!(imu_of_core(None, 1), 1);
        assert_eq!(imu_of_core(Some(3), 1), 1);
        assert_eq!(imu_of_core(Some(0b110), 0), 1);
        assert_eq!(imu_of_core(Some(0b110), 1), 2);
    }

    #[test]
    fn not_dataflash_bytes_are_refused_by_their_first_bytes() {
        match parse_bin(b"\xfe\x09hello") {
            Err(BinLogError::NotDataFlash(why)) => assert!(why.contains("[fe 09 68 65]"), "{why}"),
            other => panic!("{other:?}"),
        }
    }
}
