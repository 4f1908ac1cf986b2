//! Criterion benches: one MPC step at N = 10 (linearise, condense, solve) for each MPC form,
//! and the whole four-point experiment for one controller.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use sailmpc::control::{ControllerKind, Mpc, MpcConfig, MpcMode};
use sailmpc::experiment;
use sailmpc::guidance::GuidanceConfig;
use sailmpc::model::{Boat, State, TrueWind};
use sailmpc::scenario::Scenario;

fn mpc_step(c: &mut Criterion) {
    let boat = Boat::fujin();
    let state = State {
        heading: 1.6,
        heel: -0.1,
        surge: 3.0,
        sway: -0.04,
        yaw_rate: 0.01,
        roll_rate: 0.01,
        ..Default::default()
    };
    let wind = TrueWind::from_degrees(5.0, 180.0);
    for (name, mode) in [
        ("mpc_step_collaborative_n10", MpcMode::Collaborative),
        ("mpc_step_separated_n10", MpcMode::Separated),
        ("mpc_step_offset_free_n10", MpcMode::OffsetFree),
    ] {
        let mut mpc = Mpc::new(boat.clone(), MpcConfig::paper(mode));
        c.bench_function(name, |b| {
            b.iter(|| mpc.step(black_box(&state), black_box(&wind), black_box(1.57)))
        });
    }
}

fn four_point(c: &mut Criterion) {
    let scenario = match Scenario::from_file("sitl/four_point.toml".as_ref()) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let mut group = c.benchmark_group("experiment");
    group.sample_size(10);
    for kind in [ControllerKind::Collaborative, ControllerKind::Separated] {
        group.bench_function(format!("four_point_{}", kind.slug()), |b| {
            b.iter(|| experiment::run(&scenario, kind, GuidanceConfig::default(), &mut |_| {}))
        });
    }
    group.finish();
}

criterion_group!(benches, mpc_step, four_point);
criterion_main!(benches);
