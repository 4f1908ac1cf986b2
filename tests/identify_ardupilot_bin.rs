//! `identify` on the DataFlash logs (`.BIN`) ArduPilot Rover's own SITL sailboat writes
//! (`--model sailboat`, the firmware in ../shared/ardupilot, default LOG_BITMASK 65535),
//! recorded with tools/record_ardupilot_tlog.py `--bin` and cut to test size with
//! tools/cut_dataflash.py (tests/data/ardupilot/):
//!
//! - `manoeuvre.BIN`: the MANUAL identification manoeuvre (the same flight as a 10 Hz tlog, see
//!   tests/identify_ardupilot.rs), its first 138 s armed, ATT / IMU 0 / XKF1 core 0 thinned to
//!   10 Hz, WIND to 5 Hz, RCOU whole (10 Hz), made with
//!   `tools/record_ardupilot_tlog.py --manoeuvre --servo-hz 10 --out
//!   out/ardupilot/manoeuvre.tlog --bin out/ardupilot/manoeuvre.BIN` and `tools/cut_dataflash.py
//!   out/ardupilot/manoeuvre.BIN tests/data/ardupilot/manoeuvre.BIN --keep ATT:5 --keep
//!   IMU:5:0 --keep XKF1:5:0 --keep XKF4:50:0 --keep RCOU --keep WIND:5 --to-s 190`.
//!   `manoeuvre.BIN.dfreader.csv` is what pymavlink's DFReader reads of it
//!   (tools/dfreader_reference.py).
//! - `auto.BIN`: the four-point mission in AUTO with MAVProxy's default stream rates (whose tlog
//!   identify refuses for SERVO_OUTPUT_RAW every 0.26 s), its first 138 s, ATT / IMU / XKF1 /
//!   WIND thinned to 5 Hz, RCOU whole: the same recorder without `--manoeuvre --servo-hz`,
//!   cut with `:10` in place of `:5`.
//!
//! The refusals are tested on these logs cut, corrupted or rewritten here. No SITL runs.

use std::path::Path;

use sailmpc::identify::{
    identify, parse_bin, BaseBoat, BinLogError, Coefficient, DataFlash, FitConfig, FitLog,
    IdentifyError, LogRequirements, LogSample, Value,
};

fn data(name: &str) -> Vec<u8> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/ardupilot")
        .join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

fn manoeuvre() -> Vec<u8> {
    data("manoeuvre.BIN")
}

fn span(log: &FitLog, f: impl Fn(&LogSample) -> f64) -> (f64, f64) {
    log.samples
        .iter()
        .map(f)
        .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)))
}

fn std_dev(log: &FitLog, f: impl Fn(&LogSample) -> f64) -> f64 {
    let n = log.samples.len() as f64;
    let m = log.samples.iter().map(&f).sum::<f64>() / n;
    (log.samples.iter().map(|s| (f(s) - m).powi(2)).sum::<f64>() / n).sqrt()
}

fn refusal(bytes: &[u8]) -> BinLogError {
    match parse_bin(bytes) {
        Err(e) => e,
        Ok(b) => panic!("read, not refused: {}", b.summary()),
    }
}

/// `bytes` without the records of the messages `names`.
fn without(bytes: &[u8], names: &[&str]) -> Vec<u8> {
    let df = DataFlash::read(bytes);
    let mut out = Vec::with_capacity(bytes.len());
    for r in df.records() {
        if !names.contains(&r.format.name.as_str()) {
            out.extend_from_slice(&bytes[r.offset..r.offset + r.format.len]);
        }
    }
    out
}

/// `bytes` with every occurrence of `from` overwritten by `to` (NUL-padded to its length).
fn rewrite(bytes: &[u8], from: &str, to: &str) -> Vec<u8> {
    assert!(to.len() <= from.len());
    let mut out = bytes.to_vec();
    let mut new = to.as_bytes().to_vec();
    new.resize(from.len(), 0);
    let mut n = 0;
    let mut i = 0;
    while let Some(k) = out[i..]
        .windows(from.len())
        .position(|w| w == from.as_bytes())
    {
        out[i + k..i + k + from.len()].copy_from_slice(&new);
        i += k + from.len();
        n += 1;
    }
    assert!(n > 0, "{from:?} is not in the log");
    out
}

/// `bytes` with PARM `name`'s Value set to `value`.
fn with_param(bytes: &[u8], name: &str, value: f32) -> Vec<u8> {
    let df = DataFlash::read(bytes);
    let mut out = bytes.to_vec();
    let mut n = 0;
    for r in df.messages("PARM") {
        if r.text("Name").as_deref() == Some(name) {
            // PARM is QNff: TimeUS, Name, Value, Default.
            let at = r.offset + 3 + 8 + 16;
            out[at..at + 4].copy_from_slice(&value.to_le_bytes());
            n += 1;
        }
    }
    assert!(n > 0, "no PARM {name}");
    out
}

#[test]
fn the_reader_reads_what_dfreader_reads() {
    let bytes = manoeuvre();
    let df = DataFlash::read(&bytes);
    assert_eq!(df.integrity.skipped_bytes, 0);
    assert_eq!(df.integrity.truncated, None);
    assert_eq!(df.integrity.bad_formats, 0);
    let text = String::from_utf8(data("manoeuvre.BIN.dfreader.csv")).expect("UTF-8");
    let mut rows = csv::Reader::from_reader(text.as_bytes());
    let mut checked = 0;
    for row in rows.records() {
        let row = row.expect("a CSV row");
        let (name, which, column, want) = (&row[0], &row[1], &row[2], &row[3]);
        let records: Vec<_> = df.messages(name).collect();
        if which == "count" {
            assert_eq!(records.len().to_string(), want, "{name} records");
            continue;
        }
        let r = if which == "first" {
            records.first()
        } else {
            records.last()
        }
        .unwrap_or_else(|| panic!("no {name}"));
        let got = r
            .get(column)
            .unwrap_or_else(|| panic!("{name}.{column} missing"));
        match got {
            Value::Text(s) => assert_eq!(s, want, "{name} {which} {column}"),
            v => {
                let g = v.as_f64().expect("a number");
                let w: f64 = want.parse().expect("DFReader's number");
                assert!(
                    g == w || (g.is_nan() && w.is_nan()) || (g - w).abs() <= 1e-12 * w.abs(),
                    "{name} {which} {column}: {g} here, {w} in DFReader"
                );
            }
        }
        checked += 1;
    }
    assert!(checked > 200, "{checked} values compared");
    // The units of what identify reads, from FMTU and UNIT.
    let att = df.messages("ATT").next().expect("ATT");
    assert_eq!((att.unit("Roll"), att.unit("Yaw")), ("deg", "degheading"));
    let imu = df.messages("IMU").next().expect("IMU");
    assert_eq!(imu.unit("GyrZ"), "rad/s");
}

#[test]
fn the_manoeuvre_bin_reads_as_the_tlog_of_the_same_flight_does() {
    let bin = parse_bin(&manoeuvre()).expect("the manoeuvre .BIN reads");
    eprintln!("{}", bin.summary());
    let log = &bin.log;
    assert!(
        bin.firmware.starts_with("ArduRover V4.7.0-dev"),
        "{}",
        bin.firmware
    );
    assert_eq!(bin.integrity.skipped_bytes, 0);
    // RCOU at its logged 10 Hz, each record with its own TimeUS.
    assert!(
        (bin.rcou_interval_s - 0.1).abs() < 0.002,
        "{}",
        bin.rcou_interval_s
    );
    // A sample every 100 ms from ATT (thinned to 10 Hz here, 50 Hz on the card).
    assert!(log.samples.len() > 1350, "{} samples", log.samples.len());
    assert!(log.duration() > 135.0, "{} s", log.duration());
    log.check(&LogRequirements::default())
        .expect("the log passes the checks");
    // WIND's true wind: SIM_WIND_SPD 3 from SIM_WIND_DIR 270.
    let (w_lo, w_hi) = span(log, |s| s.wind.speed);
    let (d_lo, d_hi) = span(log, |s| s.wind.from.to_degrees());
    eprintln!("wind {w_lo:.2} to {w_hi:.2} m/s, from {d_lo:.1} to {d_hi:.1} deg");
    assert!(w_lo > 2.0 && w_hi < 3.5);
    assert!(d_lo > 265.0 && d_hi < 275.0);
    // SERVO1 (function 26) zig-zags and SERVO4 (function 89) sweeps.
    assert!(std_dev(log, |s| s.input.rudder).to_degrees() > 10.0);
    let (sail_lo, sail_hi) = span(log, |s| s.input.sail);
    assert!((sail_hi - sail_lo).to_degrees() > 80.0);
    // The boat turns (the gyro's yaw rate) but neither heels nor sways.
    let (heel_lo, heel_hi) = span(log, |s| s.state.heel);
    eprintln!(
        "rudder std {:.1} deg, sail {:.0} to {:.0} deg, yaw rate std {:.1} deg/s, heel {:.2} to \
         {:.2} deg, sway std {:.3} m/s, surge {:.2} to {:.2} m/s",
        std_dev(log, |s| s.input.rudder).to_degrees(),
        sail_lo.to_degrees(),
        sail_hi.to_degrees(),
        std_dev(log, |s| s.state.yaw_rate).to_degrees(),
        heel_lo.to_degrees(),
        heel_hi.to_degrees(),
        std_dev(log, |s| s.state.sway),
        span(log, |s| s.state.surge).0,
        span(log, |s| s.state.surge).1,
    );
    assert!(std_dev(log, |s| s.state.yaw_rate).to_degrees() > 10.0);
    assert!((heel_hi - heel_lo).to_degrees() < 0.5, "heel span");
    assert!(std_dev(log, |s| s.state.sway) < 0.05, "sway std");
    // The yaw rate is the gyro's (IMU GyrZ): the heading's own change follows it with slope 1.
    // The IMU record at a sample's TimeUS is written after its ATT: in file order the rate
    // would be the previous one's (0.82 x, correlation 0.80).
    let (mut hg, mut gg, mut hh) = (0.0, 0.0, 0.0);
    for w in log.samples.windows(2) {
        let dt = w[1].t - w[0].t;
        let dh = sailmpc::model::wrap_pi(w[1].state.heading - w[0].state.heading) / dt;
        let g = w[1].state.yaw_rate;
        hg += dh * g;
        gg += g * g;
        hh += dh * dh;
    }
    let (slope, corr) = (hg / gg, hg / (gg * hh).sqrt());
    eprintln!("heading rate = {slope:.3} x gyro yaw rate, correlation {corr:.3}");
    assert!((0.9..1.1).contains(&slope) && corr > 0.8, "{slope} {corr}");
}

#[test]
fn identify_refuses_the_bin_as_it_refuses_the_tlog() {
    let bin = parse_bin(&manoeuvre()).expect("reads");
    let r = identify(
        &BaseBoat::fujin(),
        &bin.log,
        &LogRequirements::default(),
        &FitConfig::default(),
        &|_| {},
    );
    match r {
        Err(IdentifyError::NothingIdentified(fit, lacks)) => {
            eprintln!("last fit: {fit}");
            for c in [Coefficient::Gm, Coefficient::RollDamping] {
                let why = format!(
                    "{}: not fitted: the heel spans only -0.0 to 0.2 deg throughout",
                    c.slug()
                );
                assert!(lacks.contains(&why), "{lacks}");
                assert!(!fit.contains(c.slug()), "{fit}");
            }
            assert!(fit.contains("rudder") && fit.contains("sail_lift"), "{fit}");
        }
        Ok(ident) => panic!(
            "a boat file was written: {:?}, held {:?}",
            ident.uncertainty.estimates, ident.held
        ),
        Err(e) => panic!("expected NothingIdentified, got {e}"),
    }
}

#[test]
fn the_auto_bin_has_the_inputs_its_4_hz_tlog_lacks_and_no_manoeuvres() {
    let bin = parse_bin(&data("auto.BIN")).expect("the AUTO .BIN reads");
    eprintln!("{}", bin.summary());
    // The tlog of this kind of run is refused for SERVO_OUTPUT_RAW every 0.26 s; the log on the
    // card has RCOU every 0.10 s.
    assert!(
        (bin.rcou_interval_s - 0.1).abs() < 0.002,
        "{}",
        bin.rcou_interval_s
    );
    assert!(bin.log.duration() > 130.0);
    let r = bin.log.check(&LogRequirements::default());
    match r {
        Err(sailmpc::identify::LogProblem::NoManoeuvres { what }) => {
            assert!(what.starts_with("rudder varies by 1.8 deg (std)"), "{what}")
        }
        other => panic!("expected NoManoeuvres, got {other:?}"),
    }
}

#[test]
fn a_cut_last_record_is_dropped_and_reported() {
    let bytes = manoeuvre();
    let whole = parse_bin(&bytes).expect("reads");
    let cut = parse_bin(&bytes[..bytes.len() - 7]).expect("a cut end still reads");
    let t = cut.integrity.truncated.clone().expect("the cut is seen");
    assert_eq!(t.have + 7, t.need);
    assert_eq!(cut.integrity.records + 1, whole.integrity.records);
    assert!(cut.summary().contains("is cut short"), "{}", cut.summary());
    assert!(cut.log.samples.len() + 1 >= whole.log.samples.len());
}

#[test]
fn a_log_cut_before_its_flight_is_refused() {
    let bytes = manoeuvre();
    // Cut in the middle of the parameters: the formats are there, the flight is not.
    let df = DataFlash::read(&bytes);
    let parm = df.messages("PARM").nth(10).expect("PARM records").offset;
    let e = refusal(&bytes[..parm + 20]);
    let msg = e.to_string();
    eprintln!("{msg}");
    match e {
        BinLogError::Truncated {
            name, have, need, ..
        } => assert_eq!((name.as_str(), have, need), ("PARM", 20, 35)),
        other => panic!("expected Truncated, got {other:?}"),
    }
    // ArduPilot writes its parameters while it already logs: the cut leaves some flight
    // records, but not the firmware's name nor the wind vane's first WIND.
    assert!(msg.contains("before it holds VER, WIND"), "{msg}");
    // A file cut inside its first record.
    assert!(matches!(
        refusal(&bytes[..50]),
        BinLogError::Truncated { .. }
    ));
}

#[test]
fn logs_of_other_vehicles_are_refused_by_name() {
    let bytes = manoeuvre();
    for (firmware, name) in [
        ("ArduCopter V4.5.7 (2a3dc4b7)", "ArduCopter"),
        ("ArduPlane V4.5.7 (2a3dc4b7)", "ArduPlane"),
    ] {
        let other = rewrite(&bytes, "ArduRover V4.7.0-dev (e18c644d)", firmware);
        let e = refusal(&other);
        let msg = e.to_string();
        eprintln!("{msg}");
        assert_eq!(
            e,
            BinLogError::OtherVehicle {
                firmware: firmware.to_string()
            }
        );
        assert!(msg.contains(&format!("written by {name} V4.5.7")), "{msg}");
    }
    let nameless = without(&bytes, &["VER", "MSG"]);
    assert_eq!(refusal(&nameless), BinLogError::UnknownVehicle);
    let no_sail = with_param(&bytes, "SAIL_ENABLE", 0.0);
    assert!(matches!(refusal(&no_sail), BinLogError::NotSailboat { .. }));
}

#[test]
fn missing_messages_are_named_with_the_setting_that_logs_them() {
    let bytes = without(&manoeuvre(), &["ATT", "XKF1", "RCOU"]);
    let e = refusal(&bytes);
    let msg = e.to_string();
    eprintln!("{msg}");
    match &e {
        BinLogError::Lacks(l) => {
            let names: Vec<&str> = l.iter().map(|x| x.needed.name).collect();
            assert_eq!(names, ["ATT", "XKF1", "RCOU"]);
        }
        other => panic!("expected Lacks, got {other:?}"),
    }
    assert!(
        msg.contains(
            "ATT (attitude: heel and heading; logged with LOG_BITMASK bit ATTITUDE_FAST (1"
        ),
        "{msg}"
    );
    assert!(
        msg.contains(
            "RCOU (the servo outputs: rudder and mainsail; logged with LOG_BITMASK bit RC (16384))"
        ),
        "{msg}"
    );
    // As on the card, the log ends inside a record: still the lack is named, not the cut (a log
    // of the firmware with LOG_BITMASK 65532 ends 33 bytes into a MAG record).
    let cut = &bytes[..bytes.len() - 7];
    assert!(
        matches!(refusal(cut), BinLogError::Lacks(_)),
        "{}",
        refusal(cut)
    );
    let no_wind = without(&manoeuvre(), &["WIND"]);
    assert!(refusal(&no_wind)
        .to_string()
        .contains("WIND (the wind vane"));
    let no_imu = without(&manoeuvre(), &["IMU"]);
    assert!(refusal(&no_imu)
        .to_string()
        .contains("IMU (the gyro: roll and yaw rates; logged with LOG_BITMASK bit IMU (128))"));
}

#[test]
fn corrupted_records_are_skipped_counted_and_too_many_refused() {
    let bytes = manoeuvre();
    let whole = parse_bin(&bytes).expect("reads");
    // 64 bytes overwritten in the middle of the flight: the records there are lost, the reader
    // resynchronises on the next header and counts what it skipped.
    let mut hit = bytes.clone();
    let mid = bytes.len() / 2;
    hit[mid..mid + 64].fill(0xFF);
    let read = parse_bin(&hit).expect("a little corruption is read past");
    let i = &read.integrity;
    eprintln!("{}", read.summary());
    assert_eq!(i.skipped_runs, 1);
    assert!(i.skipped_bytes >= 64 && i.skipped_bytes < 64 + 89, "{i:?}");
    assert!(i.first_skip.is_some_and(|f| f <= mid));
    assert!(read
        .summary()
        .contains("corrupted bytes skipped in 1 places"));
    assert!(read.log.samples.len() + 2 >= whole.log.samples.len());
    // 2 % of the bytes overwritten in 40 places: refused, with the figures.
    let mut bad = bytes.clone();
    let n = bytes.len() / 50 / 40;
    for k in 0..40 {
        let at = 20_000 + k * (bytes.len() - 40_000) / 40;
        bad[at..at + n].fill(0x00);
    }
    let e = refusal(&bad);
    eprintln!("{e}");
    match e {
        BinLogError::Corrupt { runs, percent, .. } => {
            assert_eq!(runs, 40);
            assert!(percent > 2.0 && percent < 3.0, "{percent}");
        }
        other => panic!("expected Corrupt, got {other:?}"),
    }
}

#[test]
fn the_rudder_output_follows_servo_function_and_another_is_refused() {
    let bytes = manoeuvre();
    let e = refusal(&with_param(&bytes, "SERVO1_FUNCTION", 70.0));
    let msg = e.to_string();
    assert!(
        msg.contains("no output SERVOn_FUNCTION 26")
            && msg.contains("SERVO1_FUNCTION is 70")
            && msg.contains("RCOU"),
        "{msg}"
    );
    // Ground steering moved to SERVO3 (the SITL's throttle output, 1500 us while sailing):
    // the rudder is read from C3.
    let moved = with_param(
        &with_param(&bytes, "SERVO1_FUNCTION", 0.0),
        "SERVO3_FUNCTION",
        26.0,
    );
    let log = parse_bin(&moved).expect("reads").log;
    assert!(std_dev(&log, |s| s.input.rudder).to_degrees() < 10.0);
}

#[test]
fn a_tlog_is_not_a_dataflash_log() {
    let e = refusal(&data("manoeuvre.tlog"));
    assert!(matches!(e, BinLogError::NotDataFlash(_)), "{e:?}");
}

/// Runs `sailmpc identify LOG --out DIR/boat.toml` in a fresh directory: (success, stderr, whether
/// anything was written).
fn identify_cli(name: &str, bytes: &[u8]) -> (bool, String, bool) {
    let dir = std::env::temp_dir().join(format!("sailmpc-bin-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let log = dir.join(name);
    std::fs::write(&log, bytes).expect("write the log");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_sailmpc"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .arg("identify")
        .arg(&log)
        .arg("--out")
        .arg(dir.join("out/boat.toml"))
        .output()
        .expect("run identify");
    let wrote = dir.join("out").exists();
    let _ = std::fs::remove_dir_all(&dir);
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
        wrote,
    )
}

#[test]
fn the_command_line_knows_a_dataflash_log_by_its_bytes_and_refuses_with_nothing_written() {
    // Any name: the 0xA3 0x95 header says what it is.
    let (ok, err, wrote) = identify_cli("FLIGHT.dat", &manoeuvre());
    assert!(!ok && !wrote, "{err}");
    assert!(
        err.contains("DataFlash log of ArduRover V4.7.0-dev (e18c644d): 6973 records"),
        "{err}"
    );
    assert!(
        err.contains("the log determines none of the coefficients"),
        "{err}"
    );
    // A .bin that is not DataFlash is refused as such, not read as CSV.
    let (ok, err, wrote) = identify_cli("flight.bin", b"t_s,heading_deg\n0,0\n");
    assert!(!ok && !wrote);
    assert!(err.contains("not an ArduPilot DataFlash log"), "{err}");
    // A Copter's log: refused by name, nothing written.
    let copter = rewrite(
        &manoeuvre(),
        "ArduRover V4.7.0-dev (e18c644d)",
        "ArduCopter V4.5.7",
    );
    let (ok, err, wrote) = identify_cli("00000042.BIN", &copter);
    assert!(!ok && !wrote);
    assert!(err.contains("written by ArduCopter V4.5.7"), "{err}");
}

#[test]
fn samples_stop_at_a_disarm() {
    // The log opens armed (logging starts at arming, LOG_DISARMED 0) and its one ARM record is
    // the disarm at 291.9 s. Copied to 120 s and put where the firmware would write it, the
    // fit's log ends there.
    let bytes = manoeuvre();
    let df = DataFlash::read(&bytes);
    let arm = df.messages("ARM").next().expect("an ARM record");
    assert_eq!(arm.f64("ArmState"), Some(0.0));
    assert_eq!(arm.format.chars.first(), Some(&b'Q'));
    assert_eq!(arm.format.column("ArmState"), Some(1));
    let mut disarm = bytes[arm.offset..arm.offset + arm.format.len].to_vec();
    disarm[3..11].copy_from_slice(&120_000_000u64.to_le_bytes());
    let at = df
        .messages("ATT")
        .find(|r| r.time_us().is_some_and(|t| t > 120_000_000))
        .expect("ATT after 120 s")
        .offset;
    let mut edited = bytes[..at].to_vec();
    edited.extend_from_slice(&disarm);
    edited.extend_from_slice(&bytes[at..]);
    let whole = parse_bin(&bytes).expect("reads").log;
    let cut = parse_bin(&edited).expect("reads").log;
    let last = cut.samples.last().expect("samples").t;
    assert!(last <= 120.0 && last > 119.0, "last sample at {last} s");
    assert!(whole.samples.last().expect("samples").t > 180.0);
}
