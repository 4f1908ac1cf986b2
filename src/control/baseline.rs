//! The controllers boat owners run today, after ArduPilot Rover's `sailboat.cpp`: the rudder
//! from a heading PID, the sail from the apparent wind angle (`|awa| - SAIL_ANGLE_IDEAL`,
//! clamped), eased further by a heel controller above SAIL_HEEL_MAX that only ever lets the
//! sail out. The heading PID is also the MPC's fallback for the rudder.

use crate::model::{apparent_wind, wrap_pi, Boat, Input, State, TrueWind};

use super::{Command, Controller};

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

impl Default for HeadingPid {
    /// Gains that hold Fujin's heading within a degree on a beam reach (tests/control.rs).
    fn default() -> Self {
        HeadingPid::new(1.0, 0.1, 1.5, 10f64.to_radians())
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
    /// Control period, s.
    pub period_s: f64,
}

impl Default for ArduPilotConfig {
    fn default() -> Self {
        ArduPilotConfig {
            sail_angle_min: 0.0,
            sail_angle_max: 90f64.to_radians(),
            sail_angle_ideal: 25f64.to_radians(),
            sail_heel_max: 15f64.to_radians(),
            heel_kp: 2.0,
            heel_ki: 0.5,
            heading: HeadingPid::default(),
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
        let rudder = self.heading.rudder(error, state.yaw_rate, state.surge, dt);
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
