//! Physics checks of the boat model: periods, balances and signs, each of which fails if a
//! term of the model (docs/model.md) is missing or has the wrong sign.

use sailmpc::model::{apparent_wind, forces, rk4_step, wrap_pi, Boat, Input, State, TrueWind};

const DT: f64 = 0.02;

fn still() -> TrueWind {
    TrueWind::default()
}

#[test]
fn free_roll_oscillates_at_the_hydrostatic_period_and_decays() {
    let boat = Boat::fujin();
    let expected = boat.roll_period();
    let mut s = State {
        heel: 20f64.to_radians(),
        ..Default::default()
    };
    let neutral = Input::default();
    let mut crossings = Vec::new();
    let mut peaks = Vec::new();
    let (mut t, mut prev) = (0.0, s);
    while t < 40.0 {
        s = rk4_step(&boat, &s, &neutral, &still(), DT);
        t += DT;
        // Upward zero crossing of heel, interpolated within the step.
        if prev.heel < 0.0 && s.heel >= 0.0 {
            crossings.push(t - DT * s.heel / (s.heel - prev.heel));
        }
        // Positive peak: roll rate turns from positive to negative.
        if prev.roll_rate > 0.0 && s.roll_rate <= 0.0 {
            peaks.push(s.heel);
        }
        prev = s;
    }
    assert!(crossings.len() >= 4, "too few oscillations: {crossings:?}");
    let periods: Vec<f64> = crossings.windows(2).map(|w| w[1] - w[0]).collect();
    let mean = periods.iter().sum::<f64>() / periods.len() as f64;
    assert!(
        (mean - expected).abs() < 0.1 * expected,
        "roll period {mean:.3} s, expected {expected:.3} s"
    );
    // 10 % of critical damping: each positive peak is a fixed fraction of the one before.
    assert!(peaks.len() >= 3);
    for w in peaks.windows(2) {
        assert!(w[1] < w[0] && w[1] > 0.0, "peaks must shrink: {peaks:?}");
    }
    let ratio = peaks[1] / peaks[0];
    let zeta_log = (1.0 / ratio).ln() / std::f64::consts::TAU;
    assert!((zeta_log - 0.1).abs() < 0.03, "damping ratio {zeta_log}");
}

#[test]
fn coasting_decays_monotonically_in_a_straight_line() {
    let boat = Boat::fujin();
    let mut s = State {
        surge: 2.0,
        heading: 0.3,
        ..Default::default()
    };
    let neutral = Input::default();
    let mut last = s.surge;
    for _ in 0..(300.0 / DT) as usize {
        s = rk4_step(&boat, &s, &neutral, &still(), DT);
        assert!(s.is_finite(), "state went non-finite: {s:?}");
        assert!(
            s.surge <= last && s.surge >= 0.0,
            "surge must fall monotonically"
        );
        last = s.surge;
    }
    assert!(
        s.surge < 0.5,
        "after 300 s of coasting surge is still {}",
        s.surge
    );
    // Straight track: no heading change, no sideways motion off the initial course.
    assert!((s.heading - 0.3).abs() < 1e-12);
    let along = s.north * 0.3f64.cos() + s.east * 0.3f64.sin();
    let across = -s.north * 0.3f64.sin() + s.east * 0.3f64.cos();
    assert!(
        along > 100.0 && across.abs() < 1e-9,
        "along {along}, across {across}"
    );
}

#[test]
fn positive_rudder_gives_a_clockwise_turn() {
    let boat = Boat::fujin();
    let mut s = State {
        surge: 2.0,
        ..Default::default()
    };
    let right = Input::from_degrees(90.0, 10.0);
    for _ in 0..(3.0 / DT) as usize {
        s = rk4_step(&boat, &s, &right, &still(), DT);
    }
    assert!(
        s.yaw_rate > 0.0 && s.heading > 0.0 && s.heading < 1.0,
        "{s:?}"
    );
}

/// Sails a beam reach on heading 90 with the sail at its optimum and a proportional heading
/// hold on the rudder; returns the settled state, the forces and the heel over the last 20 s.
fn beam_reach(wind_from_deg: f64, speed: f64) -> (State, sailmpc::model::Forces, Vec<f64>) {
    let boat = Boat::fujin();
    let wind = TrueWind::from_degrees(speed, wind_from_deg);
    let target = 90f64.to_radians();
    let control = |s: &State| {
        let aw = apparent_wind(s, &wind);
        let rudder = (2.0 * wrap_pi(target - s.heading) - s.yaw_rate).clamp(-0.6, 0.6);
        Input {
            sail: boat.optimal_sail(aw.angle),
            rudder,
        }
    };
    let mut s = State {
        heading: target,
        surge: 2.0,
        ..Default::default()
    };
    let mut heel = Vec::new();
    let steps = (150.0 / DT) as usize;
    for k in 0..steps {
        s = rk4_step(&boat, &s, &control(&s), &wind, DT);
        assert!(s.is_finite());
        if k >= steps - (20.0 / DT) as usize {
            heel.push(s.heel);
        }
    }
    let f = forces(&boat, &s, &control(&s), &wind);
    (s, f, heel)
}

#[test]
fn beam_reach_settles_heeled_and_drifting_to_leeward_with_balanced_side_forces() {
    // Heading east with the wind from the south: the wind is on the starboard beam, leeward is
    // port, so heel and drift are both negative.
    let (s, f, heel) = beam_reach(180.0, 5.0);
    assert!(s.surge > 3.0 && s.surge < 4.0, "surge {}", s.surge);
    assert!(
        s.heel < -3f64.to_radians(),
        "heel {} deg",
        s.heel.to_degrees()
    );
    assert!(s.sway < 0.0, "drift {}", s.sway);
    let water = f.hull.y + f.rudder.y;
    assert!(
        (water + f.sail.y).abs() < 0.05 * f.sail.y.abs(),
        "sail side force {} vs hull + rudder {}",
        f.sail.y,
        water
    );
    // Settled: heel varies by less than 0.1 deg over the last 20 s.
    let (lo, hi) = heel
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &h| (a.min(h), b.max(h)));
    assert!(
        (hi - lo).to_degrees() < 0.1,
        "heel still moving: {lo} .. {hi}"
    );
}

#[test]
fn wind_on_the_other_side_gives_the_mirror_image() {
    let (a, fa, _) = beam_reach(180.0, 5.0);
    let (b, fb, _) = beam_reach(0.0, 5.0);
    assert!(
        (a.surge - b.surge).abs() < 1e-6,
        "{} vs {}",
        a.surge,
        b.surge
    );
    assert!((a.heel + b.heel).abs() < 1e-6 && b.heel > 0.0);
    assert!((a.sway + b.sway).abs() < 1e-6);
    assert!(
        (wrap_pi(a.heading - 90f64.to_radians()) + wrap_pi(b.heading - 90f64.to_radians())).abs()
            < 1e-6
    );
    assert!((fa.sail.y + fb.sail.y).abs() < 1e-3 && (fa.sail.k + fb.sail.k).abs() < 1e-3);
}

#[test]
fn beam_reach_lands_near_the_check_values() {
    // docs/model.md, reference values: 2.6 / 3.5 / 4.25 m/s and 4.3 / 9.9 / 21 deg heel in 3 / 5 / 8 m/s.
    for (tws, u, heel) in [(3.0, 2.6, 4.3), (5.0, 3.5, 9.9), (8.0, 4.25, 21.0)] {
        let (s, _, _) = beam_reach(180.0, tws);
        assert!((s.surge - u).abs() < 0.15, "{tws} m/s: surge {}", s.surge);
        assert!(
            (-s.heel.to_degrees() - heel).abs() < 0.15 * heel,
            "{tws} m/s: heel {}",
            s.heel.to_degrees()
        );
    }
}

#[test]
fn halving_the_step_changes_a_run_by_less_than_a_millimetre() {
    // Smooth runs only: the boom's flip at a gybe or tack is a discontinuity that no fixed-step
    // method integrates to fourth order, and with fixed inputs a reach soon wanders into one.
    // So: 12 s of a beam reach (no gybe yet) and 60 s of a rudder turn in still air.
    let boat = Boat::fujin();
    let reach = (
        TrueWind::from_degrees(5.0, 180.0),
        Input::from_degrees(20.0, -1.8),
        12.0,
    );
    let turn = (TrueWind::default(), Input::from_degrees(90.0, 10.0), 60.0);
    for (wind, u, duration) in [reach, turn] {
        let start = State {
            heading: 1.6,
            surge: 3.0,
            heel: -0.15,
            ..Default::default()
        };
        let run = |dt: f64| {
            let mut s = start;
            for _ in 0..(duration / dt).round() as usize {
                s = rk4_step(&boat, &s, &u, &wind, dt);
            }
            s
        };
        let (a, b) = (run(0.02), run(0.01));
        let gap = (a.north - b.north).hypot(a.east - b.east);
        let travelled = a.north.hypot(a.east);
        assert!(
            travelled > 10.0 && gap < 1e-3,
            "positions differ by {gap} m after {travelled} m"
        );
    }
}
