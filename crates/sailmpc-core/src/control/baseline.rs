//! The controllers boat owners run today, after ArduPilot Rover's `sailboat.cpp`: the rudder
//! from a heading PID, the sail from the apparent wind angle (`|awa| - SAIL_ANGLE_IDEAL`,
//! clamped), eased further by a heel controller above SAIL_HEEL_MAX that only ever lets the
//! sail out. The heading PID is also the MPC's fallback for the rudder.

use crate::model::{apparent_wind, wrap_pi, Boat, Input, State, TrueWind};
use crate::params::{ParamDef, ParamStore};

use super::{Command, Controller};

/// SAIL_ANGLE_MIN: sail angle when sheeted in hardest.
pub const SAIL_ANGLE_MIN: ParamDef = ParamDef::real(
    "SAIL_ANGLE_MIN",
    0.0,
    0.0,
    90.0,
    "deg",
    "Sail angle when sheeted in hardest",
);
/// SAIL_ANGLE_MAX: sail angle when fully eased.
pub const SAIL_ANGLE_MAX: ParamDef = ParamDef::real(
    "SAIL_ANGLE_MAX",
    90.0,
    0.0,
    90.0,
    "deg",
    "Sail angle when fully eased",
);
/// SAIL_ANGLE_IDEAL: angle of attack the ArduPilot-style law trims the sail to.
pub const SAIL_ANGLE_IDEAL: ParamDef = ParamDef::real(
    "SAIL_ANGLE_IDEAL",
    25.0,
    0.0,
    90.0,
    "deg",
    "ArduPilot-style sail law: angle of attack to trim to",
);
/// SAIL_HEEL_MAX: the heel the controllers sail to at most (a soft limit).
pub const SAIL_HEEL_MAX: ParamDef = ParamDef::real(
    "SAIL_HEEL_MAX",
    15.0,
    0.0,
    90.0,
    "deg",
    "Heel limit: the ArduPilot-style law eases above it; the MPC roll reference and the polar cap at it",
);
/// HDG_KP: heading PID proportional gain.
pub const HDG_KP: ParamDef = ParamDef::real(
    "HDG_KP",
    1.0,
    0.0,
    20.0,
    "",
    "Heading PID: rudder per unit heading error, at HDG_SPEED_REF",
);
/// HDG_KI: heading PID integral gain.
pub const HDG_KI: ParamDef = ParamDef::real(
    "HDG_KI",
    0.1,
    0.0,
    10.0,
    "1/s",
    "Heading PID: integral gain (within 10 deg of the target)",
);
/// HDG_KD: heading PID yaw-rate gain.
pub const HDG_KD: ParamDef = ParamDef::real(
    "HDG_KD",
    1.5,
    0.0,
    20.0,
    "s",
    "Heading PID: rudder per unit yaw rate, at HDG_SPEED_REF",
);
/// HDG_IMAX: heading PID integral limit.
pub const HDG_IMAX: ParamDef = ParamDef::real(
    "HDG_IMAX",
    10.0,
    0.0,
    35.0,
    "deg",
    "Heading PID: largest rudder from the integral",
);
/// HDG_SPEED_REF: speed at which the heading gains apply as given.
pub const HDG_SPEED_REF: ParamDef = ParamDef::real(
    "HDG_SPEED_REF",
    2.0,
    0.1,
    20.0,
    "m/s",
    "Heading PID: speed at which the gains apply as given (scaled by (ref/speed)^2)",
);

/// The sailboat laws' parameters (ArduPilot Rover's names where it has them).
pub const SAILBOAT_PARAMS: &[ParamDef] = &[
    SAIL_ANGLE_MIN,
    SAIL_ANGLE_MAX,
    SAIL_ANGLE_IDEAL,
    SAIL_HEEL_MAX,
    HDG_KP,
    HDG_KI,
    HDG_KD,
    HDG_IMAX,
    HDG_SPEED_REF,
];

/// Heading-hold PID on the rudder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingPid {
    /// Rudder per unit heading error (rad/rad).
    pub kp: f64,
    /// Rudder per unit integrated heading error (rad/(rad s)).
    pub ki: f64,
    /// Rudder per unit yaw rate (rad/(rad/s)), opposing the turn.
    pub kd: f64,
    /// Largest magnitude the integral term may contribute, rad.
    pub i_max: f64,
    /// Speed at which the gains apply as given, m/s; the rudder's authority grows with the
    /// square of the speed, so the gains are scaled by (speed_ref / speed)^2.
    pub speed_ref: f64,
    integral: f64,
}

impl HeadingPid {
    /// A PID with these gains and integral limit, at rest.
    pub fn new(kp: f64, ki: f64, kd: f64, i_max: f64) -> Self {
        HeadingPid {
            kp,
            ki,
            kd,
            i_max,
            speed_ref: 2.0,
            integral: 0.0,
        }
    }

    /// Rudder angle (rad, unclamped) for this heading error, yaw rate and surge speed over a
    /// period `dt`.
    pub fn rudder(&mut self, heading_error: f64, yaw_rate: f64, speed: f64, dt: f64) -> f64 {
        // Without the scaling a 0.5 s loop that is well damped at 2 m/s flips the rudder from
        // side to side every period at 4 m/s (a sampled-data instability).
        let scale = (self.speed_ref / speed.max(0.5)).powi(2).clamp(0.1, 4.0);
        // Integrate only near the target: the integral is there for the steady weather helm,
        // not to wind up during a 90 degree turn.
        if heading_error.abs() < 10f64.to_radians() && self.ki > 0.0 {
            self.integral =
                (self.integral + self.ki * heading_error * dt).clamp(-self.i_max, self.i_max);
        }
        scale * (self.kp * heading_error - self.kd * yaw_rate) + self.integral
    }
}

impl HeadingPid {
    /// The PID set by the HDG_* parameters.
    pub fn from_params(params: &ParamStore) -> Self {
        let mut pid = HeadingPid::new(
            params.read(&HDG_KP),
            params.read(&HDG_KI),
            params.read(&HDG_KD),
            params.read_deg(&HDG_IMAX),
        );
        pid.speed_ref = params.read(&HDG_SPEED_REF);
        pid
    }
}

impl Default for HeadingPid {
    /// The HDG_* defaults: they hold Fujin's heading within a degree on a beam reach
    /// (tests/control.rs).
    fn default() -> Self {
        let d = |p: &ParamDef| p.default_value();
        HeadingPid::new(
            d(&HDG_KP),
            d(&HDG_KI),
            d(&HDG_KD),
            d(&HDG_IMAX).to_radians(),
        )
    }
}

/// Settings of the ArduPilot-style laws (ArduPilot Rover's parameter names and defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArduPilotConfig {
    /// SAIL_ANGLE_MIN: sail angle when sheeted in hardest, rad.
    pub sail_angle_min: f64,
    /// SAIL_ANGLE_MAX: sail angle when fully eased, rad.
    pub sail_angle_max: f64,
    /// SAIL_ANGLE_IDEAL: angle of attack the sail is trimmed to, rad.
    pub sail_angle_ideal: f64,
    /// SAIL_HEEL_MAX: heel above which the heel controller eases the sail, rad.
    pub sail_heel_max: f64,
    /// Heel controller gain: sail eased per unit heel excess (rad/rad).
    pub heel_kp: f64,
    /// Heel controller integral gain (rad/(rad s)).
    pub heel_ki: f64,
    /// The rudder's heading PID.
    pub heading: HeadingPid,
    /// RUD_MAX: rudder travel either side the controller may use, rad.
    pub rudder_max: f64,
    /// Control period, s.
    pub period_s: f64,
}

impl ArduPilotConfig {
    /// The settings in `params`.
    pub fn from_params(params: &ParamStore) -> Self {
        ArduPilotConfig {
            sail_angle_min: params.read_deg(&SAIL_ANGLE_MIN),
            sail_angle_max: params.read_deg(&SAIL_ANGLE_MAX),
            sail_angle_ideal: params.read_deg(&SAIL_ANGLE_IDEAL),
            sail_heel_max: params.read_deg(&SAIL_HEEL_MAX),
            heading: HeadingPid::from_params(params),
            rudder_max: params.read_deg(&super::RUD_MAX),
            period_s: params.read(&super::config::MPC_T),
            ..ArduPilotConfig::default()
        }
    }
}

impl Default for ArduPilotConfig {
    fn default() -> Self {
        let deg = |p: &ParamDef| p.default_value().to_radians();
        ArduPilotConfig {
            sail_angle_min: deg(&SAIL_ANGLE_MIN),
            sail_angle_max: deg(&SAIL_ANGLE_MAX),
            sail_angle_ideal: deg(&SAIL_ANGLE_IDEAL),
            sail_heel_max: deg(&SAIL_HEEL_MAX),
            heel_kp: 2.0,
            heel_ki: 0.5,
            heading: HeadingPid::default(),
            rudder_max: deg(&super::RUD_MAX),
            period_s: 0.5,
        }
    }
}

/// ArduPilot Rover's sailboat control, one instance per run.
#[derive(Debug, Clone)]
pub struct ArduPilotController {
    boat: Boat,
    config: ArduPilotConfig,
    heading: HeadingPid,
    heel_integral: f64,
}

impl ArduPilotController {
    /// A controller at rest.
    pub fn new(boat: Boat, config: ArduPilotConfig) -> Self {
        ArduPilotController {
            boat,
            heading: config.heading,
            config,
            heel_integral: 0.0,
        }
    }

    /// Sail angle from the apparent wind angle and the heel (rad).
    pub fn sail(&mut self, awa: f64, heel: f64, dt: f64) -> f64 {
        let c = &self.config;
        let trim = (awa.abs() - c.sail_angle_ideal).clamp(c.sail_angle_min, c.sail_angle_max);
        let excess = heel.abs() - c.sail_heel_max;
        // Only ever lets the sail out; the integral bleeds away once the heel is back in limits.
        self.heel_integral =
            (self.heel_integral + c.heel_ki * excess * dt).clamp(0.0, c.sail_angle_max);
        let ease = (c.heel_kp * excess.max(0.0) + self.heel_integral).max(0.0);
        (trim + ease).clamp(c.sail_angle_min, c.sail_angle_max)
    }
}

impl Controller for ArduPilotController {
    fn command(&mut self, _t: f64, state: &State, wind: &TrueWind, heading_ref: f64) -> Command {
        let aw = apparent_wind(state, wind);
        let dt = self.config.period_s;
        let error = wrap_pi(heading_ref - state.heading);
        let max = self.config.rudder_max;
        let rudder = self
            .heading
            .rudder(error, state.yaw_rate, state.surge, dt)
            .clamp(-max, max);
        let sail = self.sail(aw.angle, state.heel, dt);
        Command {
            input: Input { sail, rudder }.clamped(&self.boat),
            fallback: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sail_follows_the_wind_angle_and_only_eases_for_heel() {
        let mut c = ArduPilotController::new(Boat::fujin(), ArduPilotConfig::default());
        let s = c.sail(90f64.to_radians(), 0.0, 0.5);
        assert!((s.to_degrees() - 65.0).abs() < 1e-9);
        // Close-hauled: |awa| 20 < ideal 25 -> clamped at SAIL_ANGLE_MIN.
        assert_eq!(c.sail(-20f64.to_radians(), 0.0, 0.5), 0.0);
        // Heeling 25 deg (10 over the limit): eased out by more than the bare law.
        let eased = c.sail(60f64.to_radians(), -25f64.to_radians(), 0.5);
        assert!(eased.to_degrees() > 35.0 + 10.0, "{}", eased.to_degrees());
        // Upright again: the ease bleeds away, never sheets in beyond the bare law.
        let mut last = eased;
        for _ in 0..200 {
            let s = c.sail(60f64.to_radians(), 0.0, 0.5);
            assert!(s <= last + 1e-12 && s >= 35f64.to_radians() - 1e-12);
            last = s;
        }
        assert!((last.to_degrees() - 35.0).abs() < 1e-6);
    }

    #[test]
    fn pid_turns_toward_the_target() {
        let mut pid = HeadingPid::default();
        assert!(pid.rudder(0.3, 0.0, 2.0, 0.5) > 0.0);
        assert!(pid.rudder(-0.3, 0.0, 2.0, 0.5) < 0.0);
        assert!(pid.rudder(0.0, 0.2, 2.0, 0.5) < 0.0, "yaw rate damps");
        let slow = HeadingPid::default().rudder(0.5, 0.0, 2.0, 0.5);
        let fast = HeadingPid::default().rudder(0.5, 0.0, 4.0, 0.5);
        assert!(
            (slow / fast - 4.0).abs() < 0.5,
            "gains fall with the square of the speed"
        );
    }
}
