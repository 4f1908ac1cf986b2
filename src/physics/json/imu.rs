//! What ArduPilot's sensors see of the boat, from the model's kinematics (docs/model.md): the
//! gyro's body rates, the accelerometer's specific force and the masthead wind vane's apparent
//! wind. Pure functions of the state.
//!
//! The attitude ArduPilot is told is (roll = heel, pitch = 0, yaw = heading), Euler angles
//! Z-Y-X, body x forward, y starboard, z down. With the model's heading rate
//! `psi_dot = r cos(phi)` and no pitch, the body rates consistent with it are
//! `p = phi_dot`, `q = psi_dot sin(phi)`, `r_body = psi_dot cos(phi)`: the yaw rate split
//! into the body's q and r by the heel.

use crate::model::{derivatives, ApparentWind, Boat, Input, State, TrueWind, WindVane};

/// A vector in the body frame (x forward, y starboard, z down) or in north-east-down.
pub type Vec3 = [f64; 3];

/// The model's heading rate, rad/s (the kinematics' `r cos(phi)`).
pub fn heading_rate(state: &State) -> f64 {
    state.yaw_rate * state.heel.cos()
}

/// Body rates (p, q, r), rad/s, consistent with the attitude (heel, 0, heading).
pub fn body_rates(state: &State) -> Vec3 {
    let psi_dot = heading_rate(state);
    let (s, c) = state.heel.sin_cos();
    [state.roll_rate, psi_dot * s, psi_dot * c]
}

/// `v` (north-east-down) in the body frame of a boat heeled `heel` on `heading` (no pitch).
pub fn to_body(v: Vec3, heading: f64, heel: f64) -> Vec3 {
    let (sp, cp) = heading.sin_cos();
    // The heading frame: x along the heading, y to starboard of it, z down.
    let (x, y, z) = (v[0] * cp + v[1] * sp, -v[0] * sp + v[1] * cp, v[2]);
    let (s, c) = heel.sin_cos();
    [x, c * y + s * z, -s * y + c * z]
}

/// The CG's acceleration over the ground (north, east), m/s^2: the time derivative of the
/// model's ground velocity `(u cos psi - v cos phi sin psi, u sin psi + v cos phi cos psi)` with
/// the model's own derivatives at `state`.
pub fn ground_acceleration(boat: &Boat, state: &State, input: &Input, wind: &TrueWind) -> [f64; 2] {
    let d = derivatives(boat, state, input, wind);
    let (sp, cp) = state.heading.sin_cos();
    let (sf, cf) = state.heel.sin_cos();
    let (u, v) = (state.surge, state.sway);
    // The sway seen level, v cos(phi), and its rate.
    let v_level = v * cf;
    let v_level_dot = d.sway * cf - v * sf * d.heel;
    let psi_dot = d.heading;
    [
        d.surge * cp - u * sp * psi_dot - v_level_dot * sp - v_level * cp * psi_dot,
        d.surge * sp + u * cp * psi_dot + v_level_dot * cp - v_level * sp * psi_dot,
    ]
}

/// The accelerometer's reading (specific force) in the body frame, m/s^2: the CG's
/// acceleration `accel_ne` (the boat stays on the water: no vertical acceleration) minus
/// gravity, rotated into the body frame. Level at rest: (0, 0, -g).
pub fn specific_force(state: &State, accel_ne: [f64; 2], gravity: f64) -> Vec3 {
    to_body(
        [accel_ne[0], accel_ne[1], -gravity],
        state.heading,
        state.heel,
    )
}

/// The apparent wind at the masthead vane: the true wind (the same at every height in this
/// model) minus the vane's own velocity (the CG's over the ground plus the rotation's, with the
/// roll rate's lever arm up the mast), seen in the vane's plane, the heeled boat's body x-y
/// plane. Angle from the bow, positive from starboard, in (-pi, pi].
pub fn masthead_wind(state: &State, vane: &WindVane, wind: &TrueWind) -> ApparentWind {
    let (vn, ve) = state.ground_velocity();
    let (psi, phi) = (state.heading, state.heel);
    let cg = to_body([vn, ve, 0.0], psi, phi);
    let (wn, we) = wind.velocity_ned();
    let air = to_body([wn, we, 0.0], psi, phi);
    let [p, q, r] = body_rates(state);
    // omega x (x, 0, -h)
    let (x, h) = (vane.x, vane.height);
    let spin = [-q * h, r * x + p * h, -q * x];
    let ax = air[0] - cg[0] - spin[0];
    let ay = air[1] - cg[1] - spin[1];
    let speed = ax.hypot(ay);
    let angle = if speed > 0.0 { (-ay).atan2(-ax) } else { 0.0 };
    ApparentWind { speed, angle }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{apparent_wind, rk4_step, wrap_pi};
    use std::f64::consts::FRAC_PI_2;

    const G: f64 = 9.81;

    #[test]
    fn at_rest_the_accelerometer_reads_gravity_level_and_heeled() {
        let level = State {
            heading: 1.0,
            ..Default::default()
        };
        let f = specific_force(&level, [0.0, 0.0], G);
        assert!(f[0].abs() < 1e-12 && f[1].abs() < 1e-12 && (f[2] + G).abs() < 1e-12);
        // Heeled 20 deg to starboard at rest: gravity's components in the heeled body frame,
        // the same as ArduPilot's own dcm^T (0, 0, -g).
        let phi = 20f64.to_radians();
        let heeled = State {
            heading: 4.0,
            heel: phi,
            ..Default::default()
        };
        let f = specific_force(&heeled, [0.0, 0.0], G);
        assert!(f[0].abs() < 1e-12, "{f:?}");
        assert!((f[1] + G * phi.sin()).abs() < 1e-12, "{f:?}");
        assert!((f[2] + G * phi.cos()).abs() < 1e-12, "{f:?}");
        assert!(((f[0].powi(2) + f[1].powi(2) + f[2].powi(2)).sqrt() - G).abs() < 1e-12);
    }

    #[test]
    fn an_acceleration_along_the_heading_reads_forward() {
        let s = State {
            heading: 2.5,
            ..Default::default()
        };
        let a = 0.4;
        let f = specific_force(&s, [a * 2.5f64.cos(), a * 2.5f64.sin()], G);
        assert!((f[0] - a).abs() < 1e-12 && f[1].abs() < 1e-12 && (f[2] + G).abs() < 1e-12);
    }

    /// A boat sailing and heeling: the reported body rates, integrated through the Euler
    /// kinematics, give the attitude change the model makes (until it turns near the wind,
    /// where the boom's flip is a discontinuity the trapezoid cannot follow).
    #[test]
    fn body_rates_are_consistent_with_the_attitude_change() {
        let boat = Boat::fujin();
        let wind = TrueWind::from_degrees(8.0, 180.0);
        let input = crate::model::Input::from_degrees(25.0, 8.0);
        let mut s = State {
            heading: FRAC_PI_2,
            surge: 3.0,
            heel: 0.2,
            ..Default::default()
        };
        let dt = 0.005;
        let mut worst = 0f64;
        for _ in 0..4000 {
            if wrap_pi(s.heading - wind.from).abs() < 45f64.to_radians() {
                break;
            }
            let next = rk4_step(&boat, &s, &input, &wind, dt);
            // Euler rates from the body rates at the step's middle (trapezoid), pitch 0:
            // phi_dot = p, psi_dot = (q sin phi + r cos phi).
            let euler = |st: &State| {
                let [p, q, r] = body_rates(st);
                let (sf, cf) = st.heel.sin_cos();
                (p, q * sf + r * cf, q * cf - r * sf)
            };
            let (a, b) = (euler(&s), euler(&next));
            let d_heel = 0.5 * (a.0 + b.0) * dt;
            let d_heading = 0.5 * (a.1 + b.1) * dt;
            let theta_dot = 0.5 * (a.2 + b.2);
            worst = worst
                .max((d_heel - (next.heel - s.heel)).abs() / dt)
                .max((d_heading - wrap_pi(next.heading - s.heading)).abs() / dt)
                .max(theta_dot.abs());
            s = next;
        }
        assert!(s.yaw_rate.abs() > 0.01 && s.heel.abs() > 0.05, "{s:?}");
        assert!(
            wrap_pi(s.heading - FRAC_PI_2).abs() > 0.5,
            "it turned: {s:?}"
        );
        assert!(worst < 1e-4, "rate mismatch {worst} rad/s");
    }

    #[test]
    fn the_ground_acceleration_is_the_velocitys_rate() {
        let boat = Boat::fujin();
        let wind = TrueWind::from_degrees(6.0, 150.0);
        let input = crate::model::Input::from_degrees(30.0, -12.0);
        let mut s = State {
            heading: 1.0,
            surge: 2.5,
            sway: -0.2,
            heel: 0.15,
            yaw_rate: 0.05,
            roll_rate: 0.02,
            ..Default::default()
        };
        let dt = 1e-4;
        for _ in 0..50 {
            let a = ground_acceleration(&boat, &s, &input, &wind);
            let next = rk4_step(&boat, &s, &input, &wind, dt);
            let before = s.ground_velocity();
            let after = next.ground_velocity();
            let fd = [(after.0 - before.0) / dt, (after.1 - before.1) / dt];
            let an = ground_acceleration(&boat, &next, &input, &wind);
            for k in 0..2 {
                let mid = 0.5 * (a[k] + an[k]);
                assert!((mid - fd[k]).abs() < 1e-5, "{k}: {mid} against {}", fd[k]);
            }
            // Far from the stops: a turn with real acceleration.
            assert!(a[0].abs() + a[1].abs() > 1e-3);
            s = rk4_step(&boat, &s, &input, &wind, 0.1);
        }
    }

    #[test]
    fn upright_and_steady_the_vane_sees_the_models_apparent_wind() {
        let vane = WindVane {
            height: 12.0,
            x: 0.7,
        };
        let s = State {
            heading: 0.7,
            surge: 2.6,
            sway: -0.3,
            ..Default::default()
        };
        for (speed, from) in [(3.0, 180.0), (8.0, 10.0), (0.5, 275.0)] {
            let w = TrueWind::from_degrees(speed, from);
            let (a, b) = (masthead_wind(&s, &vane, &w), apparent_wind(&s, &w));
            assert!((a.speed - b.speed).abs() < 1e-12, "{a:?} {b:?}");
            assert!(wrap_pi(a.angle - b.angle).abs() < 1e-12, "{a:?} {b:?}");
        }
    }

    #[test]
    fn rolling_to_starboard_swings_the_masthead_into_the_wind_from_port() {
        // At rest in still air, rolling to starboard at 0.1 rad/s: the masthead 12 m up moves
        // to starboard at 1.2 m/s, so the vane sees 1.2 m/s from starboard (+90 deg).
        let vane = WindVane {
            height: 12.0,
            x: 0.0,
        };
        let s = State {
            roll_rate: 0.1,
            ..Default::default()
        };
        let aw = masthead_wind(&s, &vane, &TrueWind::default());
        assert!((aw.speed - 1.2).abs() < 1e-12, "{aw:?}");
        assert!((aw.angle - FRAC_PI_2).abs() < 1e-12, "{aw:?}");
    }

    #[test]
    fn heeled_the_vane_sees_a_beam_wind_shortened_by_the_heel() {
        // A beam wind from starboard on a boat heeled 30 deg: in the vane's heeled plane the
        // cross-wind is 5 cos 30 deg; at rest, still from starboard.
        let vane = WindVane {
            height: 12.0,
            x: 0.0,
        };
        let s = State {
            heel: 30f64.to_radians(),
            ..Default::default()
        };
        let aw = masthead_wind(&s, &vane, &TrueWind::from_degrees(5.0, 90.0));
        assert!(
            (aw.speed - 5.0 * 30f64.to_radians().cos()).abs() < 1e-12,
            "{aw:?}"
        );
        assert!((aw.angle - FRAC_PI_2).abs() < 1e-12, "{aw:?}");
    }
}
