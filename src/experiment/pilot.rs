//! A pilot: guidance and a controller joined into the simulation loop's control law. It holds
//! a fixed heading (the side-wind experiment) or sails the scenario's waypoints with LOS.

use crate::control::{Controller, ControllerKind};
use crate::guidance::{GuidanceConfig, Navigator, Point, SailingStats, Situation, WaypointTracker};
use crate::model::{Input, State, TrueWind};
use crate::params::ParamStore;
use crate::scenario::{Annotations, ControlLaw, Scenario};

/// A waypoint reached, and when.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arrival {
    /// Index of the waypoint in the scenario.
    pub waypoint: usize,
    /// Simulated time of arrival, s.
    pub t: f64,
}

enum Course {
    Heading(f64),
    Waypoints(WaypointTracker, Box<Navigator>),
}

/// Guidance plus controller, with the arrival log.
pub struct Pilot {
    course: Course,
    controller: Box<dyn Controller>,
    /// Arrivals so far.
    pub arrivals: Vec<Arrival>,
}

impl Pilot {
    /// A pilot for `scenario` flying `kind` with the settings in `params` (the scenario's
    /// acceptance radius applies to its waypoints).
    pub fn new(scenario: &Scenario, kind: ControllerKind, params: &ParamStore) -> Self {
        let guidance = GuidanceConfig::from_params(params);
        let course = match scenario.course.heading_deg {
            Some(h) => Course::Heading(h.to_radians()),
            None => {
                let start = Point::new(scenario.initial.north_m, scenario.initial.east_m);
                let wps: Vec<(Point, Option<f64>)> = scenario
                    .course
                    .waypoints
                    .iter()
                    .map(|w| {
                        (
                            Point::new(w.north, w.east),
                            Some(scenario.course.acceptance_radius_m),
                        )
                    })
                    .collect();
                Course::Waypoints(
                    WaypointTracker::new(guidance, start, &wps),
                    Box::new(Navigator::new(&scenario.boat, params)),
                )
            }
        };
        Pilot {
            course,
            controller: kind.build(&scenario.boat, params),
            arrivals: Vec::new(),
        }
    }

    /// Periods in which the controller fell back to its baseline.
    pub fn fallbacks(&self) -> u64 {
        self.controller.fallback_count()
    }

    /// Tacks, gybes and irons so far (zero for a heading hold).
    pub fn sailing_stats(&self) -> SailingStats {
        match &self.course {
            Course::Waypoints(_, nav) => nav.stats(),
            Course::Heading(_) => SailingStats::default(),
        }
    }
}

impl ControlLaw for Pilot {
    fn control(&mut self, t: f64, state: &State, wind: &TrueWind) -> (Input, Annotations) {
        let (heading_ref, cross_track, target) = match &mut self.course {
            Course::Heading(h) => (*h, None, None),
            Course::Waypoints(tracker, nav) => {
                match tracker.update(&Point::new(state.north, state.east)) {
                    Some(s) => {
                        if let Some(w) = s.reached {
                            self.arrivals.push(Arrival { waypoint: w, t });
                        }
                        match tracker.leg() {
                            Some(leg) => {
                                let situation = Situation {
                                    t,
                                    position: Point::new(state.north, state.east),
                                    heading: state.heading,
                                    surge: state.surge,
                                    wind: *wind,
                                };
                                let n = nav.steer(&situation, &leg);
                                (n.heading_ref, Some(n.cross_track), Some(s.target))
                            }
                            None => (s.heading_ref, Some(s.cross_track), Some(s.target)),
                        }
                    }
                    None => (state.heading, None, None),
                }
            }
        };
        let cmd = self.controller.command(t, state, wind, heading_ref);
        let notes = Annotations {
            heading_ref: Some(heading_ref),
            cross_track,
            target,
            fallback: cmd.fallback,
        };
        (cmd.input, notes)
    }

    fn finished(&self) -> bool {
        matches!(&self.course, Course::Waypoints(t, _) if t.complete())
    }
}
