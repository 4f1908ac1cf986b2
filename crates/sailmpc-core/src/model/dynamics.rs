//! The equations of motion, `x_dot = f(x, u, wind)`: kinematics (paper eq. 1) and the
//! horizontal-body MMG dynamics with added mass (docs/model.md).

use super::boat::Boat;
use super::forces::forces;
use super::wind::TrueWind;
use super::{Input, State};

/// The state derivative at `state` with `input` in `wind` (one pure function for every user).
pub fn derivatives(boat: &Boat, state: &State, input: &Input, wind: &TrueWind) -> State {
    let f = forces(boat, state, input, wind).total();
    let i = &boat.inertia;
    let m = boat.hull.mass;
    let (u, v, r, p) = (state.surge, state.sway, state.yaw_rate, state.roll_rate);
    let (sin_phi, cos_phi) = state.heel.sin_cos();
    let ground = state.ground_velocity();
    let (s2, c2, sc) = (sin_phi * sin_phi, cos_phi * cos_phi, sin_phi * cos_phi);

    let m_surge = m + i.added_mass_x;
    let m_sway = m + i.added_mass_y * c2 + i.added_mass_z * s2;
    let i_roll = i.ixx + i.jxx;
    let i_pitch = i.iyy + i.jyy;
    let i_yaw = i.izz + i.jzz;
    let i_yaw_heeled = i_pitch * s2 + i_yaw * c2;

    State {
        north: ground.0,
        east: ground.1,
        heading: r * cos_phi,
        heel: p,
        surge: (f.x + m_sway * v * r) / m_surge,
        sway: (f.y - 2.0 * (i.added_mass_z - i.added_mass_y) * sc * v * p - m_surge * u * r)
            / m_sway,
        yaw_rate: (f.n - 2.0 * (i_pitch - i_yaw) * sc * r * p) / i_yaw_heeled,
        roll_rate: (f.k + (i_pitch - i_yaw) * sc * r * r) / i_roll,
    }
}
