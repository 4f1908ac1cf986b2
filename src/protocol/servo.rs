//! Servos as the physics moves them: the pulse <-> angle map is the boat file's
//! ([`crate::model::servos`], the stock sailboat's SERVO1 rudder and SERVO4 mainsail by
//! default), and [`Servo`] follows its commanded angle at a limited slew rate. PWM lives only
//! here and at the edges (MAVLink, ArduPilot's JSON packet); the rest sees radians.

pub use crate::model::servos::{
    ServoMap, DEFAULT_RUDDER_OUTPUT as RUDDER_CHANNEL, DEFAULT_SAIL_OUTPUT as SAIL_CHANNEL,
};

/// One servo: a commanded angle and the actual one, which follows at a limited slew rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Servo {
    /// The PWM mapping.
    pub map: ServoMap,
    /// Commanded angle, rad.
    pub target: f64,
    /// Actual angle, rad.
    pub position: f64,
    /// Largest speed, rad/s; 0 means the servo jumps to its target at once.
    pub slew: f64,
}

impl Servo {
    /// A servo at rest at `angle`.
    pub fn new(map: ServoMap, angle: f64) -> Self {
        Servo {
            map,
            target: angle,
            position: angle,
            slew: 0.0,
        }
    }

    /// Commands a pulse (clamped to the travel).
    pub fn command_pwm(&mut self, pwm: f64) {
        self.target = self.map.angle(pwm);
    }

    /// Moves the actual angle toward the target for `dt` seconds.
    pub fn step(&mut self, dt: f64) {
        let gap = self.target - self.position;
        let reach = self.slew * dt;
        self.position = if self.slew <= 0.0 || gap.abs() <= reach {
            self.target
        } else {
            self.position + reach.copysign(gap)
        };
    }

    /// The pulse the servo is at now, us (what SERVO_OUTPUT_RAW reports).
    pub fn pwm(&self) -> u16 {
        self.map.pwm(self.position)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deg(a: f64) -> f64 {
        a.to_degrees()
    }

    #[test]
    fn slew_limits_the_speed_and_zero_is_instant() {
        let mut s = Servo::new(ServoMap::rudder(), 0.0);
        s.slew = 10f64.to_radians();
        s.command_pwm(2000.0);
        s.step(1.0);
        assert!((deg(s.position) - 10.0).abs() < 1e-9);
        s.step(2.0);
        assert!((deg(s.position) - 30.0).abs() < 1e-9);
        s.step(2.0);
        assert!((deg(s.position) - 35.0).abs() < 1e-9, "stops at the target");
        s.command_pwm(1000.0);
        s.step(0.5);
        assert!((deg(s.position) - 30.0).abs() < 1e-9, "and slews back");
        s.slew = 0.0;
        s.step(0.001);
        assert!((deg(s.position) + 35.0).abs() < 1e-9);
        assert_eq!(s.pwm(), 1000);
    }
}
