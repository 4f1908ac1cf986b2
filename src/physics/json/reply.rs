//! The physics' answer to one servo packet: one JSON object preceded and ended by "\n", as
//! ArduPilot's `SIM_JSON::recv_fdm` reads it (it parses the last complete line of a datagram).
//!
//! ArduPilot's parser (`SIM_JSON::parse_sensors`) is not a JSON parser: it finds each key with
//! `strstr` and reads its value at a fixed offset after the key (`"key":` with no space), then
//! arrays with `sscanf("[%f, %f, %f]")`, which fails on a space after the colon. serde_json's
//! compact output is exactly that form (no spaces, keys in the struct's order, shortest
//! round-trip numbers that `atof` reads), and no key here is a substring of one before it.

use serde::Serialize;

use super::imu::Vec3;

/// The inertial sensors, body frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Imu {
    /// Body rates (p, q, r), rad/s.
    pub gyro: Vec3,
    /// Specific force (x, y, z), m/s^2: (0, 0, -g) level at rest.
    pub accel_body: Vec3,
}

/// The masthead vane's apparent wind.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Windvane {
    /// From the bow, rad, 0 head to wind, positive from starboard.
    pub direction: f64,
    /// m/s.
    pub speed: f64,
}

/// What ArduPilot's JSON backend reads.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Reply {
    /// Physics time, s: ArduPilot's clock advances by the differences.
    pub timestamp: f64,
    /// Gyro and accelerometer.
    pub imu: Imu,
    /// North, east, down from home, m.
    pub position: Vec3,
    /// North, east, down, m/s.
    pub velocity: Vec3,
    /// Roll, pitch, yaw, rad.
    pub attitude: Vec3,
    /// Apparent wind (read with WNDVN_TYPE 11 and WNDVN_SPEED_TYPE 11).
    pub windvane: Windvane,
}

/// A reply holding a number that is not finite (`atof` would read it as something else).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("reply field {field} is not finite")]
pub struct NotFinite {
    /// The field.
    pub field: &'static str,
}

impl Reply {
    /// Every number with its field's name.
    fn numbers(&self) -> impl Iterator<Item = (&'static str, f64)> + '_ {
        let v = |name: &'static str, a: &Vec3| a.map(|x| (name, x));
        std::iter::once(("timestamp", self.timestamp))
            .chain(v("imu.gyro", &self.imu.gyro))
            .chain(v("imu.accel_body", &self.imu.accel_body))
            .chain(v("position", &self.position))
            .chain(v("velocity", &self.velocity))
            .chain(v("attitude", &self.attitude))
            .chain([
                ("windvane.direction", self.windvane.direction),
                ("windvane.speed", self.windvane.speed),
            ])
    }

    /// The datagram: "\n{...}\n", compact JSON.
    pub fn encode(&self, out: &mut Vec<u8>) -> Result<(), NotFinite> {
        if let Some((field, _)) = self.numbers().find(|(_, x)| !x.is_finite()) {
            return Err(NotFinite { field });
        }
        out.clear();
        out.push(b'\n');
        // Serialising plain structs of finite numbers into a Vec cannot fail.
        if serde_json::to_writer(&mut *out, self).is_err() {
            unreachable!("serde_json failed on a struct of finite numbers");
        }
        out.push(b'\n');
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn sample() -> Reply {
        Reply {
            timestamp: 41.555,
            imu: Imu {
                gyro: [0.0, 1e-7, -0.25],
                accel_body: [0.0, -0.0, -9.81],
            },
            position: [29.38, -1234.5, 0.0],
            velocity: [0.6, 0.8, 0.0],
            attitude: [0.1, 0.0, -3.0],
            windvane: Windvane {
                direction: 0.5,
                speed: 4.0,
            },
        }
    }

    #[test]
    fn one_line_no_spaces_parses_as_json() {
        let mut out = Vec::new();
        sample().encode(&mut out).expect("finite");
        let text = std::str::from_utf8(&out).expect("utf-8");
        assert!(text.starts_with('\n') && text.ends_with('\n'), "{text:?}");
        let body = &text[1..text.len() - 1];
        assert!(!body.contains('\n'), "one line: {text:?}");
        assert!(
            !body.contains(' '),
            "no spaces (ArduPilot's sscanf): {body}"
        );
        assert!(!body.contains(": ") && !body.contains(", "), "{body}");
        let v: serde_json::Value = serde_json::from_str(body).expect("valid JSON");
        assert_eq!(v["timestamp"], 41.555);
        assert_eq!(v["imu"]["accel_body"][2], -9.81);
        assert_eq!(v["imu"]["gyro"][1], 1e-7);
        assert_eq!(v["windvane"]["direction"], 0.5);
        assert_eq!(v["position"][1], -1234.5);
    }

    /// Each key as ArduPilot's parser finds it: the first `strstr` hit of the section, then of
    /// the key after it, is the field meant, followed by `":` and the value.
    #[test]
    fn ardupilots_strstr_finds_every_key_where_it_is() {
        let mut out = Vec::new();
        sample().encode(&mut out).expect("finite");
        let text = String::from_utf8(out).expect("utf-8");
        let find = |section: &str, key: &str| -> String {
            let start = if section.is_empty() {
                0
            } else {
                text.find(section).expect("section") + section.len() + 1
            };
            let at = start + text[start..].find(key).expect("key");
            text[at + key.len()..].to_string()
        };
        assert!(find("", "timestamp").starts_with("\":41.555"));
        assert!(find("imu", "gyro").starts_with("\":[0.0,1e-7,-0.25]"));
        assert!(find("imu", "accel_body").starts_with("\":[0.0,-0.0,-9.81]"));
        assert!(find("", "position").starts_with("\":[29.38,-1234.5,0.0]"));
        assert!(find("", "velocity").starts_with("\":[0.6,0.8,0.0]"));
        assert!(find("", "attitude").starts_with("\":[0.1,0.0,-3.0]"));
        assert!(find("windvane", "direction").starts_with("\":0.5,"));
        assert!(find("windvane", "speed").starts_with("\":4.0"));
        // Keys ArduPilot looks for and must not find in another's place.
        for absent in [
            "quaternion",
            "airspeed",
            "velocity_wind",
            "rng_1",
            "no_time_sync",
        ] {
            assert!(!text.contains(absent), "{absent} in {text}");
        }
    }

    #[test]
    fn a_non_finite_number_is_refused_with_its_field() {
        let mut r = sample();
        r.imu.accel_body[1] = f64::NAN;
        let mut out = b"old".to_vec();
        assert_eq!(
            r.encode(&mut out),
            Err(NotFinite {
                field: "imu.accel_body"
            })
        );
        let mut r = sample();
        r.windvane.speed = f64::INFINITY;
        assert_eq!(
            r.encode(&mut out).map_err(|e| e.field),
            Err("windvane.speed")
        );
    }
}
