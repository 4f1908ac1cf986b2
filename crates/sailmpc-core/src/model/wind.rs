//! True and apparent wind. True wind is given as the direction it comes FROM (compass, as in
//! MAVLink's WIND message); apparent wind is what the sail sees, in the horizontal body frame.

use super::State;

/// True wind at the boat: speed and the compass direction it blows from.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrueWind {
    /// Speed, m/s (never negative).
    pub speed: f64,
    /// Direction the wind comes from, rad, compass.
    pub from: f64,
}

impl TrueWind {
    /// A wind of `speed` m/s from `from_deg` compass degrees.
    pub fn from_degrees(speed: f64, from_deg: f64) -> Self {
        TrueWind {
            speed,
            from: from_deg.to_radians(),
        }
    }

    /// The velocity of the air over the ground, (north, east), m/s.
    pub fn velocity_ned(&self) -> (f64, f64) {
        (-self.speed * self.from.cos(), -self.speed * self.from.sin())
    }
}

/// Apparent wind in the boat's horizontal frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ApparentWind {
    /// Apparent wind speed, m/s.
    pub speed: f64,
    /// Apparent wind angle from the bow, rad, in (-pi, pi], positive when from starboard.
    pub angle: f64,
}

/// Apparent wind = true wind minus the boat's horizontal velocity, seen from the heading frame.
///
/// The boat's horizontal velocity is (u, v cos phi), matching the kinematics: a heeled boat's
/// sway is partly vertical. Roll-rate motion of the mast is neglected, as in the paper.
pub fn apparent_wind(state: &State, wind: &TrueWind) -> ApparentWind {
    let rel = wind.from - state.heading;
    // Air velocity relative to the boat, along (forward, starboard).
    let ax = -wind.speed * rel.cos() - state.surge;
    let ay = -wind.speed * rel.sin() - state.sway * state.heel.cos();
    let speed = ax.hypot(ay);
    // The wind comes FROM the opposite of where the air goes.
    let angle = if speed > 0.0 { (-ay).atan2(-ax) } else { 0.0 };
    ApparentWind { speed, angle }
}

/// The true wind that gives `apparent` on a boat in `state`: the inverse of [`apparent_wind`].
///
/// ArduPilot's wind vane without a speed sensor sends WIND with speed 0 (`AP_WindVane::send_wind`
/// knows the true wind only with one), but always the apparent wind (NAMED_VALUE_FLOAT
/// `AppWndSpd`, `AppWndDir`); the companion then adds the boat's own velocity back.
pub fn true_wind(state: &State, apparent: &ApparentWind) -> TrueWind {
    // Air velocity relative to the boat, along (forward, starboard), then over the ground.
    let ax = -apparent.speed * apparent.angle.cos() + state.surge;
    let ay = -apparent.speed * apparent.angle.sin() + state.sway * state.heel.cos();
    let speed = ax.hypot(ay);
    let rel = if speed > 0.0 { (-ay).atan2(-ax) } else { 0.0 };
    TrueWind {
        speed,
        from: super::wrap_2pi(state.heading + rel),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn beam_wind_on_a_stopped_boat_comes_from_starboard() {
        let s = State {
            heading: 0.0,
            ..Default::default()
        };
        let aw = apparent_wind(&s, &TrueWind::from_degrees(5.0, 90.0));
        assert!((aw.speed - 5.0).abs() < 1e-12);
        assert!((aw.angle - FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn boat_speed_moves_the_apparent_wind_forward() {
        // Heading 90 (east), true wind from 180 (south): starboard beam; 2.6 m/s in 3 m/s of wind.
        let s = State {
            heading: FRAC_PI_2,
            surge: 2.6,
            ..Default::default()
        };
        let aw = apparent_wind(&s, &TrueWind::from_degrees(3.0, 180.0));
        assert!((aw.speed - (3.0f64.hypot(2.6))).abs() < 1e-12);
        // From starboard: positive angle, ahead of the beam: atan(3 / 2.6) = 49 deg.
        assert!(
            (aw.angle.to_degrees() - 49.09).abs() < 0.05,
            "{}",
            aw.angle.to_degrees()
        );
    }

    #[test]
    fn true_wind_undoes_apparent_wind() {
        let s = State {
            heading: 1.2,
            surge: 2.6,
            sway: -0.3,
            heel: 0.25,
            ..Default::default()
        };
        for (speed, from_deg) in [(3.0, 180.0), (8.0, 10.0), (0.5, 275.0), (11.0, 95.0)] {
            let w = TrueWind::from_degrees(speed, from_deg);
            let back = true_wind(&s, &apparent_wind(&s, &w));
            assert!((back.speed - speed).abs() < 1e-9, "{back:?}");
            assert!(
                super::super::wrap_pi(back.from - w.from).abs() < 1e-9,
                "{back:?}"
            );
        }
        // A boat sailing at 2 m/s in still air sees 2 m/s from dead ahead: no true wind.
        let calm = true_wind(
            &State {
                surge: 2.0,
                ..Default::default()
            },
            &ApparentWind {
                speed: 2.0,
                angle: 0.0,
            },
        );
        assert!(calm.speed < 1e-12);
    }

    #[test]
    fn still_air_at_rest_has_no_apparent_wind() {
        let aw = apparent_wind(&State::default(), &TrueWind::default());
        assert_eq!(aw.speed, 0.0);
        assert_eq!(aw.angle, 0.0);
    }
}
