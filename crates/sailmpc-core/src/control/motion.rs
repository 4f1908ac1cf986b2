//! The MPC's state and input vectors, with named indices. The prediction model keeps the six
//! states that the dynamics depend on (heading, heel, surge, sway, yaw and roll rates) and drops
//! the position: `derivatives` never reads it (the wind reaches it as an argument), and the cost
//! does not weigh it, so it would only add two integrators to every matrix.

use nalgebra::{SMatrix, SVector};

use crate::model::{Input, State};

/// Number of states the MPC predicts.
pub const NS: usize = 6;
/// Number of inputs (sail, rudder).
pub const NI: usize = 2;

/// Compass heading, rad.
pub const HEADING: usize = 0;
/// Heel (roll), rad.
pub const HEEL: usize = 1;
/// Surge, m/s.
pub const SURGE: usize = 2;
/// Sway, m/s.
pub const SWAY: usize = 3;
/// Yaw rate, rad/s.
pub const YAW_RATE: usize = 4;
/// Roll rate, rad/s.
pub const ROLL_RATE: usize = 5;

/// Sail (boom) angle, rad.
pub const SAIL: usize = 0;
/// Rudder angle, rad.
pub const RUDDER: usize = 1;

/// A motion state vector.
pub type Motion = SVector<f64, NS>;
/// An input vector `[sail, rudder]`.
pub type InputVector = SVector<f64, NI>;
/// A state-by-state matrix.
pub type StateMatrix = SMatrix<f64, NS, NS>;
/// A state-by-input matrix.
pub type InputMatrix = SMatrix<f64, NS, NI>;

/// The motion part of `state` (or of a state derivative).
pub fn motion(state: &State) -> Motion {
    Motion::new(
        state.heading,
        state.heel,
        state.surge,
        state.sway,
        state.yaw_rate,
        state.roll_rate,
    )
}

/// `state` with its motion replaced by `m` (the position is kept).
pub fn with_motion(state: &State, m: &Motion) -> State {
    State {
        heading: m[HEADING],
        heel: m[HEEL],
        surge: m[SURGE],
        sway: m[SWAY],
        yaw_rate: m[YAW_RATE],
        roll_rate: m[ROLL_RATE],
        ..*state
    }
}

/// `input` as a vector.
pub fn input_vector(input: &Input) -> InputVector {
    InputVector::new(input.sail, input.rudder)
}

/// The input of a vector.
pub fn input_of(v: &InputVector) -> Input {
    Input {
        sail: v[SAIL],
        rudder: v[RUDDER],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motion_round_trips_and_keeps_the_position() {
        let s = State {
            north: 3.0,
            east: -4.0,
            heading: 1.0,
            heel: 0.1,
            surge: 2.0,
            sway: -0.1,
            yaw_rate: 0.05,
            roll_rate: -0.02,
        };
        assert_eq!(with_motion(&s, &motion(&s)), s);
        assert_eq!(motion(&s)[HEEL], 0.1);
        assert_eq!(motion(&s)[YAW_RATE], 0.05);
        let u = Input::from_degrees(30.0, -5.0);
        assert_eq!(input_of(&input_vector(&u)), u);
    }
}
