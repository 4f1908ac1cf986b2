//! Fixed-step fourth-order Runge-Kutta integration of the model.
//!
//! The default step is 0.02 s: the fastest motion is the roll oscillation (4.56 s period), so
//! that is over 200 steps a period, where RK4's phase and amplitude errors are far below
//! anything the tests or the controller can see (halving the step moves a smooth 60 s run by
//! under 1 mm, `tests/physics.rs`). A gybe or tack flips the boom from one side to the other
//! within one step; that discontinuity is physical and costs the method its order there.

use super::boat::Boat;
use super::dynamics::derivatives;
use super::wind::TrueWind;
use super::{wrap_2pi, Input, State, NX};

/// Default integration step, s.
pub const DEFAULT_STEP_S: f64 = 0.02;

/// Advances `state` by `dt` seconds with constant `input` and `wind` (heading wrapped to [0, 2 pi)).
pub fn rk4_step(boat: &Boat, state: &State, input: &Input, wind: &TrueWind, dt: f64) -> State {
    let f = |x: [f64; NX]| derivatives(boat, &State::from_array(x), input, wind).to_array();
    let x0 = state.to_array();
    let k1 = f(x0);
    let k2 = f(axpy(&x0, 0.5 * dt, &k1));
    let k3 = f(axpy(&x0, 0.5 * dt, &k2));
    let k4 = f(axpy(&x0, dt, &k3));
    let mut x = x0;
    for j in 0..NX {
        x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
    }
    let mut next = State::from_array(x);
    next.heading = wrap_2pi(next.heading);
    next
}

fn axpy(x: &[f64; NX], a: f64, y: &[f64; NX]) -> [f64; NX] {
    let mut out = *x;
    for j in 0..NX {
        out[j] += a * y[j];
    }
    out
}
