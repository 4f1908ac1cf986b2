//! Jacobians of the model, `A_J = df/dx` and `B_J = df/du`, by central finite differences of
//! the very `derivatives` function the simulator integrates (so the MPC predicts with the same
//! physics). The sail polar is C1 (PCHIP), so the differences are well defined everywhere
//! except at a gybe, where the boom flips: there the smooth side's one-sided difference is
//! taken.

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
        let column = difference(&f0, &fp, &fm, h);
        for i in 0..NX {
            a[i][j] = column[i];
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

/// How much larger one one-sided difference must be than the other to count as a jump.
const JUMP_RATIO: f64 = 10.0;

/// The derivative along one variable from f at x0, x0 + h and x0 - h: the central difference,
/// unless the two sides disagree by more than JUMP_RATIO. Then a discontinuity lies within h
/// (the boom flipping side with the apparent wind dead astern), and the smooth side's one-sided
/// difference is the derivative of the branch the boat is on.
fn difference(f0: &[f64; NX], fp: &[f64; NX], fm: &[f64; NX], h: f64) -> [f64; NX] {
    let mut fwd = [0.0; NX];
    let mut bwd = [0.0; NX];
    for i in 0..NX {
        fwd[i] = (fp[i] - f0[i]) / h;
        bwd[i] = (f0[i] - fm[i]) / h;
    }
    let norm = |v: &[f64; NX]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let (nf, nb) = (norm(&fwd), norm(&bwd));
    if nf > JUMP_RATIO * nb + 1e-9 {
        bwd
    } else if nb > JUMP_RATIO * nf + 1e-9 {
        fwd
    } else {
        let mut c = [0.0; NX];
        for i in 0..NX {
            c[i] = (fp[i] - fm[i]) / (2.0 * h);
        }
        c
    }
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

    #[test]
    fn dead_downwind_the_boom_flip_does_not_enter_the_jacobian() {
        // Heading north, wind from the south: the apparent wind is dead astern and a heading
        // step of 1e-6 rad either way puts the boom on the other side. A central difference
        // across that flip gave d(sway acceleration)/d(heading) of about -943.
        let boat = Boat::fujin();
        let wind = TrueWind::from_degrees(2.0, 180.0);
        let s = State {
            surge: 1.0,
            ..State::default()
        };
        let input = Input {
            sail: boat.optimal_sail(std::f64::consts::PI),
            rudder: 0.0,
        };
        let j = jacobians(&boat, &s, &input, &wind);
        for row in &j.a {
            assert!(row[2].abs() < 10.0, "{row:?}");
        }
        let mut mpc = crate::control::Mpc::new(
            boat,
            crate::control::MpcConfig::paper(crate::control::MpcMode::Collaborative),
        );
        let step = mpc.step(&s, &wind, 0.0);
        assert_eq!(step.status, crate::control::QpStatus::Solved);
    }
}
