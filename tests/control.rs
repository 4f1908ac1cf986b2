//! Controller checks: the MPC stays inside its bounds, turns the short way across north,
//! falls back when its solver fails, removes the steady yaw error in its offset-free form, and
//! the paper's experiments point where the paper's did on roll and path deviation.

use sailmpc::control::{
    ArduPilotConfig, ArduPilotController, Controller, ControllerKind, Mpc, MpcConfig, MpcMode,
    QpLimits, QpStatus,
};
use sailmpc::experiment::{self, SidewindMetrics};
use sailmpc::model::{wrap_pi, Boat, Input, State, TrueWind};
use sailmpc::scenario::{simulate, Annotations, ControlLaw, Scenario, Timing};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn scenario(name: &str) -> Scenario {
    match Scenario::from_file(format!("scenarios/{name}.toml").as_ref()) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn mpc_plans_respect_every_bound_on_random_states() {
    let boat = Boat::fujin();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for mode in [
        MpcMode::Collaborative,
        MpcMode::Separated,
        MpcMode::OffsetFree,
    ] {
        let mut mpc = Mpc::new(boat.clone(), MpcConfig::paper(mode));
        for _ in 0..100 {
            let state = State {
                heading: rng.gen_range(0.0..std::f64::consts::TAU),
                heel: rng.gen_range(-0.4..0.4),
                surge: rng.gen_range(0.2..4.5),
                sway: rng.gen_range(-0.3..0.3),
                yaw_rate: rng.gen_range(-0.2..0.2),
                roll_rate: rng.gen_range(-0.2..0.2),
                ..Default::default()
            };
            let wind = TrueWind {
                speed: rng.gen_range(1.0..10.0),
                from: rng.gen_range(0.0..std::f64::consts::TAU),
            };
            let step = mpc.step(&state, &wind, rng.gen_range(0.0..std::f64::consts::TAU));
            assert_eq!(step.status, QpStatus::Solved, "{state:?} {wind:?}");
            for u in &step.plan {
                assert!(
                    u.sail >= -1e-6 && u.sail <= 90f64.to_radians() + 1e-6,
                    "sail {}",
                    u.sail.to_degrees()
                );
                assert!(
                    u.rudder.abs() <= 35f64.to_radians() + 1e-6,
                    "rudder {}",
                    u.rudder.to_degrees()
                );
            }
            assert_eq!(step.plan.len(), 10);
        }
    }
}

/// A heading hold on a fixed reference.
struct Hold(Box<dyn Controller>, f64);

impl ControlLaw for Hold {
    fn control(&mut self, t: f64, s: &State, w: &TrueWind) -> (Input, Annotations) {
        let c = self.0.command(t, s, w, self.1);
        (
            c.input,
            Annotations {
                heading_ref: Some(self.1),
                fallback: c.fallback,
                ..Default::default()
            },
        )
    }
}

#[test]
fn a_reference_across_north_turns_the_short_way() {
    for (from, to) in [(350.0, 10.0), (10.0, 350.0)] {
        let mut sc = scenario("sidewind");
        sc.initial.heading_deg = from;
        // Wind from the west: both headings are a beam reach, no tack in between.
        sc.wind = sailmpc::scenario::WindSpec::constant(4.0, 270.0);
        let mpc = Mpc::new(sc.boat.clone(), MpcConfig::paper(MpcMode::Collaborative));
        let mut law = Hold(Box::new(mpc), f64::to_radians(to));
        let series = simulate(
            &sc,
            &sc.wind.field(),
            Timing::default(),
            40.0,
            &mut law,
            &mut |_| {},
        );
        let first = &series.samples[5];
        let turn = first.input.rudder.signum();
        assert_eq!(
            turn,
            // Across north, 350 -> 10 is clockwise (positive rudder), 10 -> 350 anticlockwise.
            if from > to { 1.0 } else { -1.0 },
            "first rudder {} deg",
            first.input.rudder.to_degrees()
        );
        for s in &series.samples {
            let off_north = wrap_pi(s.state.heading).to_degrees().abs();
            assert!(
                off_north < 30.0,
                "went the long way: heading {} deg at {} s",
                s.state.heading.to_degrees(),
                s.t
            );
        }
        let last = series
            .samples
            .last()
            .map(|s| s.state.heading)
            .unwrap_or(0.0);
        assert!(wrap_pi(last - f64::to_radians(to)).abs() < 2f64.to_radians());
    }
}

#[test]
fn the_fallback_engages_when_the_solver_fails_and_is_counted() {
    let boat = Boat::fujin();
    let mut config = MpcConfig::paper(MpcMode::Collaborative);
    // No iteration allowed: the solver gives up at once (its first iteration, the
    // unconstrained minimum, is already the answer when nothing binds, so 1 would succeed).
    config.limits = QpLimits {
        max_iter: 0,
        ..QpLimits::default()
    };
    let mut mpc = Mpc::new(boat.clone(), config);
    let state = State {
        heading: 1.0,
        surge: 3.0,
        ..Default::default()
    };
    let wind = TrueWind::from_degrees(5.0, 180.0);
    for k in 1..=3 {
        let cmd = mpc.command(0.0, &state, &wind, 1.3);
        assert!(cmd.fallback);
        assert_eq!(mpc.fallback_count(), k);
        let aw = sailmpc::model::apparent_wind(&state, &wind);
        assert!(
            (cmd.input.sail - boat.optimal_sail(aw.angle)).abs() < 1e-9,
            "fallback sail is delta_s_opt"
        );
        assert!(
            cmd.input.rudder > 0.0,
            "fallback rudder steers toward the reference"
        );
    }
    let mut ok = Mpc::new(boat, MpcConfig::paper(MpcMode::Collaborative));
    assert!(!ok.command(0.0, &state, &wind, 1.3).fallback);
    assert_eq!(ok.fallback_count(), 0);
}

#[test]
fn the_ardupilot_heading_pid_holds_a_beam_reach_within_a_degree() {
    let sc = scenario("sidewind");
    let ctl = ArduPilotController::new(sc.boat.clone(), ArduPilotConfig::default());
    let mut law = Hold(Box::new(ctl), 90f64.to_radians());
    let series = simulate(
        &sc,
        &sc.wind.field(),
        Timing::default(),
        sc.duration_s,
        &mut law,
        &mut |_| {},
    );
    let m = SidewindMetrics::compute(&series, &[0.0, 50.0, 100.0], 150.0);
    assert!(m.yaw_error.iter().all(|e| *e < 1.0), "{:?}", m.yaw_error);
}

fn sidewind_metrics() -> Vec<(ControllerKind, SidewindMetrics)> {
    let sc = scenario("sidewind");
    experiment::sidewind(
        &sc,
        &ControllerKind::ALL,
        &sc.params_over(&sailmpc::default_params()),
        &|_| {},
    )
    .into_iter()
    .map(|r| (r.run.controller, r.metrics))
    .collect()
}

fn metrics_of(all: &[(ControllerKind, SidewindMetrics)], k: ControllerKind) -> &SidewindMetrics {
    &all.iter().find(|(c, _)| *c == k).expect("ran").1
}

#[test]
fn side_wind_collaborative_rolls_less_than_separated_in_every_phase() {
    let all = sidewind_metrics();
    let (c, s) = (
        metrics_of(&all, ControllerKind::Collaborative),
        metrics_of(&all, ControllerKind::Separated),
    );
    for phase in 0..3 {
        assert!(
            c.roll[phase] < s.roll[phase],
            "phase {phase}: {} vs {}",
            c.roll[phase],
            s.roll[phase]
        );
    }
    // And, as the paper, the price is thrust: collaborative sails slower in the 5 and 8 m/s phases.
    assert!(
        c.surge_converged[1] < s.surge_converged[1] && c.surge_converged[2] < s.surge_converged[2]
    );
}

#[test]
fn offset_free_holds_yaw_within_two_degrees_with_no_more_roll() {
    let all = sidewind_metrics();
    let (c, o) = (
        metrics_of(&all, ControllerKind::Collaborative),
        metrics_of(&all, ControllerKind::OffsetFree),
    );
    for phase in 0..3 {
        assert!(
            o.yaw_error[phase] < 2.0,
            "phase {phase}: yaw error {}",
            o.yaw_error[phase]
        );
        assert!(
            o.roll[phase] <= c.roll[phase] * 1.05,
            "phase {phase}: roll {} vs {}",
            o.roll[phase],
            c.roll[phase]
        );
    }
}

#[test]
fn offset_free_removes_the_yaw_error_that_a_model_mismatch_leaves() {
    // The plant has no sail lever arm ahead of the CG and a 28 % weaker rudder than the model
    // the controllers predict with: the plain MPC then settles off its heading.
    let mut sc = scenario("sidewind");
    let nominal = sc.boat.clone();
    let text = std::fs::read_to_string("boats/fujin.toml").expect("fujin.toml");
    let plant = text
        .replace("x_ce = 0.67", "x_ce = 0.0")
        .replace("c_nd = 9.74e-2", "c_nd = 7.0e-2");
    assert_ne!(plant, text);
    sc.boat = Boat::from_toml(&plant, "mismatch.toml".as_ref()).expect("plant boat");
    let run = |mode| {
        let mut law = Hold(
            Box::new(Mpc::new(nominal.clone(), MpcConfig::paper(mode))),
            90f64.to_radians(),
        );
        let series = simulate(
            &sc,
            &sc.wind.field(),
            Timing::default(),
            sc.duration_s,
            &mut law,
            &mut |_| {},
        );
        SidewindMetrics::compute(&series, &[0.0, 50.0, 100.0], 150.0)
    };
    let (plain, free) = (run(MpcMode::Collaborative), run(MpcMode::OffsetFree));
    for phase in 0..3 {
        assert!(
            plain.yaw_error[phase] > 0.8,
            "the mismatch should show: {:?}",
            plain.yaw_error
        );
        assert!(
            free.yaw_error[phase] < 0.5,
            "offset-free: {:?}",
            free.yaw_error
        );
    }
}

#[test]
fn four_point_completes_for_every_controller_and_collaborative_is_steadier() {
    let sc = scenario("four_point");
    let results = experiment::four_point(
        &sc,
        &ControllerKind::ALL,
        &sc.params_over(&sailmpc::default_params()),
        &|_| {},
    );
    for r in &results {
        assert!(
            r.metrics.complete(),
            "{} arrivals {:?}",
            r.run.controller.slug(),
            r.metrics.arrival_s
        );
        let order: Vec<usize> = r.run.arrivals.iter().map(|a| a.waypoint).collect();
        assert_eq!(order, vec![0, 1, 2, 3]);
        assert_eq!(r.run.fallbacks, 0, "{}", r.run.controller.slug());
    }
    let get = |k| {
        &results
            .iter()
            .find(|r| r.run.controller == k)
            .expect("ran")
            .metrics
    };
    let (c, s) = (
        get(ControllerKind::Collaborative),
        get(ControllerKind::Separated),
    );
    assert!(
        c.roll_mean < s.roll_mean,
        "mean roll {} vs {}",
        c.roll_mean,
        s.roll_mean
    );
    let sum = |v: &[f64]| v.iter().sum::<f64>();
    assert!(
        sum(&c.mean_deviation) < sum(&s.mean_deviation),
        "summed mean deviation {} vs {}",
        sum(&c.mean_deviation),
        sum(&s.mean_deviation)
    );
}
