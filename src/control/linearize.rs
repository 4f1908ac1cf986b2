//! Jacobians of the model, `A_J = df/dx` and `B_J = df/du`, by central finite differences of
//! the very `derivatives` function the simulator integrates (so the MPC predicts with the same
//! physics). The sail polar is C1 (PCHIP), so the differences are well defined everywhere
//! except at a gybe, where the boom flips.

// Matrix code indexes rows and columns by number, as the equations in the docs do.
#![allow(clippy::needless_range_loop)]

use crate::model::{derivatives, Boat, Input, State, TrueWind, NU, NX};

/// The model linearised at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jacobians {
    /// f(x0, u0).
    pub f0: [f64; NX],
    /// df/dx, row-major.
    pub a: [[f64; NX]; NX],
    /// df/du, row-major.
    pub b: [[f64; NU]; NX],
}

/// Perturbation sizes: about sqrt(machine epsilon) times the variable's typical scale.
const STATE_STEP: [f64; NX] = [1e-3, 1e-3, 1e-6, 1e-6, 1e-6, 1e-6, 1e-7, 1e-7];
const INPUT_STEP: f64 = 1e-6;

/// Linearises `f` at `state`, `input` in `wind`.
pub fn jacobians(boat: &Boat, state: &State, input: &Input, wind: &TrueWind) -> Jacobians {
    let f =
        |x: &[f64; NX], u: &Input| derivatives(boat, &State::from_array(*x), u, wind).to_array();
    let x0 = state.to_array();
    let f0 = f(&x0, input);
    let mut a = [[0.0; NX]; NX];
    for j in 0..NX {
        let h = STATE_STEP[j];
        let (mut xp, mut xm) = (x0, x0);
        xp[j] += h;
        xm[j] -= h;
        let (fp, fm) = (f(&xp, input), f(&xm, input));
        for i in 0..NX {
            a[i][j] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    let mut b = [[0.0; NU]; NX];
    for j in 0..NU {
        let (mut up, mut um) = (*input, *input);
        // Keep both sides inside the bounds where clamping would flatten the difference.
        let (lo, hi) = if j == 0 {
            (0.0, boat.sail_max)
        } else {
            (-boat.rudder_max, boat.rudder_max)
        };
        let v = if j == 0 { input.sail } else { input.rudder };
        let (vp, vm) = ((v + INPUT_STEP).min(hi), (v - INPUT_STEP).max(lo));
        if j == 0 {
            up.sail = vp;
            um.sail = vm;
        } else {
            up.rudder = vp;
            um.rudder = vm;
        }
        let (fp, fm) = (f(&x0, &up), f(&x0, &um));
        for i in 0..NX {
            b[i][j] = (fp[i] - fm[i]) / (vp - vm);
        }
    }
    Jacobians { f0, a, b }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobian_predicts_a_small_step() {
        let boat = Boat::fujin();
        let wind = TrueWind::from_degrees(5.0, 180.0);
        let s = State {
            heading: 1.6,
            heel: -0.15,
            surge: 3.4,
            sway: -0.04,
            yaw_rate: 0.02,
            roll_rate: 0.01,
            ..Default::default()
        };
        let u = Input::from_degrees(20.0, -2.0);
        let j = jacobians(&boat, &s, &u, &wind);
        // Small enough that the second-order terms stay under 5 % of the first-order ones.
        let dx = [0.0, 0.0, 0.002, 0.001, 0.004, 0.001, 0.0004, 0.0006];
        let du = [0.002, 0.002];
        let mut x = s.to_array();
        for i in 0..NX {
            x[i] += dx[i];
        }
        let u2 = Input {
            sail: u.sail + du[0],
            rudder: u.rudder + du[1],
        };
        let exact = derivatives(&boat, &State::from_array(x), &u2, &wind).to_array();
        for i in 0..NX {
            let lin: f64 = j.f0[i]
                + (0..NX).map(|k| j.a[i][k] * dx[k]).sum::<f64>()
                + (0..NU).map(|k| j.b[i][k] * du[k]).sum::<f64>();
            let scale = exact[i].abs().max(j.f0[i].abs()).max(1e-3);
            assert!(
                (lin - exact[i]).abs() < 0.05 * scale,
                "row {i}: linear {lin} vs exact {}",
                exact[i]
            );
        }
    }

    #[test]
    fn rudder_column_has_the_right_sign() {
        let boat = Boat::fujin();
        let s = State {
            surge: 3.0,
            ..Default::default()
        };
        let j = jacobians(
            &boat,
            &s,
            &Input::from_degrees(30.0, 0.0),
            &TrueWind::default(),
        );
        assert!(
            j.b[6][1] > 0.0,
            "more rudder, more clockwise yaw acceleration"
        );
    }
}
