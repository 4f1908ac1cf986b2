//! Sailing guidance: turns the heading line of sight asks for into one a sailboat can sail.
//! ArduPilot Rover's sailboat behaviour (sailboat.cpp), with its angles taken from the boat's
//! own polar instead of fixed numbers:
//! - A mark closer to the wind than the tack limit (points_of_sail.rs) is beaten to:
//!   close-hauled at the best-VMG beat angle on one tack, tacking when the cross-track error
//!   reaches SAIL_XTRACK_MAX (the corridor) or when the other tack fetches the mark (the
//!   layline).
//! - Downwind, when the polar says a broad reach makes better VMG than a dead run (light air),
//!   the same is done with gybes.
//! - Off those zones the LOS heading is sailed, but never closer to the wind than the tack
//!   limit.
//! - A tack that has not come round within SAIL_TACK_TMAX, or a boat stopped head to wind,
//!   is in irons: bear away onto a close reach on the side the bow already points to, build
//!   speed, and beat on from there.
//!
//! Pure: time and the boat's state come in as arguments.

use super::los::{Leg, Point};
use super::points_of_sail::{PointsOfSail, PointsOfSailTable};
use crate::model::{wrap_pi, Boat, TrueWind};
use crate::params::{ParamDef, ParamStore};

/// SAIL_NO_GO_ANGLE: the closest the guidance ever steers to the true wind.
pub const SAIL_NO_GO_ANGLE: ParamDef = ParamDef::real(
    "SAIL_NO_GO_ANGLE",
    35.0,
    10.0,
    90.0,
    "deg",
    "Never steer closer to the true wind than this (the beat angle is the polar's, when wider)",
);
/// SAIL_XTRACK_MAX: half-width of the beating corridor.
pub const SAIL_XTRACK_MAX: ParamDef = ParamDef::real(
    "SAIL_XTRACK_MAX",
    25.0,
    0.0,
    1000.0,
    "m",
    "Beating: tack when the cross-track error reaches this (0: tack on the layline only)",
);
/// SAIL_TACK_TMAX: how long a tack may take before the boat counts as in irons.
pub const SAIL_TACK_TMAX: ParamDef = ParamDef::real(
    "SAIL_TACK_TMAX",
    30.0,
    5.0,
    300.0,
    "s",
    "A tack not round within this is in irons: bear away, build speed, beat on",
);
/// SAIL_GYBE_DNWIND: gybe downwind where the polar says it pays.
pub const SAIL_GYBE_DNWIND: ParamDef = ParamDef::int(
    "SAIL_GYBE_DNWIND",
    1.0,
    0.0,
    1.0,
    "Downwind: 1 gybes at the polar's best-VMG angle when it beats a dead run by 5 %",
);

/// SAIL_TACKING: sailing guidance on or off.
pub const SAIL_TACKING: ParamDef = ParamDef::int(
    "SAIL_TACKING",
    1.0,
    0.0,
    1.0,
    "1: tack, gybe and recover from irons; 0: steer plain LOS (the paper's experiments)",
);

/// The sailing guidance's parameters.
pub const SAILING_PARAMS: &[ParamDef] = &[
    SAIL_TACKING,
    SAIL_NO_GO_ANGLE,
    SAIL_XTRACK_MAX,
    SAIL_TACK_TMAX,
    SAIL_GYBE_DNWIND,
];

/// A tack (or gybe) is round when the heading is this close to the new course, rad.
const TURN_DONE: f64 = 0.175;
/// Tack this many seconds of sideways travel before the corridor edge, so the turn itself
/// stays inside it.
const TACK_LEAD_S: f64 = 6.0;
/// During a turn the heading reference runs at most this far ahead of the heading, rad: a
/// controller shown the whole 90 degrees at once (the MPC) trades the sail's drive for yaw
/// and stops head to wind; a reference that leads the bow round keeps the boat moving.
const TURN_LEAD: f64 = 0.5;
/// Below this surge, pointing close to the wind, the boat is stopped (in irons), m/s.
const IRONS_SURGE: f64 = 0.3;
/// ... for this long, s.
const IRONS_TIME_S: f64 = 8.0;
/// How far below the beat angle a boat in irons bears away, rad.
const BEAR_AWAY: f64 = 0.8;
/// Recovered from irons once the surge is this fraction of the polar's close-hauled speed.
const RECOVERED_FRACTION: f64 = 0.5;
/// Below this true wind there is nothing to sail by, m/s.
const CALM: f64 = 0.3;
/// Hysteresis of the beating zones, rad: a beat (or downwind gybing) starts only once the mark
/// is this far inside its zone, and ends at the zone's edge. A mark near the tack limit (a leg
/// about 54 deg off the wind) would otherwise start a beat, fetch, and start another one every
/// few seconds as wind shifts and the boat's own track move its bearing across the limit.
const ZONE_HYSTERESIS: f64 = 0.087;

/// The settings of the sailing guidance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SailingConfig {
    /// Never steer closer to the wind than this, rad.
    pub no_go: f64,
    /// Corridor half-width, m (0: layline only).
    pub xtrack_max: f64,
    /// Tack time limit, s.
    pub tack_time_max: f64,
    /// Gybe downwind where it pays.
    pub gybe_downwind: bool,
    /// Heel the polar is computed at, rad (the controllers' sail easing).
    pub heel_max: Option<f64>,
    /// False: pass the LOS heading through untouched.
    pub enabled: bool,
}

impl SailingConfig {
    /// The settings in `params`.
    pub fn from_params(params: &ParamStore) -> Self {
        SailingConfig {
            no_go: params.read_deg(&SAIL_NO_GO_ANGLE),
            xtrack_max: params.read(&SAIL_XTRACK_MAX),
            tack_time_max: params.read(&SAIL_TACK_TMAX),
            gybe_downwind: params.read(&SAIL_GYBE_DNWIND) >= 0.5,
            heel_max: Some(params.read_deg(&crate::control::SAIL_HEEL_MAX)),
            enabled: params.read(&SAIL_TACKING) >= 0.5,
        }
    }
}

/// Which side the wind comes over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tack {
    /// Wind over the port side: heading clockwise of the wind.
    Port,
    /// Wind over the starboard side: heading anticlockwise of the wind.
    Starboard,
}

impl Tack {
    /// +1 for port (heading = wind + angle), -1 for starboard.
    pub fn sign(self) -> f64 {
        match self {
            Tack::Port => 1.0,
            Tack::Starboard => -1.0,
        }
    }

    /// The other tack.
    pub fn other(self) -> Tack {
        match self {
            Tack::Port => Tack::Starboard,
            Tack::Starboard => Tack::Port,
        }
    }

    /// The tack a heading is on in a wind from `wind_from` (rad).
    pub fn of_heading(heading: f64, wind_from: f64) -> Tack {
        if wrap_pi(heading - wind_from) >= 0.0 {
            Tack::Port
        } else {
            Tack::Starboard
        }
    }

    /// Lower-case name, for messages.
    pub fn name(self) -> &'static str {
        match self {
            Tack::Port => "port",
            Tack::Starboard => "starboard",
        }
    }
}

/// What the guidance is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// Sailing the LOS heading (limited to the sailable range).
    Direct,
    /// Beating (upwind) or gybing downwind on a tack.
    Beating {
        /// The tack.
        tack: Tack,
        /// True upwind, false downwind.
        upwind: bool,
    },
    /// Coming round onto `to`.
    Turning {
        /// The new tack.
        to: Tack,
        /// True for a tack, false for a gybe.
        upwind: bool,
        /// When the turn began, s.
        since: f64,
    },
    /// Head to wind and stopped: bearing away onto `tack`.
    InIrons {
        /// The tack being borne away onto.
        tack: Tack,
        /// When the boat was found in irons, s.
        since: f64,
    },
}

/// Something worth telling the operator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SailEvent {
    /// Started beating (upwind) or gybing downwind on `tack`.
    StartedBeat {
        /// The tack.
        tack: Tack,
        /// True upwind.
        upwind: bool,
    },
    /// A tack (upwind) or gybe began, onto `to`.
    Turn {
        /// The new tack.
        to: Tack,
        /// True for a tack.
        upwind: bool,
    },
    /// The turn was complete after `seconds`.
    TurnDone {
        /// Its duration, s.
        seconds: f64,
    },
    /// The boat is in irons.
    InIrons,
    /// Out of irons after `seconds`.
    Recovered {
        /// Time spent in irons, s.
        seconds: f64,
    },
}

/// The boat as guidance sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Situation {
    /// Time, s.
    pub t: f64,
    /// Position in the local frame.
    pub position: Point,
    /// Compass heading, rad.
    pub heading: f64,
    /// Surge, m/s.
    pub surge: f64,
    /// The true wind.
    pub wind: TrueWind,
}

/// The guidance's answer for one period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SailCourse {
    /// Heading to steer, rad.
    pub heading_ref: f64,
    /// What the guidance is doing.
    pub phase: Phase,
    /// Something that happened this period.
    pub event: Option<SailEvent>,
}

/// Counts of what the guidance did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SailingStats {
    /// Tacks begun.
    pub tacks: u32,
    /// Gybes begun (by the downwind beat).
    pub gybes: u32,
    /// Times found in irons.
    pub irons: u32,
    /// The longest turn so far, s.
    pub longest_turn_s: f64,
}

/// The tacking state machine.
#[derive(Debug, Clone)]
pub struct SailingGuidance {
    config: SailingConfig,
    table: PointsOfSailTable,
    phase: Phase,
    slow_since: Option<f64>,
    stats: SailingStats,
}

impl SailingGuidance {
    /// Guidance for `boat` with `config`.
    pub fn new(boat: &Boat, config: SailingConfig) -> Self {
        let table = PointsOfSailTable::new(boat.clone(), config.heel_max, config.no_go);
        Self::with_points_of_sail(config, table)
    }

    /// Guidance that sails by the points of sail of `table` instead of the boat's own.
    pub fn with_points_of_sail(config: SailingConfig, table: PointsOfSailTable) -> Self {
        SailingGuidance {
            config,
            table,
            phase: Phase::Direct,
            slow_since: None,
            stats: SailingStats::default(),
        }
    }

    /// What it has done so far.
    pub fn stats(&self) -> SailingStats {
        self.stats
    }

    /// Forget any beat in progress (a new leg, or a mode change).
    pub fn reset(&mut self) {
        if !matches!(self.phase, Phase::InIrons { .. }) {
            self.phase = Phase::Direct;
        }
    }

    /// The heading to steer along `leg`, given the LOS heading `los_heading` (rad).
    pub fn steer(&mut self, s: &Situation, leg: &Leg, los_heading: f64) -> SailCourse {
        let direct = SailCourse {
            heading_ref: los_heading,
            phase: Phase::Direct,
            event: None,
        };
        if !self.config.enabled || s.wind.speed < CALM || !s.wind.speed.is_finite() {
            self.phase = Phase::Direct;
            return direct;
        }
        let Some(points) = self.table.at(s.wind.speed) else {
            return direct;
        };
        let wind = s.wind.from;
        let mut event = None;

        if let Some(e) = self.check_irons(s, &points) {
            event = Some(e);
        }
        if let Phase::InIrons { tack, since } = self.phase {
            let heading_ref = wind + tack.sign() * (points.beat + BEAR_AWAY);
            let pointing = wrap_pi(s.heading - heading_ref).abs() < 2.0 * TURN_DONE;
            if pointing && s.surge > RECOVERED_FRACTION * points.beat_speed {
                self.phase = Phase::Beating { tack, upwind: true };
                self.slow_since = None;
                event = Some(SailEvent::Recovered {
                    seconds: s.t - since,
                });
            } else {
                if s.t - since > 2.0 * self.config.tack_time_max {
                    // The bow will not fall off this way: try the other.
                    self.phase = Phase::InIrons {
                        tack: tack.other(),
                        since: s.t,
                    };
                }
                return SailCourse {
                    heading_ref: crate::model::wrap_2pi(heading_ref),
                    phase: self.phase,
                    event,
                };
            }
        }

        let mark = s.position.bearing(&leg.to);
        let rel_mark = wrap_pi(mark - wind);
        // Within a beat or one of its turns the zone reaches to its edge; from outside, the
        // mark must be ZONE_HYSTERESIS inside it.
        let margin = |up: bool| {
            let inside = matches!(self.phase,
                Phase::Beating { upwind, .. } | Phase::Turning { upwind, .. } if upwind == up);
            if inside {
                0.0
            } else {
                ZONE_HYSTERESIS
            }
        };
        let zone_up = rel_mark.abs() < points.tack_limit - margin(true);
        let zone_down = matches!(points.run, Some((_, limit))
            if self.config.gybe_downwind && rel_mark.abs() > limit + margin(false));

        if let Phase::Turning { to, upwind, since } = self.phase {
            let heading_ref = self.course_on(to, upwind, &points, wind);
            if wrap_pi(s.heading - heading_ref).abs() < TURN_DONE {
                let seconds = s.t - since;
                self.stats.longest_turn_s = self.stats.longest_turn_s.max(seconds);
                self.phase = Phase::Beating { tack: to, upwind };
                event = event.or(Some(SailEvent::TurnDone { seconds }));
            } else if upwind && s.t - since > self.config.tack_time_max {
                self.enter_irons(s);
                return SailCourse {
                    heading_ref: s.heading,
                    phase: self.phase,
                    event: Some(SailEvent::InIrons),
                };
            } else {
                return SailCourse {
                    heading_ref: lead_toward(s.heading, heading_ref),
                    phase: self.phase,
                    event,
                };
            }
        }

        let upwind = if zone_up {
            Some(true)
        } else if zone_down {
            Some(false)
        } else {
            None
        };
        let Some(upwind) = upwind else {
            let sailable = self.sailable(los_heading, rel_mark, &points, wind);
            // Out of the zone while beating: the mark is fetched. On the other tack (past the
            // layline) that is a tack (or gybe) like any other, flown and timed as one.
            if let Phase::Beating { tack, upwind } = self.phase {
                if Tack::of_heading(sailable, wind) != tack {
                    return self.start_turn(s, tack.other(), upwind, &points);
                }
            }
            self.phase = Phase::Direct;
            return SailCourse {
                heading_ref: lead_toward(s.heading, sailable),
                phase: Phase::Direct,
                event,
            };
        };

        let tack = match self.phase {
            Phase::Beating { tack, upwind: u } if u == upwind => tack,
            _ => {
                let tack = Tack::of_heading(s.heading, wind);
                self.phase = Phase::Beating { tack, upwind };
                event = event.or(Some(SailEvent::StartedBeat { tack, upwind }));
                tack
            }
        };
        if self.at_corridor_edge(s, leg, tack, upwind, &points) {
            return self.start_turn(s, tack.other(), upwind, &points);
        }
        SailCourse {
            heading_ref: self.course_on(tack, upwind, &points, wind),
            phase: self.phase,
            event,
        }
    }

    /// The close-hauled (or best downwind) heading on `tack`.
    fn course_on(&self, tack: Tack, upwind: bool, points: &PointsOfSail, wind: f64) -> f64 {
        let angle = if upwind {
            points.beat
        } else {
            points.run.map(|r| r.0).unwrap_or(std::f64::consts::PI)
        };
        crate::model::wrap_2pi(wind + tack.sign() * angle)
    }

    /// Begins a tack (upwind) or gybe onto `to`.
    fn start_turn(
        &mut self,
        s: &Situation,
        to: Tack,
        upwind: bool,
        points: &PointsOfSail,
    ) -> SailCourse {
        self.phase = Phase::Turning {
            to,
            upwind,
            since: s.t,
        };
        if upwind {
            self.stats.tacks += 1;
        } else {
            self.stats.gybes += 1;
        }
        let course = self.course_on(to, upwind, points, s.wind.from);
        SailCourse {
            heading_ref: lead_toward(s.heading, course),
            phase: self.phase,
            event: Some(SailEvent::Turn { to, upwind }),
        }
    }

    /// True when the beat on `tack` has reached the corridor's edge (allowing for the turn).
    fn at_corridor_edge(
        &self,
        s: &Situation,
        leg: &Leg,
        tack: Tack,
        upwind: bool,
        points: &PointsOfSail,
    ) -> bool {
        if self.config.xtrack_max <= 0.0 {
            return false;
        }
        let pos = leg.locate(&s.position);
        let heading = self.course_on(tack, upwind, points, s.wind.from);
        let sideways = wrap_pi(heading - pos.course).sin();
        let lead =
            (s.surge.max(0.0) * sideways.abs() * TACK_LEAD_S).min(0.5 * self.config.xtrack_max);
        let edge = self.config.xtrack_max - lead;
        (sideways > 0.0 && pos.cross_track >= edge) || (sideways < 0.0 && pos.cross_track <= -edge)
    }

    /// The LOS heading, moved out of the zone it cannot be sailed in to the nearest sailable
    /// heading on the side the mark lies.
    fn sailable(&self, los: f64, rel_mark: f64, points: &PointsOfSail, wind: f64) -> f64 {
        let rel = wrap_pi(los - wind);
        let side = if rel_mark >= 0.0 { 1.0 } else { -1.0 };
        if rel.abs() < points.tack_limit {
            return crate::model::wrap_2pi(wind + side * points.tack_limit);
        }
        los
    }

    /// Watches for a boat stopped head to wind; returns the event when it is first found.
    fn check_irons(&mut self, s: &Situation, points: &PointsOfSail) -> Option<SailEvent> {
        if matches!(self.phase, Phase::InIrons { .. }) {
            return None;
        }
        // Stopped close-hauled is as stuck as stopped head to wind.
        let head_to_wind = wrap_pi(s.heading - s.wind.from).abs() < points.beat + 0.5 * BEAR_AWAY;
        if head_to_wind && s.surge < IRONS_SURGE {
            let since = *self.slow_since.get_or_insert(s.t);
            if s.t - since >= IRONS_TIME_S {
                self.enter_irons(s);
                return Some(SailEvent::InIrons);
            }
        } else {
            self.slow_since = None;
        }
        None
    }

    fn enter_irons(&mut self, s: &Situation) {
        self.stats.irons += 1;
        self.slow_since = None;
        self.phase = Phase::InIrons {
            tack: Tack::of_heading(s.heading, s.wind.from),
            since: s.t,
        };
    }
}

/// A reference at most TURN_LEAD ahead of `heading`, the short way toward `target`.
fn lead_toward(heading: f64, target: f64) -> f64 {
    let error = wrap_pi(target - heading);
    crate::model::wrap_2pi(heading + error.clamp(-TURN_LEAD, TURN_LEAD))
}

#[cfg(test)]
mod tests {
    use super::*;

    const BEAT: f64 = 0.75;

    fn config() -> SailingConfig {
        SailingConfig {
            no_go: 0.6,
            xtrack_max: 20.0,
            tack_time_max: 30.0,
            gybe_downwind: true,
            heel_max: None,
            enabled: true,
        }
    }

    /// Guidance on a polar with a 43 deg beat and (downwind) a 145 deg run, gybing beyond 155.
    fn guidance() -> SailingGuidance {
        let points = PointsOfSail {
            beat: BEAT,
            beat_speed: 2.0,
            tack_limit: BEAT,
            run: Some((145f64.to_radians(), 155f64.to_radians())),
        };
        SailingGuidance::with_points_of_sail(
            config(),
            PointsOfSailTable::fixed(Boat::fujin(), points),
        )
    }

    /// A leg 1 km north from the origin; the wind from `wind_deg` at 5 m/s.
    fn at(t: f64, north: f64, east: f64, heading_deg: f64, surge: f64, wind_deg: f64) -> Situation {
        Situation {
            t,
            position: Point::new(north, east),
            heading: heading_deg.to_radians(),
            surge,
            wind: TrueWind::from_degrees(5.0, wind_deg),
        }
    }

    fn north_leg(sign: f64) -> Leg {
        Leg {
            from: Point::new(0.0, 0.0),
            to: Point::new(sign * 1000.0, 0.0),
        }
    }

    fn deg(h: f64) -> f64 {
        h.to_degrees()
    }

    #[test]
    fn a_mark_upwind_is_beaten_to_on_the_tack_the_boat_is_on() {
        let mut g = guidance();
        // Heading 40, wind from the north: port tack (heading clockwise of the wind).
        let c = g.steer(&at(0.0, 0.0, 0.0, 40.0, 2.0, 0.0), &north_leg(1.0), 0.0);
        assert_eq!(
            c.phase,
            Phase::Beating {
                tack: Tack::Port,
                upwind: true
            }
        );
        assert!((deg(c.heading_ref) - deg(BEAT)).abs() < 1e-9);
        assert_eq!(
            c.event,
            Some(SailEvent::StartedBeat {
                tack: Tack::Port,
                upwind: true
            })
        );
    }

    #[test]
    fn it_tacks_before_the_corridor_edge_and_the_reference_leads_the_bow() {
        let mut g = guidance();
        let leg = north_leg(1.0);
        g.steer(&at(0.0, 0.0, 0.0, 43.0, 2.0, 0.0), &leg, 0.0);
        // 15 m right of the line heading away from it at 2 m/s: the 6 s lead (2 m/s x
        // sin 43 deg x 6 s = 8.2 m) puts the edge at 11.8 m, so it tacks now.
        let c = g.steer(&at(1.0, 50.0, 15.0, 43.0, 2.0, 0.0), &leg, 0.0);
        assert_eq!(
            c.event,
            Some(SailEvent::Turn {
                to: Tack::Starboard,
                upwind: true
            })
        );
        // The new course is 317 deg, but the reference runs 0.5 rad ahead of the bow.
        assert!((deg(wrap_pi(c.heading_ref - 43f64.to_radians())) + deg(TURN_LEAD)).abs() < 1e-9);
        // Round within 10 deg of 317: the tack is done, and how long it took is reported.
        let c = g.steer(&at(7.0, 55.0, 16.0, 320.0, 1.5, 0.0), &leg, 0.0);
        assert_eq!(c.event, Some(SailEvent::TurnDone { seconds: 6.0 }));
        assert_eq!(g.stats().tacks, 1);
        // 10 m left of the line and heading further left: not yet at the edge.
        let c = g.steer(&at(20.0, 70.0, -10.0, 317.0, 2.0, 0.0), &leg, 0.0);
        assert_eq!(c.event, None);
    }

    #[test]
    fn it_tacks_on_the_layline_and_then_sails_straight_at_the_mark() {
        let mut g = guidance();
        let leg = north_leg(1.0);
        g.steer(&at(0.0, 0.0, 0.0, 317.0, 2.0, 0.0), &leg, 0.0);
        // No corridor here: 200 m left of the line and 50 m short of the mark, which bears
        // 76 deg: the port tack (43 deg) fetches it.
        let mut g2 = SailingGuidance::with_points_of_sail(
            SailingConfig {
                xtrack_max: 0.0,
                ..config()
            },
            g.table.clone(),
        );
        g2.steer(&at(0.0, 900.0, -10.0, 317.0, 2.0, 0.0), &leg, 0.0);
        let c = g2.steer(&at(1.0, 950.0, -200.0, 317.0, 2.0, 0.0), &leg, 0.0);
        assert_eq!(
            c.event,
            Some(SailEvent::Turn {
                to: Tack::Port,
                upwind: true
            })
        );
        // Round on port: the tack is done and the boat heads for the mark directly.
        let c = g2.steer(&at(10.0, 952.0, -199.0, 43.0, 1.5, 0.0), &leg, 0.0);
        assert_eq!(c.event, Some(SailEvent::TurnDone { seconds: 9.0 }));
        assert_eq!(c.phase, Phase::Direct);
        assert_eq!(g2.stats().tacks, 1);
    }

    #[test]
    fn a_mark_near_the_tack_limit_starts_one_beat_not_one_after_another() {
        let mut g = guidance();
        // The mark 1 km away, its bearing swinging 1.5 deg either side of the 43 deg tack
        // limit as the boat moves (wind from the north): beat, fetch, beat, ...
        let beats = (0..40)
            .filter_map(|k| {
                let off = if k % 2 == 0 { -1.5 } else { 1.5 };
                let bearing = (deg(BEAT) + off).to_radians();
                let leg = Leg {
                    from: Point::new(0.0, 0.0),
                    to: Point::new(1000.0 * bearing.cos(), 1000.0 * bearing.sin()),
                };
                let situation = at(f64::from(k), 0.0, 0.0, 43.0, 2.0, 0.0);
                g.steer(&situation, &leg, bearing).event
            })
            .filter(|e| matches!(e, SailEvent::StartedBeat { .. }))
            .count();
        assert_eq!(beats, 0, "never ZONE_HYSTERESIS inside the zone: no beat");
        // Once well inside, one beat starts; the next swing out fetches the mark, and the
        // swings back in (less than ZONE_HYSTERESIS) start no other.
        let mut g = guidance();
        let mut started = 0;
        for k in 0..40 {
            let off = if k == 0 {
                -10.0
            } else if k % 2 == 0 {
                -1.5
            } else {
                1.5
            };
            let bearing = (deg(BEAT) + off).to_radians();
            let leg = Leg {
                from: Point::new(0.0, 0.0),
                to: Point::new(1000.0 * bearing.cos(), 1000.0 * bearing.sin()),
            };
            let c = g.steer(&at(f64::from(k), 0.0, 0.0, 33.0, 2.0, 0.0), &leg, bearing);
            if matches!(c.event, Some(SailEvent::StartedBeat { .. })) {
                started += 1;
            }
            if k % 2 == 1 {
                // Outside the zone on this swing: fetched, sailing straight at the mark.
                assert_eq!(c.phase, Phase::Direct, "period {k}");
            }
        }
        assert_eq!(started, 1);
    }

    #[test]
    fn a_heading_the_boat_cannot_sail_is_moved_to_the_tack_limit() {
        let mut g = guidance();
        // The mark bears 60 deg (outside the beat), but LOS asks for 20 deg, inside it.
        let leg = Leg {
            from: Point::new(0.0, 0.0),
            to: Point::new(500.0, 866.0),
        };
        let c = g.steer(&at(0.0, 0.0, 0.0, 60.0, 2.0, 0.0), &leg, 20f64.to_radians());
        assert_eq!(c.phase, Phase::Direct);
        assert!(
            (deg(c.heading_ref) - deg(BEAT)).abs() < 1e-9,
            "{}",
            deg(c.heading_ref)
        );
    }

    #[test]
    fn downwind_it_gybes_where_the_polar_says_it_pays() {
        let mut g = guidance();
        // Wind from the north, the mark 1 km south: dead downwind, beyond the 155 deg limit.
        let leg = north_leg(-1.0);
        let c = g.steer(&at(0.0, 0.0, 0.0, 145.0, 2.0, 0.0), &leg, PI_F);
        assert_eq!(
            c.phase,
            Phase::Beating {
                tack: Tack::Port,
                upwind: false
            }
        );
        assert!((deg(c.heading_ref) - 145.0).abs() < 1e-9);
        // Sailing south-east the boat moves left of a southward track: gybe at the edge.
        let c = g.steer(&at(1.0, -100.0, 19.0, 145.0, 2.0, 0.0), &leg, PI_F);
        assert_eq!(
            c.event,
            Some(SailEvent::Turn {
                to: Tack::Starboard,
                upwind: false
            })
        );
        assert_eq!(g.stats().gybes, 1);
    }

    const PI_F: f64 = std::f64::consts::PI;

    #[test]
    fn a_boat_stopped_head_to_wind_is_in_irons_and_bears_away() {
        let mut g = guidance();
        let leg = north_leg(1.0);
        let mut irons = None;
        for k in 0..20 {
            let c = g.steer(&at(k as f64, 0.0, 0.0, 5.0, 0.1, 0.0), &leg, 0.0);
            if c.event == Some(SailEvent::InIrons) {
                irons = Some(k);
            }
        }
        assert_eq!(irons, Some(8), "in irons after IRONS_TIME_S of no way");
        // Bearing away on the side the bow points (port): beat + 0.8 rad.
        let c = g.steer(&at(21.0, 0.0, 0.0, 5.0, 0.1, 0.0), &leg, 0.0);
        assert!((c.heading_ref - (BEAT + BEAR_AWAY)).abs() < 1e-9);
        // Moving again on that heading: recovered, beating on port.
        let c = g.steer(
            &at(40.0, 0.0, 0.0, deg(BEAT + BEAR_AWAY), 1.5, 0.0),
            &leg,
            0.0,
        );
        assert_eq!(c.event, Some(SailEvent::Recovered { seconds: 32.0 }));
        assert_eq!(g.stats().irons, 1);
    }

    #[test]
    fn switched_off_it_passes_the_los_heading_through() {
        let mut g = SailingGuidance::with_points_of_sail(
            SailingConfig {
                enabled: false,
                ..config()
            },
            guidance().table,
        );
        let c = g.steer(&at(0.0, 0.0, 0.0, 40.0, 2.0, 0.0), &north_leg(1.0), 0.1);
        assert_eq!((c.heading_ref, c.phase), (0.1, Phase::Direct));
    }
}
