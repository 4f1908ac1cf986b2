//! The navigator: everything between "sail this leg" and "steer this heading". Line of sight
//! along the leg, with an optional integral term (Borhaug's integral LOS) that takes out the
//! steady cross-track offset leeway leaves, then the sailing guidance that keeps the heading
//! sailable (beating, gybing, irons). The experiment pilot and the companion's autopilot both
//! steer through it, so the same tacks happen in process and over MAVLink.

use super::los::Leg;
use super::sailing::Phase;
use super::sailing::{SailCourse, SailingConfig, SailingGuidance, SailingStats, Situation};
use super::LOS_LOOKAHEAD;
use crate::model::Boat;
use crate::params::{ParamDef, ParamStore};

/// LOS_INTEGRAL: the integral LOS gain.
pub const LOS_INTEGRAL: ParamDef = ParamDef::real(
    "LOS_INTEGRAL",
    0.0,
    0.0,
    2.0,
    "",
    "Integral LOS gain kappa (0: plain LOS, as the paper); removes the leeway offset",
);

/// The navigator's own parameters (LOS_LOOKAHEAD is guidance's).
pub const NAVIGATOR_PARAMS: &[ParamDef] = &[LOS_INTEGRAL];

/// Longest time step the integral takes in one update, s (a stalled loop must not wind up).
const MAX_DT: f64 = 1.0;

/// One navigator update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Navigation {
    /// Heading to steer, rad.
    pub heading_ref: f64,
    /// Signed cross-track error, m (positive right of the track).
    pub cross_track: f64,
    /// The sailing guidance's course and any event.
    pub course: SailCourse,
}

/// LOS (optionally integral) plus sailing guidance, for one leg at a time.
#[derive(Debug, Clone)]
pub struct Navigator {
    lookahead: f64,
    kappa: f64,
    integral: f64,
    leg: Option<Leg>,
    last_t: Option<f64>,
    sailing: SailingGuidance,
}

impl Navigator {
    /// A navigator for `boat` with the settings in `params`.
    pub fn new(boat: &Boat, params: &ParamStore) -> Self {
        Navigator {
            lookahead: params.read(&LOS_LOOKAHEAD),
            kappa: params.read(&LOS_INTEGRAL),
            integral: 0.0,
            leg: None,
            last_t: None,
            sailing: SailingGuidance::new(boat, SailingConfig::from_params(params)),
        }
    }

    /// What the sailing guidance has done so far.
    pub fn stats(&self) -> SailingStats {
        self.sailing.stats()
    }

    /// The heading to steer along `leg` for the boat in `situation`.
    pub fn steer(&mut self, situation: &Situation, leg: &Leg) -> Navigation {
        if self.leg != Some(*leg) {
            self.leg = Some(*leg);
            self.integral = 0.0;
            self.sailing.reset();
        }
        let dt = self
            .last_t
            .map(|t0| (situation.t - t0).clamp(0.0, MAX_DT))
            .unwrap_or(0.0);
        self.last_t = Some(situation.t);
        let pos = leg.locate(&situation.position);
        let delta = self.lookahead;
        let los_heading =
            leg.los_heading_biased(&situation.position, delta, self.kappa * self.integral);
        let course = self.sailing.steer(situation, leg, los_heading);
        // Integrate only while the boat follows the line: a beat sails off it on purpose.
        if self.kappa > 0.0 && course.phase == Phase::Direct {
            let e = pos.cross_track;
            let ey = e + self.kappa * self.integral;
            let u = situation.surge.max(0.0);
            self.integral += dt * u * delta * e / (delta * delta + ey * ey);
        }
        Navigation {
            heading_ref: course.heading_ref,
            cross_track: pos.cross_track,
            course,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guidance::{Point, Situation};
    use crate::model::TrueWind;

    /// A boat that turns instantly and slips `leeway` rad to starboard of its heading, on an
    /// east-going leg with the wind on the beam (so no beating): the steady cross-track error.
    fn steady_offset(kappa: f64, leeway: f64) -> f64 {
        let mut params = crate::core_params();
        params
            .apply_assignments(&[format!("LOS_INTEGRAL={kappa}")])
            .expect("gain");
        let mut nav = Navigator::new(&Boat::fujin(), &params);
        let leg = Leg {
            from: Point::new(0.0, 0.0),
            to: Point::new(0.0, 5000.0),
        };
        let (mut p, mut heading, u, dt) = (Point::new(10.0, 0.0), 1.5, 2.0, 0.5);
        let mut e = 0.0;
        for k in 0..1200 {
            let s = Situation {
                t: k as f64 * dt,
                position: p,
                heading,
                surge: u,
                wind: TrueWind::from_degrees(5.0, 0.0),
            };
            let n = nav.steer(&s, &leg);
            heading = n.heading_ref;
            let course = heading + leeway;
            p = Point::new(
                p.north + u * dt * course.cos(),
                p.east + u * dt * course.sin(),
            );
            e = n.cross_track;
        }
        e
    }

    #[test]
    fn integral_los_removes_the_offset_leeway_leaves() {
        let leeway = 5f64.to_radians();
        // Plain LOS settles where its correction cancels the slip: e = Delta tan(leeway).
        let plain = steady_offset(0.0, leeway);
        let expected = 20.0 * leeway.tan();
        assert!((plain - expected).abs() < 0.1, "plain LOS offset {plain}");
        let integral = steady_offset(0.5, leeway);
        assert!(integral.abs() < 0.1, "integral LOS offset {integral}");
    }
}
