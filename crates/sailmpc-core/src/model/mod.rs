//! The 4-DOF sailboat model (docs/model.md): state, inputs, forces, equations of motion and a
//! fixed-step integrator. Everything here is a pure function of its arguments (time included),
//! so the experiment runner, the emulator, the MPC and the benches share one model.
//!
//! Frames: north-east-down; heading `psi` compass (0 = north, clockwise); body x forward,
//! y starboard, z down; roll positive starboard-side down. SI units and radians throughout.

mod boat;
mod dynamics;
mod forces;
mod integrate;
mod lift_drag;
mod sail_trim;
pub mod servos;
mod speed_polar;
mod wind;

pub use boat::{Boat, BoatError, WindVane};
pub use dynamics::derivatives;
pub use forces::{forces, Forces, GenForce};
pub use integrate::{rk4_step, DEFAULT_STEP_S};
pub use lift_drag::LiftDrag;
pub use servos::{ServoMap, ServoOutput, Servos};
pub use speed_polar::{PolarCurve, PolarPoint, SpeedPolar};
pub use wind::{apparent_wind, true_wind, ApparentWind, TrueWind};

use std::f64::consts::{PI, TAU};

/// Number of state variables.
pub const NX: usize = 8;
/// Number of inputs.
pub const NU: usize = 2;

/// Boat state `[x, y, psi, phi, u, v, r, p]` (docs/model.md, conventions).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    /// North position, m.
    pub north: f64,
    /// East position, m.
    pub east: f64,
    /// Compass heading, rad, in [0, 2 pi).
    pub heading: f64,
    /// Roll (heel), rad, positive starboard side down.
    pub heel: f64,
    /// Surge velocity, m/s.
    pub surge: f64,
    /// Sway velocity, m/s, positive to starboard.
    pub sway: f64,
    /// Yaw rate, rad/s, positive clockwise.
    pub yaw_rate: f64,
    /// Roll rate, rad/s.
    pub roll_rate: f64,
}

impl State {
    /// The state as the MPC's vector.
    pub fn to_array(&self) -> [f64; NX] {
        [
            self.north,
            self.east,
            self.heading,
            self.heel,
            self.surge,
            self.sway,
            self.yaw_rate,
            self.roll_rate,
        ]
    }

    /// A state from the MPC's vector.
    pub fn from_array(a: [f64; NX]) -> Self {
        State {
            north: a[0],
            east: a[1],
            heading: a[2],
            heel: a[3],
            surge: a[4],
            sway: a[5],
            yaw_rate: a[6],
            roll_rate: a[7],
        }
    }

    /// Velocity over ground (north, east), m/s: the surge along the heading and the sway seen
    /// level (heel tilts it out of the horizontal, `v cos phi`), as the kinematics move the
    /// boat. The one place this is written: the equations of motion, the emulator's telemetry
    /// and the flight controller's all use it.
    pub fn ground_velocity(&self) -> (f64, f64) {
        let (sin_psi, cos_psi) = self.heading.sin_cos();
        let sway = self.sway * self.heel.cos();
        (
            self.surge * cos_psi - sway * sin_psi,
            self.surge * sin_psi + sway * cos_psi,
        )
    }

    /// True when every component is a finite number.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
}

/// Actuator inputs: boom angle magnitude (always to leeward) and rudder angle, rad.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Input {
    /// Sail (boom) angle from the centreline, rad, in [0, sail_max].
    pub sail: f64,
    /// Rudder angle, rad, positive trailing edge to starboard (bow turns to starboard).
    pub rudder: f64,
}

impl Input {
    /// Both angles given in degrees (for the edges: files, flags, tests).
    pub fn from_degrees(sail_deg: f64, rudder_deg: f64) -> Self {
        Input {
            sail: sail_deg.to_radians(),
            rudder: rudder_deg.to_radians(),
        }
    }

    /// The input clipped to the boat's mechanical limits (a NaN becomes the neutral value).
    pub fn clamped(&self, boat: &Boat) -> Self {
        let clip = |v: f64, lo: f64, hi: f64, neutral: f64| {
            if v.is_nan() {
                neutral
            } else {
                v.clamp(lo, hi)
            }
        };
        Input {
            sail: clip(self.sail, 0.0, boat.sail_max, boat.sail_max),
            rudder: clip(self.rudder, -boat.rudder_max, boat.rudder_max, 0.0),
        }
    }
}

impl Boat {
    /// The optimal-thrust sail angle `delta_s_opt(awa)`, rad.
    pub fn optimal_sail(&self, awa: f64) -> f64 {
        self.trim.optimal_sail(awa)
    }

    /// Sail drive (forward) and heeling (to leeward) coefficients at wind angle `gamma` = |awa|.
    pub fn sail_coefficients(&self, gamma: f64, sail: f64) -> (f64, f64) {
        sail_trim::drive_and_heel(&self.lift_drag, gamma, sail)
    }

    /// The sail's smooth lift/drag coefficients.
    pub fn lift_drag(&self) -> &LiftDrag {
        &self.lift_drag
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_pi(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI {
        w + TAU
    } else {
        w
    }
}

/// Wraps an angle to [0, 2 pi).
pub fn wrap_2pi(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w >= TAU {
        0.0
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrapping() {
        assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_pi(PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12);
        assert!((wrap_2pi(-0.1) - (TAU - 0.1)).abs() < 1e-12);
        assert_eq!(wrap_2pi(TAU), 0.0);
    }

    #[test]
    fn inputs_are_clamped_to_the_boats_limits() {
        let boat = Boat::fujin();
        let u = Input::from_degrees(120.0, -50.0).clamped(&boat);
        assert!((u.sail.to_degrees() - 90.0).abs() < 1e-9);
        assert!((u.rudder.to_degrees() + 35.0).abs() < 1e-9);
        let n = Input {
            sail: f64::NAN,
            rudder: f64::NAN,
        }
        .clamped(&boat);
        assert_eq!(n.rudder, 0.0);
        assert!((n.sail - boat.sail_max).abs() < 1e-12);
    }
}
