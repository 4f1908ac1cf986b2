//! System identification (`identify`, issue 15): the fit recovers the hidden boats' scale
//! factors from a noisy manoeuvre log, bad logs are refused with what they lack, the `.tlog`
//! reader gives the same log as the CSV, and the command line writes a loadable boat file.

use std::path::Path;
use std::process::Command;

use mavlink::MavHeader;
use sailmpc::control::ControllerKind;
use sailmpc::identify::{
    add_noise, from_series, identify, manoeuvre_wind, needs, parse_csv_log, parse_tlog,
    report_markdown, sail_manoeuvre, score, BaseBoat, Coefficient, FitConfig, FitLog, Held,
    IdentifyError, LogRequirements, ManoeuvreConfig, MissionScore, SensorNoise,
};
use sailmpc::model::{wrap_pi, Boat, Input};
use sailmpc::physics::sensors::{GeoOrigin, Noise, Sensors};
use sailmpc::physics::streams::Stream;
use sailmpc::physics::telemetry::{self, Truth};
use sailmpc::protocol::servo::ServoMap;
use sailmpc::scenario::{simulate, Scenario, TimeSeries, Timing};

fn hidden(k: usize) -> Boat {
    Boat::from_file(Path::new(&format!(
        "{}/tests/data/boats/hidden_{k}.toml",
        env!("CARGO_MANIFEST_DIR")
    )))
    .expect("hidden boat")
}

fn truth(k: usize, c: Coefficient) -> f64 {
    let text = std::fs::read_to_string(format!(
        "{}/tests/data/boats/truth.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("truth.toml");
    let t: toml::Table = toml::from_str(&text).expect("truth parses");
    t[&format!("hidden_{k}")][c.slug()]
        .as_float()
        .expect("a scale")
}

fn noisy_manoeuvre(boat: &Boat, cfg: &ManoeuvreConfig, seed: u64) -> TimeSeries {
    let mut s = sail_manoeuvre(boat, &Boat::fujin(), cfg, &manoeuvre_wind(cfg), &mut |_| {});
    add_noise(&mut s, &SensorNoise::default(), seed);
    s
}

/// The paper's four-point mission (from its nine starts) and side-wind test at the program's
/// defaults (the scenarios' paper `[params]` removed), the emulator on `boat`, the
/// collaborative MPC predicting with `model`.
fn at_defaults(boat: &Boat, model: &Boat) -> MissionScore {
    let load = |name: &str| {
        let path = format!("{}/scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
        Scenario {
            boat: boat.clone(),
            params: Vec::new(),
            ..Scenario::load(Path::new(&path)).expect("a scenario")
        }
    };
    // The paper's 600 s is too short for the slowest hidden boat.
    let four = Scenario {
        duration_s: 1200.0,
        ..load("four_point")
    };
    score(
        &four,
        &load("sidewind"),
        model,
        ControllerKind::Collaborative,
        &sailmpc::default_params(),
    )
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn refusal(log: &FitLog) -> String {
    match identify(
        &BaseBoat::fujin(),
        log,
        &LogRequirements::default(),
        &FitConfig::default(),
        &|_| {},
    ) {
        Ok(_) => panic!("a bad log was fitted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn identify_recovers_every_hidden_boat_within_ten_percent() {
    let base = BaseBoat::fujin();
    // Each truth against its 95 % interval: (inside, |error| / half-width, half-width).
    let mut checks: Vec<(String, bool, f64, f64)> = Vec::new();
    for k in 1..=3 {
        let boat = hidden(k);
        let series = noisy_manoeuvre(&boat, &ManoeuvreConfig::default(), k as u64);
        let ident = identify(
            &base,
            &from_series(&series),
            &LogRequirements::default(),
            &FitConfig::default(),
            &|_| {},
        )
        .expect("the manoeuvre log identifies the boat");
        assert!(
            ident.held.is_empty(),
            "hidden_{k}: {:?} not identified",
            ident.held
        );
        for c in Coefficient::ALL {
            let (got, want) = (ident.fit.scales.get(c), truth(k, c));
            assert!(
                (got / want - 1.0).abs() < 0.10,
                "hidden_{k} {}: identified {got:.3}, truth {want:.3}",
                c.slug()
            );
        }
        for e in &ident.uncertainty.estimates {
            let want = truth(k, e.coefficient);
            let half = (e.interval.1 / e.value).ln();
            let miss = (e.value / want).ln().abs() / half;
            checks.push((
                format!("hidden_{k} {}", e.coefficient.slug()),
                e.interval.0 <= want && want <= e.interval.1,
                miss,
                half,
            ));
        }
        // The base boat was far off; the fitted one predicts the log to its noise.
        assert!(
            ident.fit.rms_start > 5.0 && ident.fit.rms_end < 1.5,
            "{:?}",
            (ident.fit.rms_start, ident.fit.rms_end)
        );
        // Sailed by the MPC at its defaults, the identified model holds the heel and the
        // heading as the true one does, and Fujin's yaw balance leaves a steady heading error
        // the true model does not have (README "Proof on hidden boats").
        let identified = base.scaled(&ident.fit.scales).expect("a valid boat");
        let truth_score = at_defaults(&boat, &boat);
        let ident_score = at_defaults(&boat, &identified);
        let fujin_score = at_defaults(&boat, &Boat::fujin());
        let (roll_t, yaw_t) = (
            &truth_score.sidewind_phase_roll,
            &truth_score.sidewind_phase_yaw_error,
        );
        let (roll_i, yaw_i) = (
            &ident_score.sidewind_phase_roll,
            &ident_score.sidewind_phase_yaw_error,
        );
        let yaw_f = &fujin_score.sidewind_phase_yaw_error;
        for (t, i) in roll_t.iter().zip(roll_i) {
            assert!(
                (i / t - 1.0).abs() < 0.05,
                "hidden_{k}: steady roll {i:.2} against {t:.2}"
            );
        }
        assert!(
            (mean(yaw_i) - mean(yaw_t)).abs() < 0.1,
            "hidden_{k}: yaw error {yaw_i:.2?} against {yaw_t:.2?}"
        );
        assert!(
            mean(yaw_f) > 2.0 * mean(yaw_t) + 0.3,
            "hidden_{k}: Fujin's yaw error {yaw_f:.2?} is not worse than {yaw_t:.2?}"
        );
        // On the four-point mission the identified model sails within 5 % of the true one in
        // time, roll and deviation (each a mean over the nine starts), and Fujin's rolls more.
        for (what, t, i) in [
            (
                "time",
                truth_score.four_point_time_s,
                ident_score.four_point_time_s,
            ),
            (
                "roll",
                truth_score.four_point_roll,
                ident_score.four_point_roll,
            ),
            (
                "deviation",
                truth_score.four_point_deviation_m,
                ident_score.four_point_deviation_m,
            ),
        ] {
            assert!(
                (i / t - 1.0).abs() < 0.05,
                "hidden_{k}: four-point {what} {i:.2} against {t:.2}"
            );
        }
        assert!(
            fujin_score.four_point_roll > 1.05 * truth_score.four_point_roll,
            "hidden_{k}: Fujin's four-point roll {:.2} is not above {:.2}",
            fujin_score.four_point_roll,
            truth_score.four_point_roll
        );
    }
    // The intervals hold the truth about as often as a 95 % interval should (the independent-
    // residual intervals held it about 4 times in 27 here), and are not inflated to do it.
    for (name, inside, miss, half) in &checks {
        println!(
            "{name}: half-width {:.1} %, error {:.2} half-widths{}",
            100.0 * half,
            miss,
            if *inside { "" } else { ", OUTSIDE" }
        );
    }
    let inside = checks.iter().filter(|c| c.1).count();
    let mean_half = checks.iter().map(|c| c.3).sum::<f64>() / checks.len() as f64;
    assert!(inside >= 24, "{inside} of {} truths inside", checks.len());
    assert!(
        checks.iter().all(|c| c.2 < 1.5),
        "a truth far outside its interval"
    );
    assert!(
        mean_half < 0.05 && checks.iter().all(|c| c.3 < 0.20),
        "intervals too wide to be useful: mean half-width {:.1} %",
        100.0 * mean_half
    );
}

#[test]
fn the_manoeuvre_zigzags_sweeps_the_sail_and_holds_the_heel_limit() {
    let cfg = ManoeuvreConfig::default();
    for boat in [Boat::fujin(), hidden(1), hidden(2), hidden(3)] {
        let s = sail_manoeuvre(
            &boat,
            &Boat::fujin(),
            &cfg,
            &manoeuvre_wind(&cfg),
            &mut |_| {},
        );
        let worst = s
            .samples
            .iter()
            .map(|x| x.state.heel.abs().to_degrees())
            .fold(0.0, f64::max);
        // Held, not overshot: the easing looks half a second ahead along the roll rate.
        assert!(worst < cfg.heel_limit_deg, "{}: heel {worst:.1}", boat.name);
        let full = cfg.zigzag_rudder_deg.to_radians() - 1e-9;
        assert!(s.samples.iter().any(|x| x.input.rudder >= full));
        assert!(s.samples.iter().any(|x| x.input.rudder <= -full));
        let sail: Vec<f64> = s
            .samples
            .iter()
            .map(|x| x.input.sail.to_degrees())
            .collect();
        let span = sail.iter().copied().fold(f64::MIN, f64::max)
            - sail.iter().copied().fold(f64::MAX, f64::min);
        assert!(span > 30.0, "sail span {span:.1}");
        assert!((s.samples.last().map(|x| x.t).unwrap_or(0.0) - cfg.duration_s()).abs() < 0.2);
    }
}

#[test]
fn bad_logs_are_refused_with_what_they_lack() {
    let cfg = ManoeuvreConfig {
        wind_angles_deg: vec![90.0, 150.0, -150.0],
        ..ManoeuvreConfig::default()
    };
    let good = from_series(&noisy_manoeuvre(&Boat::fujin(), &cfg, 7));
    good.check(&LogRequirements::default())
        .expect("the manoeuvre log is fine");

    let short = FitLog {
        samples: good
            .samples
            .iter()
            .filter(|s| s.t < 60.0)
            .copied()
            .collect(),
    };
    let msg = refusal(&short);
    assert!(msg.contains("too short") && msg.contains("60 s"), "{msg}");

    let gap = FitLog {
        samples: good
            .samples
            .iter()
            .filter(|s| !(100.0..110.0).contains(&s.t))
            .copied()
            .collect(),
    };
    let msg = refusal(&gap);
    assert!(
        msg.contains("gap of 10.1 s") && msg.contains("t = 99.9 s"),
        "{msg}"
    );

    let mut no_wind = good.clone();
    for s in no_wind.samples.iter_mut().skip(500).take(20) {
        s.wind.speed = f64::NAN;
    }
    let msg = refusal(&no_wind);
    assert!(msg.contains("no wind speed in 20 of"), "{msg}");

    // Sailing straight with the sail and rudder fixed: nothing to tell the effects apart.
    let scenario = Scenario::load(Path::new("scenarios/sidewind.toml")).expect("sidewind");
    let straight = simulate(
        &scenario,
        &scenario.wind.field(),
        Timing::default(),
        150.0,
        &mut sailmpc::scenario::FixedRun(Input::from_degrees(20.0, 0.0)),
        &mut |_| {},
    );
    let msg = refusal(&from_series(&straight));
    assert!(
        msg.contains("no manoeuvres")
            && msg.contains("rudder varies by 0.0 deg")
            && msg.contains("sail spans 0.0 deg"),
        "{msg}"
    );
}

#[test]
fn a_csv_without_the_wind_sensor_is_refused_by_name() {
    let mut csv = Vec::new();
    noisy_manoeuvre(
        &Boat::fujin(),
        &ManoeuvreConfig {
            wind_angles_deg: vec![90.0],
            ..Default::default()
        },
        1,
    )
    .write_csv(&mut csv)
    .expect("csv");
    let text = String::from_utf8(csv).expect("utf8");
    let log = parse_csv_log(&text).expect("the project's CSV reads");
    assert_eq!(log.samples.len(), 751);
    let cut: String = text
        .lines()
        .map(|l| {
            let cols: Vec<&str> = l.split(',').collect();
            // Drop the tws_m_s column (index 11).
            [&cols[..11], &cols[12..]].concat().join(",") + "\n"
        })
        .collect();
    let err = parse_csv_log(&cut)
        .expect_err("no wind speed column")
        .to_string();
    assert!(
        err.contains("tws_m_s") && err.contains("wind sensor is missing"),
        "{err}"
    );
}

/// Writes `series` as the emulator streams it (its own `telemetry::messages`, noise-free:
/// the series carries its noise already): SERVO_OUTPUT_RAW, WIND, ATTITUDE and
/// GLOBAL_POSITION_INT each sample, as tlog records.
fn tlog_of(series: &TimeSeries) -> Vec<u8> {
    tlog_with_servo_after(series, 0)
}

/// The `.tlog` of `series` as a flight controller streams it, each SERVO_OUTPUT_RAW sent
/// `servo_after_ms` after the sample whose inputs it shows (0: in the same instant, before
/// the attitude; ArduPilot sends its streams at their own moments).
fn tlog_with_servo_after(series: &TimeSeries, servo_after_ms: u64) -> Vec<u8> {
    let mut out = Vec::new();
    let header = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let (rudder, sail) = (ServoMap::rudder(), ServoMap::mainsail());
    let origin = GeoOrigin::from_degrees(36.0664, 120.37);
    let mut sensors = Sensors::new(1, Noise::default());
    let mut record = |truth: &Truth, stream: Stream, sensors: &mut Sensors| {
        for m in telemetry::messages(stream, truth, &origin, sensors) {
            out.extend_from_slice(&(truth.epoch_unix_us + truth.t_us).to_be_bytes());
            mavlink::write_v2_msg(&mut out, header, &m).expect("encode");
        }
    };
    for s in &series.samples {
        let truth = Truth {
            t_us: (s.t * 1e6).round() as u64,
            state: s.state,
            wind: s.wind,
            outputs: Truth::stock_outputs(rudder.pwm(s.input.rudder), sail.pwm(s.input.sail)),
            epoch_unix_us: 1_700_000_000_000_000,
        };
        if servo_after_ms == 0 {
            record(&truth, Stream::ServoOutputRaw, &mut sensors);
        }
        for stream in [Stream::Wind, Stream::Attitude, Stream::GlobalPositionInt] {
            record(&truth, stream, &mut sensors);
        }
        if servo_after_ms > 0 {
            let later = Truth {
                t_us: truth.t_us + 1000 * servo_after_ms,
                ..truth
            };
            record(&later, Stream::ServoOutputRaw, &mut sensors);
        }
    }
    out
}

#[test]
fn a_tlog_reads_as_the_same_log_as_the_csv() {
    let cfg = ManoeuvreConfig {
        wind_angles_deg: vec![90.0, 150.0],
        ..ManoeuvreConfig::default()
    };
    let series = noisy_manoeuvre(&hidden(1), &cfg, 3);
    // The servo reports half a sample after the states they go with, as ArduPilot's streams
    // come: the reader places each change between two reports, so the inputs are the CSV's.
    let bytes = tlog_with_servo_after(&series, 50);
    let log = parse_tlog(&bytes).expect("tlog parses");
    let csv = from_series(&series);
    assert!(
        log.samples.len() + 2 >= csv.samples.len(),
        "{} of {}",
        log.samples.len(),
        csv.samples.len()
    );
    for s in &log.samples {
        let c = csv
            .samples
            .iter()
            .find(|c| (c.t - s.t).abs() < 1e-6)
            .expect("a sample at the same time");
        assert!(wrap_pi(s.state.heading - c.state.heading).abs() < 1e-5);
        assert!((s.state.heel - c.state.heel).abs() < 1e-5);
        assert!(
            (s.state.surge - c.state.surge).abs() < 0.011,
            "{} {}",
            s.state.surge,
            c.state.surge
        );
        assert!(
            (s.state.sway - c.state.sway).abs() < 0.011,
            "t {} sway {} {} heel {}",
            s.t,
            s.state.sway,
            c.state.sway,
            c.state.heel
        );
        assert!((s.input.rudder - c.input.rudder).abs() < 0.1f64.to_radians());
        assert!((s.input.sail - c.input.sail).abs() < 0.1f64.to_radians());
        assert!((s.wind.speed - c.wind.speed).abs() < 1e-4);
    }
    // A cut-off record is refused, not read past.
    let err = parse_tlog(&bytes[..bytes.len() - 3])
        .expect_err("truncated")
        .to_string();
    assert!(err.contains("cut short"), "{err}");
    // Without WIND the log has no true wind: refused by name.
    let no_wind: TimeSeries = TimeSeries {
        samples: series
            .samples
            .iter()
            .map(|s| {
                let mut s = *s;
                s.wind.speed = 0.0;
                s
            })
            .collect(),
    };
    let err = parse_tlog(&tlog_of(&no_wind)).map(|l| refusal(&l));
    assert!(
        matches!(&err, Ok(m) if m.contains("too short") || m.contains("wind")),
        "{err:?}"
    );
}

#[test]
fn the_command_line_sails_the_manoeuvre_and_writes_a_loadable_boat() {
    let dir = std::env::temp_dir().join(format!("sailmpc-identify-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let csv = dir.join("log.csv");
    let bin = env!("CARGO_BIN_EXE_sailmpc");
    let root = env!("CARGO_MANIFEST_DIR");
    let o = Command::new(bin)
        .current_dir(root)
        .args([
            "manoeuvre",
            "--boat",
            "tests/data/boats/hidden_3.toml",
            "--angles",
            "90,150,-150,-90",
            "--out",
        ])
        .arg(&csv)
        .output()
        .expect("run manoeuvre");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("boat.toml");
    let o = Command::new(bin)
        .current_dir(root)
        .arg("identify")
        .arg(&csv)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run identify");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("| rudder |"), "{stdout}");
    let boat = Boat::from_file(&out).expect("the fitted boat file loads");
    // hidden_3's rudder is 1.378 x Fujin's.
    assert!((boat.rudder.c_nd / Boat::fujin().rudder.c_nd / 1.378 - 1.0).abs() < 0.1);
    let svg = std::fs::read_to_string(dir.join("boat.svg")).expect("figure");
    assert!(svg.starts_with("<svg") || svg.starts_with("<?xml"));
    assert!(svg.contains("predicted, fitted"));
    assert!(std::fs::read_to_string(dir.join("boat.md"))
        .expect("report")
        .contains("95 % interval"));

    // A log without manoeuvres: refused with its reason, nothing written.
    let flat = dir.join("flat.csv");
    let o = Command::new(bin)
        .current_dir(root)
        .args(["scenario", "run", "scenarios/sidewind.toml", "--out"])
        .arg(&flat)
        .output()
        .expect("scenario run");
    assert!(o.status.success());
    let o = Command::new(bin)
        .current_dir(root)
        .arg("identify")
        .arg(&flat)
        .arg("--out")
        .arg(dir.join("flat.toml"))
        .output()
        .expect("run identify");
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no manoeuvres"), "{err}");
    assert!(!dir.join("flat.toml").exists());
    let _ = std::fs::remove_dir_all(&dir);
    let _ = IdentifyError::NothingIdentified(String::new(), String::new());
}

#[test]
fn a_coefficient_the_log_cannot_see_is_told_what_the_log_lacked() {
    let cfg = ManoeuvreConfig {
        wind_angles_deg: vec![90.0, 150.0],
        ..ManoeuvreConfig::default()
    };
    let log = from_series(&noisy_manoeuvre(&Boat::fujin(), &cfg, 2));
    let heel: Vec<f64> = log
        .samples
        .iter()
        .map(|s| s.state.heel.to_degrees())
        .collect();
    let (lo, hi) = (
        heel.iter().copied().fold(f64::MAX, f64::min),
        heel.iter().copied().fold(f64::MIN, f64::max),
    );
    let msg = needs(&log, Coefficient::Gm);
    assert!(
        msg.starts_with("gm: the heel spans")
            && msg.contains(&format!("{lo:.1} to {hi:.1} deg"))
            && msg.contains("sail steps"),
        "{msg}"
    );
    let msg = needs(&log, Coefficient::Rudder);
    assert!(
        msg.starts_with("rudder: the rudder varies by") && msg.contains("zig-zags"),
        "{msg}"
    );
    // Every coefficient gets its own line.
    for c in Coefficient::ALL {
        assert!(needs(&log, c).starts_with(c.slug()));
    }
}

#[test]
fn the_report_says_why_each_held_coefficient_was_held() {
    // A log in which the boat never heels (as ArduPilot's SITL sailboat logs): the roll
    // coefficients are not fitted, and the report says so rather than blaming a first pass.
    // (The zeroed heel is a lie about a boat that did heel; the fit absorbs it in the yaw
    // coefficients. Only the report's account of what was held is checked here.)
    let mut log = from_series(&noisy_manoeuvre(
        &Boat::fujin(),
        &ManoeuvreConfig::default(),
        3,
    ));
    for s in &mut log.samples {
        s.state.heel = 0.0;
        s.state.roll_rate = 0.0;
    }
    let cfg = FitConfig {
        free: vec![
            Coefficient::Rudder,
            Coefficient::YawDamping,
            Coefficient::Gm,
        ],
        ..FitConfig::default()
    };
    let ident = identify(
        &BaseBoat::fujin(),
        &log,
        &LogRequirements::default(),
        &cfg,
        &|_| {},
    )
    .expect("rudder and yaw damping are seen");
    assert_eq!(ident.held, vec![(Coefficient::Gm, Held::Unseen)]);
    let report = report_markdown(&ident);
    println!("{report}");
    assert!(
        report.contains("| gm | 1.000 (held) | not fitted: the log does not show it | no |"),
        "{report}"
    );
    assert!(
        report.contains("gm: never fitted, the log does not show their motion at all")
            && !report.contains("first pass (every coefficient free)"),
        "{report}"
    );
}
