//! Jacobians of the model, `A_J = df/dx` and `B_J = df/du`, by central finite differences of
//! the very `derivatives` function the simulator integrates (so the MPC predicts with the same
//! physics), over the MPC's six motion states. The sail polar is C1 (PCHIP), so the
//! differences are well defined everywhere except at a gybe, where the boom flips: there the
//! smooth side's one-sided difference is taken.

use crate::model::{derivatives, Boat, Input, State, TrueWind};

use super::motion::{
    input_of, input_vector, motion, with_motion, InputMatrix, InputVector, Motion, StateMatrix, NS,
    RUDDER, SAIL,
};

/// The model linearised at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jacobians {
    /// f(x0, u0), the motion part.
    pub f0: Motion,
    /// df/dx.
    pub a: StateMatrix,
    /// df/du.
    pub b: InputMatrix,
}

/// Perturbation sizes: about sqrt(machine epsilon) times each state's typical scale.
const STATE_STEP: [f64; NS] = [1e-6, 1e-6, 1e-6, 1e-6, 1e-7, 1e-7];
const INPUT_STEP: f64 = 1e-6;

/// Linearises `f` at `state`, `input` in `wind`.
pub fn jacobians(boat: &Boat, state: &State, input: &Input, wind: &TrueWind) -> Jacobians {
    let f = |x: &Motion, u: &InputVector| {
        motion(&derivatives(
            boat,
            &with_motion(state, x),
            &input_of(u),
            wind,
        ))
    };
    let (x0, u0) = (motion(state), input_vector(input));
    let f0 = f(&x0, &u0);
    let mut a = StateMatrix::zeros();
    for (j, h) in STATE_STEP.into_iter().enumerate() {
        let step = Motion::ith(j, h);
        let column = difference(&f0, &f(&(x0 + step), &u0), &f(&(x0 - step), &u0), h);
        a.set_column(j, &column);
    }
    // Keep both sides inside the bounds, where clamping would flatten the difference.
    let lower = InputVector::new(0.0, -boat.rudder_max);
    let upper = InputVector::new(boat.sail_max, boat.rudder_max);
    let mut b = InputMatrix::zeros();
    for j in [SAIL, RUDDER] {
        let up = (u0 + InputVector::ith(j, INPUT_STEP)).inf(&upper);
        let down = (u0 - InputVector::ith(j, INPUT_STEP)).sup(&lower);
        b.set_column(j, &((f(&x0, &up) - f(&x0, &down)) / (up[j] - down[j])));
    }
    Jacobians { f0, a, b }
}

/// How much larger one one-sided difference must be than the other to count as a jump.
const JUMP_RATIO: f64 = 10.0;

/// The derivative along one variable from f at x0, x0 + h and x0 - h: the central difference,
/// unless the two sides disagree by more than JUMP_RATIO. Then a discontinuity lies within h
/// (the boom flipping side with the apparent wind dead astern), and the smooth side's one-sided
/// difference is the derivative of the branch the boat is on.
fn difference(f0: &Motion, fp: &Motion, fm: &Motion, h: f64) -> Motion {
    let forward = (fp - f0) / h;
    let backward = (f0 - fm) / h;
    let (nf, nb) = (forward.norm(), backward.norm());
    if nf > JUMP_RATIO * nb + 1e-9 {
        backward
    } else if nb > JUMP_RATIO * nf + 1e-9 {
        forward
    } else {
        (fp - fm) / (2.0 * h)
    }
}

#[cfg(test)]
mod tests {
    use super::super::motion::{HEADING, RUDDER, YAW_RATE};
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
        let dx = Motion::new(0.0, 0.002, 0.001, 0.004, 0.001, 0.0004);
        let du = InputVector::new(0.002, 0.002);
        let moved = with_motion(&s, &(motion(&s) + dx));
        let exact = motion(&derivatives(
            &boat,
            &moved,
            &input_of(&(input_vector(&u) + du)),
            &wind,
        ));
        let linear = j.f0 + j.a * dx + j.b * du;
        for (i, (lin, ex)) in linear.iter().zip(exact.iter()).enumerate() {
            let scale = ex.abs().max(j.f0[i].abs()).max(1e-3);
            assert!(
                (lin - ex).abs() < 0.05 * scale,
                "row {i}: linear {lin} vs exact {ex}"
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
            j.b[(YAW_RATE, RUDDER)] > 0.0,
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
        assert!(j.a.column(HEADING).amax() < 10.0, "{}", j.a.column(HEADING));
        let mut mpc = crate::control::Mpc::new(
            boat,
            crate::control::MpcConfig::paper(crate::control::MpcMode::Collaborative),
        );
        let step = mpc.step(&s, &wind, 0.0);
        assert_eq!(step.status, crate::control::QpStatus::Solved);
    }
}
