//! From the linearisation `x' = f0 + A_J (x - x0) + B_J (u - u0)` to the one-period map the MPC
//! predicts with, `dx(k+1) = A dx(k) + B du(k) + c`, with `dx = x - x0`, `du = u - u0`.
//!
//! The exact zero-order hold (docs/mpc.md): the input is held over the period, so the
//! affine system is integrated exactly by the matrix exponential of the augmented matrix
//! `T [[A_J, B_J, f0], [0, 0, 0], [0, 0, 0]]`, whose top block row is `[A, B, c]`. Forward Euler
//! (`A = I + T A_J`, the paper's) is kept only to reproduce the paper: the roll-rate damping
//! puts an eigenvalue of A_J near -4.5 to -8.3 1/s, and at T = 0.5 s `I + T A_J` then has a
//! spectral radius above 1, so its predicted roll diverges within the horizon.

use nalgebra::SMatrix;

use super::linearize::Jacobians;
use super::motion::{InputMatrix, Motion, StateMatrix, NI, NS};

/// How the linearisation is turned into a discrete map (MPC_DISC).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Discretisation {
    /// Exact zero-order hold (the default).
    ZeroOrderHold,
    /// Forward Euler, as the paper (unstable for the roll mode at T = 0.5 s).
    Euler,
}

/// The one-period map `dx(k+1) = a dx(k) + b du(k) + drift`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteModel {
    /// State transition.
    pub a: StateMatrix,
    /// Input matrix.
    pub b: InputMatrix,
    /// The affine term: where the state goes in one period from the linearisation point.
    pub drift: Motion,
}

/// Size of the augmented matrix: states, inputs and the constant 1 of the affine term.
const NA: usize = NS + NI + 1;

/// The discrete map of `jac` over a period of `period_s` seconds.
pub fn discretise(jac: &Jacobians, period_s: f64, method: Discretisation) -> DiscreteModel {
    match method {
        Discretisation::ZeroOrderHold => {
            let mut m = SMatrix::<f64, NA, NA>::zeros();
            m.fixed_view_mut::<NS, NS>(0, 0).copy_from(&jac.a);
            m.fixed_view_mut::<NS, NI>(0, NS).copy_from(&jac.b);
            m.fixed_view_mut::<NS, 1>(0, NS + NI).copy_from(&jac.f0);
            let e = (m * period_s).exp();
            DiscreteModel {
                a: e.fixed_view::<NS, NS>(0, 0).into_owned(),
                b: e.fixed_view::<NS, NI>(0, NS).into_owned(),
                drift: e.fixed_view::<NS, 1>(0, NS + NI).into_owned(),
            }
        }
        Discretisation::Euler => DiscreteModel {
            a: StateMatrix::identity() + jac.a * period_s,
            b: jac.b * period_s,
            drift: jac.f0 * period_s,
        },
    }
}

impl DiscreteModel {
    /// The deviation `steps` periods ahead with `du` held throughout, from `dx = 0`.
    pub fn predict(&self, du: &nalgebra::SVector<f64, NI>, steps: usize) -> Motion {
        (0..steps).fold(Motion::zeros(), |dx, _| {
            self.a * dx + self.b * du + self.drift
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::linearize::jacobians;
    use super::super::motion::{input_vector, motion, InputVector, HEADING, HEEL, SAIL};
    use super::*;
    use crate::model::{rk4_step, Boat, Input, PolarCurve, State, TrueWind, DEFAULT_STEP_S};

    /// The beam-reach steady state at `tws` (wind from the north, heading east).
    fn beam_reach(boat: &Boat, tws: f64) -> (State, Input, TrueWind) {
        let curve = PolarCurve::compute(boat, tws, None);
        let p = curve
            .points
            .iter()
            .find(|p| (p.twa.to_degrees() - 90.0).abs() < 1e-6)
            .expect("a beam-reach steady state");
        let state = State {
            heading: p.twa,
            heel: p.heel,
            surge: p.surge,
            sway: p.surge * p.leeway.tan() / p.heel.cos(),
            ..State::default()
        };
        let input = Input {
            sail: p.sail,
            rudder: p.rudder,
        };
        (
            state,
            input,
            TrueWind {
                speed: tws,
                from: 0.0,
            },
        )
    }

    /// Relative error of the predicted heel and heading change at step `n` after a small step
    /// on `channel`, against the nonlinear model integrated by RK4.
    fn prediction_errors(tws: f64, channel: usize, method: Discretisation) -> (f64, f64) {
        let (boat, period, n) = (Boat::fujin(), 0.5, 10);
        let (state, input, wind) = beam_reach(&boat, tws);
        // Small enough that the model's curvature stays out of the comparison (the error of the
        // linear prediction grows with the step: about 1 % at 0.5 mrad, 10 % at 10 mrad).
        let du = InputVector::ith(channel, 5e-4);
        let model = discretise(&jacobians(&boat, &state, &input, &wind), period, method);
        let predicted = model.predict(&du, n);
        let stepped = crate::control::motion::input_of(&(input_vector(&input) + du));
        let rk4_steps = (n as f64 * period / DEFAULT_STEP_S).round() as usize;
        let end = (0..rk4_steps).fold(state, |s, _| {
            rk4_step(&boat, &s, &stepped, &wind, DEFAULT_STEP_S)
        });
        let actual = motion(&end) - motion(&state);
        let rel = |i: usize| (predicted[i] - actual[i]).abs() / actual[i].abs();
        (rel(HEEL), rel(HEADING))
    }

    #[test]
    fn zoh_prediction_matches_the_nonlinear_model_at_the_side_wind_steady_states() {
        // Ten periods of 0.5 s after a sail step, as the MPC predicts at the paper's settings.
        for tws in [3.0, 5.0, 8.0] {
            let (heel, yaw) = prediction_errors(tws, SAIL, Discretisation::ZeroOrderHold);
            assert!(
                heel < 0.03 && yaw < 0.03,
                "{tws} m/s: heel error {heel}, yaw error {yaw}"
            );
        }
    }

    #[test]
    fn euler_prediction_of_the_roll_diverges_at_the_papers_period() {
        for tws in [3.0, 5.0, 8.0] {
            let (heel, yaw) = prediction_errors(tws, SAIL, Discretisation::Euler);
            assert!(
                heel > 1.0,
                "{tws} m/s: Euler heel error only {heel} (yaw {yaw})"
            );
        }
    }

    #[test]
    fn the_drift_is_where_the_free_system_goes_in_one_period() {
        // Off equilibrium (yawing, heeled, slow), the affine term carries the motion.
        let boat = Boat::fujin();
        let wind = TrueWind::from_degrees(5.0, 0.0);
        let state = State {
            heading: 1.4,
            heel: 0.05,
            surge: 2.0,
            yaw_rate: 0.05,
            ..State::default()
        };
        let input = Input::from_degrees(40.0, 3.0);
        let model = discretise(
            &jacobians(&boat, &state, &input, &wind),
            0.1,
            Discretisation::ZeroOrderHold,
        );
        let end = (0..5).fold(state, |s, _| rk4_step(&boat, &s, &input, &wind, 0.02));
        let actual = motion(&end) - motion(&state);
        let error = (model.drift - actual).amax();
        assert!(
            error < 0.02 * actual.amax(),
            "{} vs {}",
            model.drift,
            actual
        );
    }
}
