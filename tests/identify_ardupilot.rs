//! `identify` on tlogs of ArduPilot Rover's own SITL sailboat (`--model sailboat`,
//! SIM_Sailboat.cpp), recorded as a ground station receives its streams
//! (tools/record_ardupilot_tlog.py; tests/data/ardupilot/):
//!
//! - `auto_4hz.tlog`: MAVProxy's default request (every stream at 4 Hz), the four-point mission
//!   in AUTO. SERVO_OUTPUT_RAW comes every 0.26 s (median), so the inputs are refused with the
//!   stream to raise.
//! - `manoeuvre.tlog`: SERVO_OUTPUT_RAW raised to 10 Hz, 240 s of MANUAL zig-zags and sail sweeps
//!   at eight wind angles. ArduPilot sends everything the reader needs (WIND with the simulated
//!   speed sensor's 3 m/s, AppWndSpd / AppWndDir, SERVO1 = function 26 and SERVO4 = 89 in its
//!   PARAM_VALUEs), but its simulated boat neither heels nor sways, and it turns at a rate set
//!   by the rudder and the speed, not through a hull's forces. The roll coefficients are not
//!   fitted (the heel spans -0.0 to 0.2 deg), the others are fitted and none is determined, and
//!   the log is refused: nothing is written.
//!
//! No SITL runs here: the fits take a few seconds in all.

use std::path::Path;

use sailmpc::identify::{
    identify, parse_tlog, BaseBoat, Coefficient, FitConfig, FitLog, IdentifyError, LogRequirements,
    TlogError,
};

fn data(name: &str) -> Vec<u8> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/ardupilot")
        .join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

fn manoeuvre() -> FitLog {
    parse_tlog(&data("manoeuvre.tlog")).expect("the manoeuvre log parses")
}

fn span(log: &FitLog, f: impl Fn(&sailmpc::identify::LogSample) -> f64) -> (f64, f64) {
    log.samples
        .iter()
        .map(f)
        .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)))
}

fn std_dev(log: &FitLog, f: impl Fn(&sailmpc::identify::LogSample) -> f64) -> f64 {
    let n = log.samples.len() as f64;
    let m = log.samples.iter().map(&f).sum::<f64>() / n;
    (log.samples.iter().map(|s| (f(s) - m).powi(2)).sum::<f64>() / n).sqrt()
}

#[test]
fn mavproxy_s_default_rates_leave_the_inputs_too_sparse() {
    match parse_tlog(&data("auto_4hz.tlog")) {
        Err(TlogError::SparseInputs {
            interval_s,
            samples,
            total,
            ..
        }) => {
            // 4 Hz asked, ArduPilot's scheduler sends a little slower.
            assert!((0.25..0.27).contains(&interval_s), "{interval_s} s");
            assert_eq!(samples, total);
            assert!(total > 300, "{total} samples");
        }
        other => panic!("expected SparseInputs, got {other:?}"),
    }
}

#[test]
fn ardupilot_streams_everything_the_reader_needs_but_the_boat_does_not_heel() {
    let log = manoeuvre();
    log.check(&LogRequirements::default())
        .expect("the log passes the checks");
    // ATTITUDE and GLOBAL_POSITION_INT at 4 Hz each (MAVProxy's rate): a sample when both are
    // new, about 4.7 a second.
    assert!(log.samples.len() > 1000, "{} samples", log.samples.len());
    assert!(log.duration() > 230.0, "{} s", log.duration());
    // WIND: SIM_WIND_SPD 3 from SIM_WIND_DIR 270, as ArduPilot's wind vane and speed sensor
    // backends estimate it (they move with the boat's turns).
    let (w_lo, w_hi) = span(&log, |s| s.wind.speed);
    let (d_lo, d_hi) = span(&log, |s| s.wind.from.to_degrees());
    let w_mean = log.samples.iter().map(|s| s.wind.speed).sum::<f64>() / log.samples.len() as f64;
    eprintln!(
        "wind {w_lo:.2} to {w_hi:.2} m/s (mean {w_mean:.2}), from {d_lo:.1} to {d_hi:.1} deg"
    );
    assert!((w_mean - 3.0).abs() < 0.1 && w_lo > 2.0 && w_hi < 3.5);
    assert!(d_lo > 265.0 && d_hi < 275.0);
    // SERVO1 (function 26) zig-zags and SERVO4 (function 89) sweeps: the inputs move.
    assert!(std_dev(&log, |s| s.input.rudder).to_degrees() > 10.0);
    let (sail_lo, sail_hi) = span(&log, |s| s.input.sail);
    assert!((sail_hi - sail_lo).to_degrees() > 80.0);
    // The boat turns ...
    assert!(std_dev(&log, |s| s.state.yaw_rate).to_degrees() > 10.0);
    // ... but SIM_Sailboat has no roll and no sway: attitude and GPS noise only.
    let (heel_lo, heel_hi) = span(&log, |s| s.state.heel);
    eprintln!(
        "{} samples over {:.1} s; rudder std {:.1} deg, sail {:.0} to {:.0} deg, yaw rate std \
         {:.1} deg/s, heel {:.2} to {:.2} deg, sway std {:.3} m/s",
        log.samples.len(),
        log.duration(),
        std_dev(&log, |s| s.input.rudder).to_degrees(),
        sail_lo.to_degrees(),
        sail_hi.to_degrees(),
        std_dev(&log, |s| s.state.yaw_rate).to_degrees(),
        heel_lo.to_degrees(),
        heel_hi.to_degrees(),
        std_dev(&log, |s| s.state.sway)
    );
    assert!((heel_hi - heel_lo).to_degrees() < 0.5, "heel span");
    assert!(std_dev(&log, |s| s.state.sway) < 0.05, "sway std");
}

/// What `identify` says refusing the manoeuvre log with `cfg`: (the last fit, what the log
/// lacks). Panics if it writes a boat or refuses for another reason.
fn refused(cfg: &FitConfig) -> (String, String) {
    match identify(
        &BaseBoat::fujin(),
        &manoeuvre(),
        &LogRequirements::default(),
        cfg,
        &|_| {},
    ) {
        Err(IdentifyError::NothingIdentified(fit, lacks)) => (fit, lacks),
        Ok(ident) => panic!(
            "a boat file was written: {:?}, held {:?}",
            ident.uncertainty.estimates, ident.held
        ),
        Err(e) => panic!("expected NothingIdentified, got {e}"),
    }
}

fn only(free: &[Coefficient]) -> FitConfig {
    FitConfig {
        free: free.to_vec(),
        ..FitConfig::default()
    }
}

#[test]
fn identify_holds_the_roll_coefficients_and_refuses_the_rest() {
    let (fit, lacks) = refused(&FitConfig::default());
    for c in [Coefficient::Gm, Coefficient::RollDamping] {
        let why = format!(
            "{}: not fitted: the heel spans only -0.0 to 0.2 deg throughout",
            c.slug()
        );
        assert!(lacks.contains(&why), "{lacks}");
        assert!(!fit.contains(c.slug()), "{} was fitted: {fit}", c.slug());
    }
    assert!(fit.contains("rudder") && fit.contains("sail_lift"), "{fit}");
}

#[test]
fn rudder_and_yaw_damping_alone_are_refused_not_guessed() {
    // SIM_Sailboat sets the yaw rate from the rudder and the speed, not from a hull's forces:
    // the 4-DOF model's rudder and yaw damping do not describe it, and fitted alone they come
    // out undetermined (rudder 9.09, 0.46 - 179.78). Before the reader placed each reported
    // change between two reports, the first pass pinned the rudder down and the refit wrote a
    // boat file with 0.874 (0.23 - 3.29), a guess; either way, nothing is written.
    let (fit, _) = refused(&only(&[Coefficient::Rudder, Coefficient::YawDamping]));
    assert!(fit.starts_with("rudder "), "{fit}");
}

#[test]
fn a_coefficient_lost_in_the_refit_is_not_written() {
    // The first pass of hull side force and yaw damping pins the side force down and not the
    // damping; held back, the damping no longer props it up, and fitted alone the side force
    // is undetermined (0.19, 0.01 - 4.17): a boat file with it would be a guess. The last fit
    // is that refit of the side force alone.
    let (fit, _) = refused(&only(&[
        Coefficient::HullSideForce,
        Coefficient::YawDamping,
    ]));
    assert!(fit.starts_with("hull_side_force "), "{fit}");
    assert!(!fit.contains("yaw_damping"), "{fit}");
}
