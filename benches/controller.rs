//! Criterion benches: one MPC step at N = 10 for each MPC form, in the default configuration
//! (`default_params`) and the paper's (`MpcConfig::paper`), with the step's stages apart
//! (linearise = Jacobians + zero-order hold, condense, solve); and the whole four-point
//! experiment for one controller.

use std::time::Duration;

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use sailmpc::control::{ControllerKind, Mpc, MpcConfig, MpcMode};
use sailmpc::experiment;
use sailmpc::model::{Boat, State, TrueWind};
use sailmpc::scenario::Scenario;

/// A beam reach in 5 m/s, slightly off the reference: a typical period.
fn situation() -> (State, TrueWind, f64) {
    let state = State {
        heading: 1.6,
        heel: -0.1,
        surge: 3.0,
        sway: -0.04,
        yaw_rate: 0.01,
        roll_rate: 0.01,
        ..Default::default()
    };
    (state, TrueWind::from_degrees(5.0, 180.0), 1.57)
}

fn configs() -> Vec<(&'static str, MpcMode, MpcConfig)> {
    let params = sailmpc::default_params();
    let modes = [
        ("collaborative", MpcMode::Collaborative),
        ("separated", MpcMode::Separated),
        ("offset_free", MpcMode::OffsetFree),
    ];
    let mut out = Vec::new();
    for (name, mode) in modes {
        out.push((name, mode, MpcConfig::from_params(&params, mode)));
    }
    for (name, mode) in modes {
        out.push((name, mode, MpcConfig::paper(mode)));
    }
    out
}

fn mpc_step(c: &mut Criterion) {
    let boat = Boat::fujin();
    let (state, wind, heading_ref) = situation();
    for (i, (name, _, config)) in configs().into_iter().enumerate() {
        let which = if i < 3 { "default" } else { "paper" };
        let mut group = c.benchmark_group(format!("mpc_{which}_{name}_n10"));
        let mut mpc = Mpc::new(boat.clone(), config);
        group.bench_function("step", |b| {
            b.iter(|| mpc.step(black_box(&state), black_box(&wind), black_box(heading_ref)))
        });
        let period = mpc.prepare(&state, &wind, heading_ref);
        group.bench_function("linearise", |b| {
            b.iter(|| mpc.linearise(black_box(&period), black_box(&state), black_box(&wind)))
        });
        let model = mpc.linearise(&period, &state, &wind);
        group.bench_function("condense", |b| {
            b.iter(|| mpc.condense(black_box(&period), black_box(&model)))
        });
        let qp = mpc.condense(&period, &model);
        group.bench_function("solve", |b| b.iter(|| mpc.solve(black_box(&qp))));
        group.finish();
    }
}

fn four_point(c: &mut Criterion) {
    let scenario = match Scenario::from_file("scenarios/four_point.toml".as_ref()) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let params = sailmpc::default_params();
    let mut group = c.benchmark_group("experiment");
    group.sample_size(10);
    for kind in [ControllerKind::Collaborative, ControllerKind::Separated] {
        group.bench_function(format!("four_point_{}", kind.slug()), |b| {
            b.iter(|| experiment::run(&scenario, kind, &params, &mut |_| {}))
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_secs(1));
    targets = mpc_step, four_point
}
criterion_main!(benches);
