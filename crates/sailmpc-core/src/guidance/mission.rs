//! Waypoint sequencing: which leg is being sailed, when a waypoint counts as reached, and the
//! LOS heading for the current leg. A pure state machine: give it the position, it says where
//! to steer and whether a waypoint was just reached.

use super::los::{Leg, Point};
use crate::params::{ParamDef, ParamStore};

/// WP_RADIUS: default acceptance radius of a waypoint.
pub const WP_RADIUS: ParamDef = ParamDef::real(
    "WP_RADIUS",
    10.0,
    0.5,
    1000.0,
    "m",
    "Waypoint acceptance radius when the mission item gives none",
);
/// LOS_LOOKAHEAD: line-of-sight look-ahead distance.
pub const LOS_LOOKAHEAD: ParamDef = ParamDef::real(
    "LOS_LOOKAHEAD",
    20.0,
    1.0,
    1000.0,
    "m",
    "Line-of-sight look-ahead distance (1.5-2.5 boat lengths)",
);

/// Guidance parameters.
pub const GUIDANCE_PARAMS: &[ParamDef] = &[WP_RADIUS, LOS_LOOKAHEAD];

/// Guidance settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidanceConfig {
    /// LOS look-ahead distance Delta, m (1.5-2.5 boat lengths).
    pub lookahead_m: f64,
    /// Default acceptance radius, m.
    pub acceptance_radius_m: f64,
}

impl GuidanceConfig {
    /// The settings in `params`.
    pub fn from_params(params: &ParamStore) -> Self {
        GuidanceConfig {
            lookahead_m: params.read(&LOS_LOOKAHEAD),
            acceptance_radius_m: params.read(&WP_RADIUS),
        }
    }
}

impl Default for GuidanceConfig {
    fn default() -> Self {
        GuidanceConfig {
            lookahead_m: LOS_LOOKAHEAD.default_value(),
            acceptance_radius_m: WP_RADIUS.default_value(),
        }
    }
}

/// One guidance update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Steering {
    /// Heading to steer, rad.
    pub heading_ref: f64,
    /// Signed cross-track error on the current leg, m.
    pub cross_track: f64,
    /// Distance to the current waypoint, m.
    pub distance: f64,
    /// Index of the waypoint being sailed to.
    pub target: usize,
    /// Index of a waypoint reached at this update, if any.
    pub reached: Option<usize>,
}

/// Whether a boat at `p` has reached the end of `leg` (the waypoint `leg.to`): inside its
/// acceptance `radius`, or past the line through it square to the leg (ArduPilot's rule too:
/// a boat that misses the circle must not circle back for it). The one arrival rule: the
/// experiments' tracker and the flight controller's AUTO both ask it.
pub fn reached(leg: &Leg, p: &Point, radius: f64) -> bool {
    let pos = leg.locate(p);
    p.distance(&leg.to) <= radius || pos.along_track >= pos.length
}

/// Sails a list of waypoints in order, leg by leg.
#[derive(Debug, Clone)]
pub struct WaypointTracker {
    config: GuidanceConfig,
    waypoints: Vec<(Point, f64)>,
    leg_start: Point,
    target: usize,
}

impl WaypointTracker {
    /// Starts at `start`, heading for `waypoints[0]`; each waypoint has its acceptance radius
    /// (None = the default).
    pub fn new(config: GuidanceConfig, start: Point, waypoints: &[(Point, Option<f64>)]) -> Self {
        WaypointTracker {
            config,
            waypoints: waypoints
                .iter()
                .map(|(p, r)| (*p, r.unwrap_or(config.acceptance_radius_m)))
                .collect(),
            leg_start: start,
            target: 0,
        }
    }

    /// True when every waypoint has been reached.
    pub fn complete(&self) -> bool {
        self.target >= self.waypoints.len()
    }

    /// Index of the waypoint being sailed to (== count when complete).
    pub fn target(&self) -> usize {
        self.target
    }

    /// The current leg, if the mission is not complete.
    pub fn leg(&self) -> Option<Leg> {
        self.waypoints.get(self.target).map(|(to, _)| Leg {
            from: self.leg_start,
            to: *to,
        })
    }

    /// Advances on arrival ([`reached`]) and returns where to steer, or None when complete.
    pub fn update(&mut self, p: &Point) -> Option<Steering> {
        let (to, radius) = *self.waypoints.get(self.target)?;
        let leg = Leg {
            from: self.leg_start,
            to,
        };
        let mut arrived = None;
        if reached(&leg, p, radius) {
            arrived = Some(self.target);
            self.target += 1;
            self.leg_start = to;
        }
        let (to, _) = match self.waypoints.get(self.target) {
            Some(w) => *w,
            None => {
                return Some(Steering {
                    heading_ref: p.bearing(&to),
                    cross_track: 0.0,
                    distance: 0.0,
                    target: self.target,
                    reached: arrived,
                })
            }
        };
        let leg = Leg {
            from: self.leg_start,
            to,
        };
        let pos = leg.locate(p);
        Some(Steering {
            heading_ref: leg.los_heading(p, self.config.lookahead_m),
            cross_track: pos.cross_track,
            distance: p.distance(&to),
            target: self.target,
            reached: arrived,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> WaypointTracker {
        let wps = [
            (Point::new(100.0, 100.0), None),
            (Point::new(200.0, 0.0), Some(5.0)),
        ];
        WaypointTracker::new(GuidanceConfig::default(), Point::new(0.0, 0.0), &wps)
    }

    #[test]
    fn switches_inside_the_acceptance_radius() {
        let mut g = square();
        let s = g.update(&Point::new(50.0, 50.0)).expect("steering");
        assert_eq!((s.target, s.reached), (0, None));
        assert!((s.heading_ref.to_degrees() - 45.0).abs() < 1e-9);
        let s = g.update(&Point::new(93.0, 93.0)).expect("steering");
        assert_eq!((s.target, s.reached), (1, Some(0)));
        // On the new leg (course 315) the boat is 9.9 m left of the line: LOS steers right of it.
        let expected = 315.0 + (7.0 * 2f64.sqrt() / 20.0).atan().to_degrees();
        assert!(
            (s.heading_ref.to_degrees() - expected).abs() < 1e-6,
            "{}",
            s.heading_ref.to_degrees()
        );
    }

    #[test]
    fn per_waypoint_radius_and_completion() {
        let mut g = square();
        g.update(&Point::new(100.0, 100.0));
        // 6 m short of the second waypoint, whose radius is 5 m: not yet.
        assert_eq!(
            g.update(&Point::new(195.76, 4.24)).expect("s").reached,
            None
        );
        assert_eq!(
            g.update(&Point::new(198.0, 2.0)).expect("s").reached,
            Some(1)
        );
        assert!(g.complete());
        assert!(g.update(&Point::new(198.0, 2.0)).is_none());
    }

    #[test]
    fn passing_the_waypoint_abeam_counts_as_reached() {
        let mut g = square();
        // 20 m to the side of waypoint 0 but past the line square to the leg through it.
        let s = g.update(&Point::new(115.0, 86.0)).expect("s");
        assert_eq!(s.reached, Some(0));
    }
}
