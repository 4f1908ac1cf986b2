//! How a boat's two servos are wired to the flight controller: which output (SERVOn, 1-based)
//! drives the rudder and which the mainsail, and the pulse <-> angle map of each, read from the
//! boat file's optional `[servos]` section. Absent keys take the stock ArduPilot sailboat's
//! wiring: SERVO1 rudder 1000..1500..2000 us = -35..0..+35 deg (above trim turns the bow to
//! starboard), SERVO4 mainsail 1000..2000 us = boom 0..90 deg.
//!
//! Every physics face (the MAVLink emulator and ArduPilot's JSON backend) maps pulses to angles
//! through [`ServoMap`], so a boat file's map is the one both obey. A reversed servo is
//! ArduPilot's business (SERVOn_REVERSED): here pulses and angles both increase together.

use serde::Deserialize;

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

/// The stock rudder output, SERVO1 (ArduPilot's sailboat: SERVO1_FUNCTION 26).
pub const DEFAULT_RUDDER_OUTPUT: u8 = 1;
/// The stock mainsail output, SERVO4 (ArduPilot's sailboat: SERVO4_FUNCTION 89).
pub const DEFAULT_SAIL_OUTPUT: u8 = 4;
/// Outputs a boat file may name: the 16 of ArduPilot's SITL servo packet.
pub const MAX_OUTPUT: u8 = 16;

impl ServoMap {
    /// The map with pulses (min, trim, max) in us at angles (min, trim, max) in rad.
    pub fn new(
        [pwm_min, pwm_trim, pwm_max]: [u16; 3],
        [angle_min, angle_trim, angle_max]: [f64; 3],
    ) -> Self {
        ServoMap {
            pwm_min,
            pwm_trim,
            pwm_max,
            angle_min,
            angle_trim,
            angle_max,
        }
    }

    /// The same with the angles in degrees.
    pub fn from_degrees(pwm: [u16; 3], angles_deg: [f64; 3]) -> Self {
        Self::new(pwm, angles_deg.map(f64::to_radians))
    }

    /// The stock rudder: 1000..1500..2000 us = -35..0..+35 deg.
    pub fn rudder() -> Self {
        Self::from_degrees([1000, 1500, 2000], [-35.0, 0.0, 35.0])
    }

    /// The stock mainsail: 1000..2000 us = 0..90 deg of boom (trim halfway, so linear).
    pub fn mainsail() -> Self {
        Self::from_degrees([1000, 1500, 2000], [0.0, 45.0, 90.0])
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
        // A map built by hand may have its ends either way round; clamp never panics here.
        let (lo, hi) = (
            self.angle_min.min(self.angle_max),
            self.angle_min.max(self.angle_max),
        );
        let a = if angle.is_nan() {
            self.angle_trim
        } else {
            angle.max(lo).min(hi)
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

/// One servo of the boat: the output driving it and its map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoOutput {
    /// ArduPilot output number, SERVOn, 1-based.
    pub output: u8,
    /// Pulse <-> angle.
    pub map: ServoMap,
}

impl ServoOutput {
    /// This servo's pulse in a packet of outputs (`pwm[0]` is SERVO1); `None` when the packet
    /// is too short or the pulse is 0 (no pulse on that output).
    pub fn pulse(&self, pwm: &[u16]) -> Option<u16> {
        let i = usize::from(self.output).checked_sub(1)?;
        pwm.get(i).copied().filter(|&p| p > 0)
    }
}

/// The boat's rudder and mainsail servos.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Servos {
    /// The rudder (angle positive = trailing edge to starboard).
    pub rudder: ServoOutput,
    /// The mainsail (the boom angle's magnitude).
    pub sail: ServoOutput,
}

impl Default for Servos {
    /// The stock ArduPilot sailboat's wiring and travel.
    fn default() -> Self {
        Servos {
            rudder: ServoOutput {
                output: DEFAULT_RUDDER_OUTPUT,
                map: ServoMap::rudder(),
            },
            sail: ServoOutput {
                output: DEFAULT_SAIL_OUTPUT,
                map: ServoMap::mainsail(),
            },
        }
    }
}

/// The `[servos]` section as written: every key optional.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ServosFile {
    #[serde(default)]
    rudder: ServoFile,
    #[serde(default)]
    sail: ServoFile,
}

/// One servo's keys as written (`[servos.rudder]`, `[servos.sail]`).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct ServoFile {
    output: Option<i64>,
    pwm_min: Option<i64>,
    pwm_trim: Option<i64>,
    pwm_max: Option<i64>,
    angle_min_deg: Option<f64>,
    angle_trim_deg: Option<f64>,
    angle_max_deg: Option<f64>,
}

/// A refused key: (dotted name, value as written, what it must be).
pub(crate) type Violation = (String, String, String);

/// Pulses a boat file may give, us (ArduPilot's SERVOn_MIN/TRIM/MAX lie within).
const PWM_RANGE: std::ops::RangeInclusive<i64> = 500..=2500;

impl ServosFile {
    /// The checked servos, defaults for absent keys; the error names the key.
    pub(crate) fn servos(&self) -> Result<Servos, Violation> {
        let d = Servos::default();
        let rudder = self.rudder.servo("servos.rudder", &d.rudder)?;
        let sail = self.sail.servo("servos.sail", &d.sail)?;
        if rudder.output == sail.output {
            return Err((
                "servos.sail.output".into(),
                sail.output.to_string(),
                "must differ from servos.rudder.output".into(),
            ));
        }
        Ok(Servos { rudder, sail })
    }
}

impl ServoFile {
    fn servo(&self, section: &str, default: &ServoOutput) -> Result<ServoOutput, Violation> {
        let key = |name: &str| format!("{section}.{name}");
        let bad = |name: &str, value: String, reason: &str| Err((key(name), value, reason.into()));
        let output = self.output.unwrap_or(i64::from(default.output));
        if !(1..=i64::from(MAX_OUTPUT)).contains(&output) {
            return bad(
                "output",
                output.to_string(),
                "must be an ArduPilot output 1..16 (SERVOn)",
            );
        }
        let m = &default.map;
        let mut pulses = [0u16; 3];
        for (slot, (name, given, fallback)) in pulses.iter_mut().zip([
            ("pwm_min", self.pwm_min, m.pwm_min),
            ("pwm_trim", self.pwm_trim, m.pwm_trim),
            ("pwm_max", self.pwm_max, m.pwm_max),
        ]) {
            let v = given.unwrap_or(i64::from(fallback));
            match u16::try_from(v) {
                Ok(p) if PWM_RANGE.contains(&v) => *slot = p,
                _ => return bad(name, v.to_string(), "must be a pulse of 500..2500 us"),
            }
        }
        let [pwm_min, pwm_trim, pwm_max] = pulses;
        if !(pwm_min < pwm_trim && pwm_trim < pwm_max) {
            return bad(
                "pwm_trim",
                pwm_trim.to_string(),
                &format!("must lie strictly between pwm_min {pwm_min} and pwm_max {pwm_max}"),
            );
        }
        let mut angles = [0f64; 3];
        for (slot, (name, given, fallback)) in angles.iter_mut().zip([
            ("angle_min_deg", self.angle_min_deg, m.angle_min),
            ("angle_trim_deg", self.angle_trim_deg, m.angle_trim),
            ("angle_max_deg", self.angle_max_deg, m.angle_max),
        ]) {
            let v = given.map_or(fallback, f64::to_radians);
            if !v.is_finite() {
                return bad(name, v.to_degrees().to_string(), "must be a finite angle");
            }
            *slot = v;
        }
        let [angle_min, angle_trim, angle_max] = angles;
        if !(angle_min < angle_trim && angle_trim < angle_max) {
            return bad(
                "angle_trim_deg",
                angle_trim.to_degrees().to_string(),
                &format!(
                    "must lie strictly between angle_min_deg {} and angle_max_deg {} \
                     (a reversed servo is ArduPilot's SERVOn_REVERSED)",
                    angle_min.to_degrees(),
                    angle_max.to_degrees()
                ),
            );
        }
        Ok(ServoOutput {
            output: output as u8,
            map: ServoMap::new(pulses, angles),
        })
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
    fn a_pulse_is_read_from_its_output() {
        let s = Servos::default();
        let mut pwm = [0u16; 16];
        pwm[0] = 1700;
        pwm[3] = 1200;
        assert_eq!(s.rudder.pulse(&pwm), Some(1700));
        assert_eq!(s.sail.pulse(&pwm), Some(1200));
        pwm[3] = 0;
        assert_eq!(s.sail.pulse(&pwm), None, "0 is no pulse");
        assert_eq!(
            s.sail.pulse(&pwm[..3]),
            None,
            "a short packet has no SERVO4"
        );
    }

    fn parse(text: &str) -> Result<Servos, Violation> {
        #[derive(Deserialize)]
        struct Wrap {
            #[serde(default)]
            servos: ServosFile,
        }
        let w: Wrap =
            toml::from_str(text).map_err(|e| ("toml".into(), e.to_string(), "".into()))?;
        w.servos.servos()
    }

    #[test]
    fn absent_keys_are_the_stock_sailboats() {
        assert_eq!(parse(""), Ok(Servos::default()));
        let s = parse("[servos.rudder]\noutput = 2\npwm_max = 1900\n").expect("valid");
        assert_eq!(s.rudder.output, 2);
        assert_eq!(s.rudder.map.pwm_max, 1900);
        assert_eq!(s.rudder.map.pwm_min, 1000);
        assert_eq!(s.sail, Servos::default().sail);
        assert!((deg(s.rudder.map.angle(1900.0)) - 35.0).abs() < 1e-9);
    }

    #[test]
    fn bad_keys_are_named() {
        let key = |text: &str| match parse(text) {
            Ok(s) => panic!("accepted {text:?}: {s:?}"),
            Err((k, v, why)) => format!("{k} = {v}: {why}"),
        };
        assert!(key("[servos.rudder]\noutput = 0\n").starts_with("servos.rudder.output = 0"));
        assert!(key("[servos.sail]\noutput = 17\n").starts_with("servos.sail.output = 17"));
        assert!(key("[servos.sail]\noutput = 1\n").starts_with("servos.sail.output = 1"));
        assert!(key("[servos.sail]\npwm_min = 70000\n").starts_with("servos.sail.pwm_min = 70000"));
        assert!(key("[servos.rudder]\npwm_trim = 2100\n").starts_with("servos.rudder.pwm_trim"));
        assert!(key("[servos.rudder]\nangle_min_deg = 10.0\n")
            .starts_with("servos.rudder.angle_trim_deg"));
        assert!(
            key("[servos.sail]\nangle_max_deg = nan\n").starts_with("servos.sail.angle_max_deg")
        );
        assert!(key("[servos.sail]\nmast = 1\n").contains("mast"));
    }
}
