//! Servo outputs as ArduPilot's sailboat SITL wires them: SERVO1 is the rudder (1000..2000 us
//! = -35..+35 deg around a 1500 us trim; above trim turns the bow to starboard) and SERVO4
//! the mainsail (1000..2000 us = boom 0..90 deg). PWM lives only here and at the MAVLink edge;
//! the rest of the emulator sees radians.

/// A linear PWM <-> angle mapping, piecewise around a trim pulse.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoMap {
    /// Shortest accepted pulse, us.
    pub pwm_min: u16,
    /// Pulse at which the output is at `angle_trim`, us.
    pub pwm_trim: u16,
    /// Longest accepted pulse, us.
    pub pwm_max: u16,
    /// Angle at `pwm_min`, rad.
    pub angle_min: f64,
    /// Angle at `pwm_trim`, rad.
    pub angle_trim: f64,
    /// Angle at `pwm_max`, rad.
    pub angle_max: f64,
}

/// SERVO1 channel number (rudder).
pub const RUDDER_CHANNEL: u8 = 1;
/// SERVO4 channel number (mainsail).
pub const SAIL_CHANNEL: u8 = 4;

impl ServoMap {
    /// The rudder on SERVO1: 1000..1500..2000 us = -35..0..+35 deg.
    pub fn rudder() -> Self {
        let max = 35f64.to_radians();
        ServoMap {
            pwm_min: 1000,
            pwm_trim: 1500,
            pwm_max: 2000,
            angle_min: -max,
            angle_trim: 0.0,
            angle_max: max,
        }
    }

    /// The mainsail on SERVO4: 1000..2000 us = 0..90 deg of boom.
    pub fn mainsail() -> Self {
        ServoMap {
            pwm_min: 1000,
            pwm_trim: 1500,
            pwm_max: 2000,
            angle_min: 0.0,
            angle_trim: 45f64.to_radians(),
            angle_max: 90f64.to_radians(),
        }
    }

    /// Whether `pwm` lies within the servo's travel.
    pub fn accepts(&self, pwm: f64) -> bool {
        pwm.is_finite() && pwm >= self.pwm_min as f64 && pwm <= self.pwm_max as f64
    }

    /// The angle a pulse commands (clamped to the travel), rad.
    pub fn angle(&self, pwm: f64) -> f64 {
        let pwm = pwm.clamp(self.pwm_min as f64, self.pwm_max as f64);
        let trim = self.pwm_trim as f64;
        if pwm >= trim {
            let span = self.pwm_max as f64 - trim;
            self.angle_trim + (pwm - trim) / span * (self.angle_max - self.angle_trim)
        } else {
            let span = trim - self.pwm_min as f64;
            self.angle_trim + (pwm - trim) / span * (self.angle_trim - self.angle_min)
        }
    }

    /// The pulse that commands `angle` (clamped to the travel), us, rounded.
    pub fn pwm(&self, angle: f64) -> u16 {
        let (lo, hi) = (
            self.angle_min.min(self.angle_max),
            self.angle_min.max(self.angle_max),
        );
        let a = if angle.is_nan() {
            self.angle_trim
        } else {
            angle.clamp(lo, hi)
        };
        let trim = self.pwm_trim as f64;
        let pwm = if a >= self.angle_trim {
            let span = self.angle_max - self.angle_trim;
            trim + (a - self.angle_trim) / span * (self.pwm_max as f64 - trim)
        } else {
            let span = self.angle_trim - self.angle_min;
            trim + (a - self.angle_trim) / span * (trim - self.pwm_min as f64)
        };
        // Within pwm_min..pwm_max by construction, so the cast is exact after rounding.
        pwm.round() as u16
    }
}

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
    fn rudder_maps_around_its_trim() {
        let r = ServoMap::rudder();
        assert!((deg(r.angle(1000.0)) + 35.0).abs() < 1e-9);
        assert!(deg(r.angle(1500.0)).abs() < 1e-9);
        assert!((deg(r.angle(2000.0)) - 35.0).abs() < 1e-9);
        assert!((deg(r.angle(1750.0)) - 17.5).abs() < 1e-9);
        assert_eq!(r.pwm(0.0), 1500);
        assert_eq!(r.pwm(35f64.to_radians()), 2000);
        assert_eq!(r.pwm(-17.5f64.to_radians()), 1250);
        assert_eq!(r.pwm(1.0), 2000, "beyond the travel is clamped");
    }

    #[test]
    fn mainsail_maps_linearly() {
        let s = ServoMap::mainsail();
        assert!(deg(s.angle(1000.0)).abs() < 1e-9);
        assert!((deg(s.angle(1500.0)) - 45.0).abs() < 1e-9);
        assert!((deg(s.angle(2000.0)) - 90.0).abs() < 1e-9);
        assert!((deg(s.angle(1100.0)) - 9.0).abs() < 1e-9);
        for pwm in [1000u16, 1234, 1500, 1999, 2000] {
            assert_eq!(s.pwm(s.angle(pwm as f64)), pwm);
        }
        assert!(s.accepts(1000.0) && s.accepts(2000.0));
        assert!(!s.accepts(999.0) && !s.accepts(2001.0) && !s.accepts(f64::NAN));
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
