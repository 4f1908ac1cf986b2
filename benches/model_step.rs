//! Criterion bench: one model evaluation and one RK4 step of the boat model on a beam reach,
//! and one wind speed's speed polar (80 steady states, heel capped at 15 deg).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use sailmpc::model::{
    derivatives, rk4_step, Boat, Input, PolarCurve, State, TrueWind, DEFAULT_STEP_S,
};

fn bench(c: &mut Criterion) {
    let boat = Boat::fujin();
    let state = State {
        heading: 1.6,
        heel: -0.17,
        surge: 3.5,
        sway: -0.04,
        yaw_rate: 0.01,
        roll_rate: 0.01,
        ..Default::default()
    };
    let input = Input::from_degrees(20.0, -1.8);
    let wind = TrueWind::from_degrees(5.0, 180.0);
    c.bench_function("model_derivatives", |b| {
        b.iter(|| {
            derivatives(
                black_box(&boat),
                black_box(&state),
                black_box(&input),
                black_box(&wind),
            )
        })
    });
    c.bench_function("model_rk4_step", |b| {
        b.iter(|| {
            rk4_step(
                black_box(&boat),
                black_box(&state),
                black_box(&input),
                black_box(&wind),
                DEFAULT_STEP_S,
            )
        })
    });
    let heel_max = Some(15f64.to_radians());
    c.bench_function("polar_curve_8mps", |b| {
        b.iter(|| PolarCurve::compute(black_box(&boat), black_box(8.0), heel_max))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
