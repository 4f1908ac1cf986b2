//! A pilot: the simulation loop's control law. It holds a fixed heading with a controller (the
//! side-wind experiment), or sails the scenario's waypoints with the flight controller's own
//! autopilot, armed in AUTO on the scenario's mission: the experiments and the sweep measure
//! the sequencing, navigator and controller that sail the boat in `sim`.

use crate::autopilot::{scenario_mission, Autopilot, Event, Mode, Progress};
use crate::control::{Controller, ControllerKind};
use crate::guidance::geo::GeoOrigin;
use crate::guidance::SailingStats;
use crate::model::{Input, State, TrueWind};
use crate::params::ParamStore;
use crate::physics::vehicle::DEFAULT_HOME;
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
    Heading(f64, Box<dyn Controller>),
    /// The autopilot, and the origin its latitudes and longitudes are measured from.
    Waypoints(Box<Autopilot>, GeoOrigin),
}

/// Guidance plus controller, with the arrival log.
pub struct Pilot {
    course: Course,
    /// Arrivals so far.
    pub arrivals: Vec<Arrival>,
}

impl Pilot {
    /// A pilot for `scenario` flying `kind` with the settings in `params` (the scenario's
    /// acceptance radius applies to its waypoints).
    pub fn new(scenario: &Scenario, kind: ControllerKind, params: &ParamStore) -> Self {
        let course = match scenario.course.heading_deg {
            Some(h) => Course::Heading(h.to_radians(), kind.build(&scenario.boat, params)),
            None => {
                // Home where `sim` puts it, so the positions are the ones its flight
                // controller sees.
                let (lat, lon) = scenario
                    .home
                    .map(|h| (h.lat_deg, h.lon_deg))
                    .unwrap_or(DEFAULT_HOME);
                let home = GeoOrigin::from_degrees(lat, lon);
                let mut ap =
                    Autopilot::with_controller(scenario.boat.clone(), params.clone(), kind);
                ap.set_home(home);
                ap.set_mission(scenario_mission(scenario, &home));
                // Neither can fail with home set and a mission loaded; a course without
                // waypoints stays in HOLD with no mission, which `finished` reports at once.
                let _ = ap.arm(true, false);
                let _ = ap.set_mode(Mode::Auto);
                Course::Waypoints(Box::new(ap), home)
            }
        };
        Pilot {
            course,
            arrivals: Vec::new(),
        }
    }

    /// Periods in which the controller fell back to its baseline.
    pub fn fallbacks(&self) -> u64 {
        match &self.course {
            Course::Heading(_, controller) => controller.fallback_count(),
            Course::Waypoints(ap, _) => ap.fallbacks(),
        }
    }

    /// Tacks, gybes and irons so far (zero for a heading hold).
    pub fn sailing_stats(&self) -> SailingStats {
        match &self.course {
            Course::Waypoints(ap, _) => ap.sailing_stats(),
            Course::Heading(..) => SailingStats::default(),
        }
    }
}

impl ControlLaw for Pilot {
    fn control(&mut self, t: f64, state: &State, wind: &TrueWind) -> (Input, Annotations) {
        match &mut self.course {
            Course::Heading(h, controller) => {
                let cmd = controller.command(t, state, wind, *h);
                let notes = Annotations {
                    heading_ref: Some(*h),
                    fallback: cmd.fallback,
                    ..Annotations::default()
                };
                (cmd.input, notes)
            }
            Course::Waypoints(ap, home) => {
                // The autopilot takes the fix as the flight controller gets it, in lat/lon.
                let (lat, lon) = home.to_global(state.north, state.east);
                let d = ap.step(t, state, lat, lon, wind);
                let mut fallback = false;
                for e in &d.events {
                    match e {
                        // Item 0 is home: item n is the scenario's waypoint n - 1.
                        Event::ItemReached(seq) => self.arrivals.push(Arrival {
                            waypoint: usize::from(*seq).saturating_sub(1),
                            t,
                        }),
                        Event::Fallback => fallback = true,
                        _ => {}
                    }
                }
                // With no leg to sail (the mission complete) there is no reference, no
                // cross-track and no target: the autopilot holds, as ArduPilot at the end.
                let notes = Annotations {
                    heading_ref: d.nav.map(|n| n.heading_ref),
                    cross_track: d.nav.map(|n| n.cross_track),
                    target: d
                        .nav
                        .map(|_| usize::from(ap.current_item()).saturating_sub(1)),
                    fallback,
                };
                // Armed in AUTO the autopilot always commands; HOLD's input otherwise.
                let input = d.input.or_else(|| ap.safe_input()).unwrap_or_default();
                (input, notes)
            }
        }
    }

    fn finished(&self) -> bool {
        matches!(&self.course, Course::Waypoints(ap, _)
            if matches!(ap.progress(), Progress::Complete | Progress::NoMission))
    }
}
