//! The vehicle's brain as the ground station sees it: arming, ArduPilot Rover's modes, mission
//! execution and the sailboat behaviours of each mode, around the chosen controller. Pure: the
//! control loop hands it the time, the boat's state and fix, and the wind; it answers with
//! sail and rudder (or nothing, when the companion must not command) and what happened.
//!
//! Behaviours (ArduPilot Rover's, for a sailboat):
//! - MANUAL: the companion sends no servo commands (the pilot or the flight controller has them).
//! - HOLD: sail eased fully out, rudder centred.
//! - LOITER: sail back to the loiter point when the boat drifts beyond LOIT_RADIUS, then hold.
//! - AUTO: sail the mission's items from the current one; at the end, hold (mission COMPLETE).
//!   Do-commands, DO_JUMP, LOITER_TIME and NAV_DELAY as ArduPilot Rover executes them
//!   (see [`crate::protocol::mission_commands`]).
//! - RTL: sail home, then loiter there. GUIDED: sail to the DO_REPOSITION target, then loiter.
//! - Disarmed: no servo commands in any mode.

mod checkpoint;
mod course;
pub mod failsafe;
pub mod guard;
mod mode;

pub use checkpoint::Checkpoint;
pub use course::scenario_mission;
pub use mode::{Decision, Event, Mode, NavStatus, Progress};

use crate::control::{Controller, ControllerKind};
use crate::guidance::geo::GeoOrigin;
use crate::guidance::{Leg, Navigator, Phase, Point, SailingStats, Situation, WP_RADIUS};
use crate::model::{Boat, Input, State, TrueWind};
use crate::params::{ParamDef, ParamStore};
use crate::protocol::mission::{Mission, MissionItem};
use crate::protocol::mission_commands::{hold_on_arrival, hold_seconds, role, Role};
use crate::protocol::mission_sequence::{next_sailed, JumpCounts, StationHold};

use mavlink::dialects::ardupilotmega::MavCmd;

/// LOIT_RADIUS: how far a loitering boat may drift before it sails back.
pub const LOIT_RADIUS: ParamDef = ParamDef::real(
    "LOIT_RADIUS",
    20.0,
    1.0,
    1000.0,
    "m",
    "Loiter: distance from the loiter point beyond which the boat sails back",
);

/// The autopilot's parameters.
pub const AUTOPILOT_PARAMS: &[ParamDef] = &[LOIT_RADIUS];

/// Where the boat is being sent.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Target {
    leg: Leg,
    radius: f64,
}

/// The autopilot.
pub struct Autopilot {
    boat: Boat,
    params: ParamStore,
    kind: ControllerKind,
    controller: Box<dyn Controller>,
    nav: Navigator,
    armed: bool,
    mode: Mode,
    origin: Option<GeoOrigin>,
    mission: Mission,
    current: u16,
    progress: Progress,
    /// Target of the current mission item, RTL or GUIDED.
    target: Option<Target>,
    /// Point LOITER (and a finished RTL/GUIDED/loiter item) stays near, with whether it is
    /// sailing back to it now.
    loiter: Option<(Point, bool)>,
    /// Where the boat was when it began sailing back to the loiter point: the return leg's
    /// start, so a return that must beat has a line (and a corridor) to beat along.
    loiter_return_from: Option<Point>,
    guided: Option<Point>,
    position: Point,
    pending: Vec<Event>,
    /// The mission's opaque_id, so that a checkpoint names the mission it belongs to.
    mission_id: u32,
    /// Behind a flight controller: marks are reached when the flight controller says so (see
    /// [`Autopilot::leave_arrivals_to_the_fc`]), not by this autopilot's own rule.
    fc_sequences: bool,
    /// DO_JUMPs taken in this run of the mission.
    jumps: JumpCounts,
    /// The timed station hold AUTO is in, if any.
    hold: Option<StationHold>,
    /// What the sailing guidance was doing in the latest step (None: it steered nothing).
    sail_phase: Option<Phase>,
}

impl Autopilot {
    /// A disarmed autopilot in HOLD with no mission, flying the controller CTRL_TYPE selects.
    pub fn new(boat: Boat, params: ParamStore) -> Self {
        let kind = ControllerKind::from_params(&params);
        Self::with_controller(boat, params, kind)
    }

    /// As [`Autopilot::new`], flying `kind` whatever CTRL_TYPE says: the experiments name the
    /// controller of each run, and their parameter stores need not hold CTRL_TYPE at all.
    /// [`Autopilot::set_params`] goes back to CTRL_TYPE's choice.
    pub fn with_controller(boat: Boat, params: ParamStore, kind: ControllerKind) -> Self {
        let controller = kind.build(&boat, &params);
        let nav = Navigator::new(&boat, &params);
        Autopilot {
            boat,
            params,
            kind,
            controller,
            nav,
            armed: false,
            mode: Mode::Hold,
            origin: None,
            mission: Mission::default(),
            current: 1,
            progress: Progress::NoMission,
            target: None,
            loiter: None,
            loiter_return_from: None,
            guided: None,
            position: Point::default(),
            pending: Vec::new(),
            mission_id: Mission::default().opaque_id(),
            fc_sequences: false,
            jumps: JumpCounts::default(),
            hold: None,
            sail_phase: None,
        }
    }

    /// Behind a flight controller, whose sequencing is the one that counts: a mark the boat
    /// sails through (a waypoint without a hold, and the last item) is reached when the flight
    /// controller says so (MISSION_CURRENT moves on); until then the boat sails on along the
    /// leg, past the mark if need be. Turning at this autopilot's own radius would leave the
    /// boat up to a radius off the next leg's line, on a course the flight controller does not
    /// sail yet: on ArduPilot's SITL boat, whose S-curve target reaches a mark about 1.5 m from
    /// it, a turn at 10 m put the boat 7.5 m off a close-hauled leg that it could not point
    /// back to (results/ardupilot/SIDE_BY_SIDE.md, ct0_zoh). Items that hold or loiter still
    /// start their hold at this autopilot's radius.
    pub fn leave_arrivals_to_the_fc(&mut self, on: bool) {
        self.fc_sequences = on;
    }

    fn arrival_is_the_fcs(&self) -> bool {
        if !self.fc_sequences || self.mode != Mode::Auto {
            return false;
        }
        let last = next_sailed(
            &self.mission.items,
            self.current + 1,
            &mut self.jumps.clone(),
        )
        .is_none();
        let passes_through = self.item(self.current).is_some_and(|i| {
            i.command == MavCmd::MAV_CMD_NAV_WAYPOINT && hold_on_arrival(i.command, i.param1) == 0.0
        });
        last || passes_through
    }

    /// Replaces the parameters; the controller is rebuilt with them (its memory starts afresh).
    pub fn set_params(&mut self, params: ParamStore) {
        self.kind = ControllerKind::from_params(&params);
        self.controller = self.kind.build(&self.boat, &params);
        self.nav = Navigator::new(&self.boat, &params);
        self.params = params;
    }

    /// The parameters in force.
    pub fn params(&self) -> &ParamStore {
        &self.params
    }

    /// The controller flying the boat.
    pub fn controller_kind(&self) -> ControllerKind {
        self.kind
    }

    /// Periods the controller fell back to its baseline.
    pub fn fallbacks(&self) -> u64 {
        self.controller.fallback_count()
    }

    /// What the sailing guidance has done so far (tacks, gybes, irons).
    pub fn sailing_stats(&self) -> SailingStats {
        self.nav.stats()
    }

    /// What the sailing guidance was doing in the latest step (beating, in irons since when,
    /// ...); None when that step steered for nothing (disarmed in HOLD, no target).
    pub fn sail_phase(&self) -> Option<Phase> {
        self.sail_phase
    }

    /// Whether the companion may command the servos.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// The mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The mission item being sailed to.
    pub fn current_item(&self) -> u16 {
        self.current
    }

    /// Mission progress.
    pub fn progress(&self) -> Progress {
        self.progress
    }

    /// Home (the local frame's origin), rad, once known.
    pub fn home(&self) -> Option<GeoOrigin> {
        self.origin
    }

    /// Sets home; mission item positions are measured from it.
    pub fn set_home(&mut self, home: GeoOrigin) {
        self.origin = Some(home);
        self.target = None;
    }

    /// Arms or disarms. Arming needs a position fix (home known), unless forced.
    pub fn arm(&mut self, arm: bool, force: bool) -> Result<(), &'static str> {
        if arm && self.origin.is_none() && !force {
            return Err("no position fix yet");
        }
        if self.armed != arm {
            self.armed = arm;
            self.pending.push(Event::Armed(arm));
        }
        Ok(())
    }

    /// Changes mode; refused with the reason when the mode cannot be flown now.
    pub fn set_mode(&mut self, mode: Mode) -> Result<(), &'static str> {
        match mode {
            Mode::Auto if self.mission_items() == 0 => return Err("no mission loaded"),
            Mode::Rtl if self.origin.is_none() => return Err("home is not set"),
            _ => {}
        }
        if self.mode != mode {
            self.mode = mode;
            self.pending.push(Event::ModeChanged(mode));
        }
        self.loiter = None;
        if mode == Mode::Auto && matches!(self.progress, Progress::NotStarted | Progress::Complete)
        {
            self.current = self.current.max(1);
            if self.progress == Progress::Complete {
                self.current = 1;
                self.jumps = JumpCounts::default();
            }
        }
        if mode == Mode::Guided && self.guided.is_none() {
            self.guided = Some(self.position);
        }
        self.target = None;
        Ok(())
    }

    /// Installs a new mission (already validated by the mission protocol). Its home item, when
    /// it has a position, becomes home if none is set yet.
    pub fn set_mission(&mut self, mission: Mission) {
        if self.origin.is_none() {
            if let Some(h) = mission
                .items
                .first()
                .filter(|h| h.has_position() && (h.x != 0 || h.y != 0))
            {
                self.origin = Some(GeoOrigin::from_degrees(
                    f64::from(h.x) / 1e7,
                    f64::from(h.y) / 1e7,
                ));
            }
        }
        self.mission_id = mission.opaque_id();
        self.mission = mission;
        self.progress = if self.mission_items() == 0 {
            Progress::NoMission
        } else {
            Progress::NotStarted
        };
        self.current = 1;
        self.target = None;
        self.jumps = JumpCounts::default();
        if self.mode == Mode::Auto {
            if self.mission_items() == 0 {
                self.mode = Mode::Hold;
                self.pending.push(Event::ModeChanged(Mode::Hold));
            } else {
                self.progress = Progress::Active;
            }
        }
    }

    /// Makes `seq` the current mission item (MISSION_SET_CURRENT, DO_SET_MISSION_CURRENT).
    pub fn set_current(&mut self, seq: u16) -> Result<(), &'static str> {
        if seq == 0 || usize::from(seq) > self.mission_items() {
            return Err("no such mission item");
        }
        self.current = seq;
        if self.progress == Progress::Complete {
            self.progress = Progress::NotStarted;
        }
        self.target = None;
        // The new item starts now, as ArduPilot's set_current_cmd starts it: a station held
        // for the old one is let go.
        if self.mode == Mode::Auto {
            self.loiter = None;
        }
        Ok(())
    }

    /// DO_SET_MISSION_CURRENT and MISSION_SET_CURRENT, after the mission server accepted
    /// `seq`: as [`Autopilot::set_current`]; with `reset` (param 2 = 1, or seq 0) the mission
    /// also starts over from `seq`, as ArduPilot's AP_Mission resets its progress there: a paused
    /// or completed mission becomes not started (AUTO then runs it from `seq`) and a loiter item
    /// being held is let go; the DO_JUMP counts start afresh, as AP_Mission's do.
    pub fn set_current_item(&mut self, seq: u16, reset: bool) -> Result<(), &'static str> {
        self.set_current(seq)?;
        if reset {
            self.jumps = JumpCounts::default();
            if matches!(self.progress, Progress::Paused | Progress::Complete) {
                self.progress = Progress::NotStarted;
            }
            if self.mode == Mode::Auto {
                self.loiter = None;
            }
        }
        Ok(())
    }

    /// DO_REPOSITION: the GUIDED target, switching to GUIDED only when `change_mode` (param 2's
    /// MAV_DO_REPOSITION_FLAGS_CHANGE_MODE) allows it, as ArduPilot Rover does.
    pub fn reposition(
        &mut self,
        lat_e7: i32,
        lon_e7: i32,
        change_mode: bool,
    ) -> Result<(), &'static str> {
        if !change_mode && self.mode != Mode::Guided {
            return Err("not in GUIDED and param 2 does not allow a mode change");
        }
        self.set_guided_target(lat_e7, lon_e7)
    }

    /// Sends the boat to a point in GUIDED (DO_REPOSITION, SET_POSITION_TARGET_GLOBAL_INT).
    pub fn set_guided_target(&mut self, lat_e7: i32, lon_e7: i32) -> Result<(), &'static str> {
        let origin = self.origin.ok_or("home is not set")?;
        let (north, east) = origin.to_local_e7(lat_e7, lon_e7);
        self.guided = Some(Point::new(north, east));
        if self.mode != Mode::Guided {
            self.mode = Mode::Guided;
            self.pending.push(Event::ModeChanged(Mode::Guided));
        }
        self.target = None;
        self.loiter = None;
        Ok(())
    }

    fn mission_items(&self) -> usize {
        self.mission.items.len().saturating_sub(1)
    }

    fn item(&self, seq: u16) -> Option<&MissionItem> {
        self.mission.items.get(usize::from(seq))
    }

    fn local(&self, lat_e7: i32, lon_e7: i32) -> Option<Point> {
        self.origin.map(|o| {
            let (n, e) = o.to_local_e7(lat_e7, lon_e7);
            Point::new(n, e)
        })
    }

    fn wp_radius(&self) -> f64 {
        self.params.read(&WP_RADIUS)
    }

    /// Sets `target` for the current mode and item, from the boat's present position (so it
    /// runs in `step`, once the position is known; requests only clear the old target).
    fn retarget(&mut self) {
        if self.target.is_some() || self.loiter.is_some() {
            return;
        }
        let from = self.position;
        let radius = self.wp_radius();
        self.target = match self.mode {
            Mode::Auto if self.progress != Progress::Complete => {
                self.start_item(self.current, from)
            }
            Mode::Rtl => self.origin.map(|_| Target {
                leg: Leg {
                    from,
                    to: Point::new(0.0, 0.0),
                },
                radius,
            }),
            Mode::Guided => self.guided.map(|to| Target {
                leg: Leg { from, to },
                radius,
            }),
            _ => None,
        };
        if self.mode == Mode::Loiter {
            self.loiter = Some((from, false));
        }
    }

    fn mission_target(&self, from: Point) -> Option<Target> {
        let item = self.item(self.current)?;
        let radius = if item.param2 > 0.0 {
            f64::from(item.param2)
        } else {
            self.wp_radius()
        };
        let to = if item.command == MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH {
            Point::new(0.0, 0.0)
        } else if (item.x, item.y) == (0, 0) {
            // No location means "here", as ArduPilot's Location::sanitize has it.
            from
        } else {
            self.local(item.x, item.y)?
        };
        // The leg starts at the previous item sailed to when there is one, as in ArduPilot
        // (do-commands between them do not count).
        let prev = (1..self.current)
            .rev()
            .filter_map(|s| self.item(s))
            .find(|p| role(p.command).is_some_and(Role::is_sailed))
            .filter(|p| p.has_position() && (p.x, p.y) != (0, 0))
            .and_then(|p| self.local(p.x, p.y));
        Some(Target {
            leg: Leg {
                from: prev.unwrap_or(from),
                to,
            },
            radius,
        })
    }

    /// One control period: where the boat is (`lat`, `lon` in rad), how it moves, the wind.
    pub fn step(&mut self, t: f64, state: &State, lat: f64, lon: f64, wind: &TrueWind) -> Decision {
        if self.origin.is_none() {
            self.origin = Some(GeoOrigin { lat, lon });
        }
        if let Some(o) = self.origin {
            let (n, e) = o.to_local(lat, lon);
            self.position = Point::new(n, e);
        }
        if self.mode == Mode::Auto && self.progress == Progress::NotStarted {
            self.progress = Progress::Active;
        }
        if self.mode != Mode::Auto && self.progress == Progress::Active {
            self.progress = Progress::Paused;
        }
        if self.mode == Mode::Auto && self.progress == Progress::Paused {
            self.progress = Progress::Active;
        }
        self.end_hold(t);
        self.retarget();
        self.sail_phase = None;
        let situation = Situation {
            t,
            position: self.position,
            heading: state.heading,
            surge: state.surge,
            wind: *wind,
        };
        let mut nav = None;
        let mut heading_ref = None;
        // Arriving hands over to the next item within the same period, so the period a mark is
        // reached already steers for the next one; the bound stops a mission of coincident
        // points from spinning.
        for _ in 0..=self.mission.items.len() {
            let Some(target) = self.target else { break };
            let pos = target.leg.locate(&self.position);
            let distance = self.position.distance(&target.leg.to);
            let arrived = crate::guidance::reached(&target.leg, &self.position, target.radius);
            if arrived && !self.arrival_is_the_fcs() {
                self.arrive();
                continue;
            }
            let h = self.steer_along(&situation, &target.leg);
            heading_ref = Some(h);
            nav = Some(NavStatus {
                heading_ref: h,
                target_bearing: self.position.bearing(&target.leg.to),
                distance,
                cross_track: pos.cross_track,
            });
            break;
        }
        if heading_ref.is_none() {
            if let Some((point, returning)) = self.loiter {
                let distance = self.position.distance(&point);
                let back = if returning {
                    distance > self.wp_radius()
                } else {
                    distance > self.params.read(&LOIT_RADIUS)
                };
                self.loiter = Some((point, back));
                if !back {
                    self.loiter_return_from = None;
                }
                if back {
                    let from = *self.loiter_return_from.get_or_insert(self.position);
                    let leg = Leg { from, to: point };
                    let h = self.steer_along(&situation, &leg);
                    heading_ref = Some(h);
                    nav = Some(NavStatus {
                        heading_ref: h,
                        target_bearing: h,
                        distance,
                        cross_track: 0.0,
                    });
                }
            }
        }
        let mut events = std::mem::take(&mut self.pending);
        let input = if !self.armed || self.mode == Mode::Manual {
            None
        } else if let Some(h) = heading_ref {
            let local = State {
                north: self.position.north,
                east: self.position.east,
                ..*state
            };
            let cmd = self.controller.command(t, &local, wind, h);
            if cmd.fallback {
                events.push(Event::Fallback);
            }
            Some(cmd.input)
        } else {
            Some(self.hold_input())
        };
        events.append(&mut self.pending);
        Decision { input, nav, events }
    }

    /// What to command when steering is impossible (stale data): HOLD's input, or nothing when
    /// disarmed or in MANUAL.
    pub fn safe_input(&self) -> Option<Input> {
        (self.armed && self.mode != Mode::Manual).then(|| self.hold_input())
    }

    /// HOLD: sail eased fully out, rudder centred.
    fn hold_input(&self) -> Input {
        Input {
            sail: self.params.read_deg(&crate::control::SAIL_ANGLE_MAX),
            rudder: 0.0,
        }
        .clamped(&self.boat)
    }

    /// The heading to steer along `leg`; a tack or gybe the sailing guidance starts is an event.
    fn steer_along(&mut self, situation: &Situation, leg: &Leg) -> f64 {
        let n = self.nav.steer(situation, leg);
        self.sail_phase = Some(n.course.phase);
        if let Some(e) = n.course.event {
            self.pending.push(Event::Sail(e));
        }
        n.heading_ref
    }

    /// The current target was reached: advance the mission or start loitering.
    fn arrive(&mut self) {
        let Some(target) = self.target.take() else {
            return;
        };
        match self.mode {
            Mode::Auto => {
                let seq = self.current;
                let loiter_item = self
                    .item(seq)
                    .map(|i| i.command == MavCmd::MAV_CMD_NAV_LOITER_UNLIM)
                    .unwrap_or(false);
                let hold = self
                    .item(seq)
                    .map_or(0.0, |i| hold_on_arrival(i.command, i.param1));
                // A timed hold is reached when it is over, as ArduPilot's verify_nav_wp.
                if hold > 0.0 {
                    self.start_hold(seq, hold, target.leg.to);
                    return;
                }
                self.pending.push(Event::ItemReached(seq));
                if loiter_item {
                    self.loiter = Some((target.leg.to, false));
                } else {
                    self.target = self.start_item(seq + 1, self.position);
                }
            }
            Mode::Rtl | Mode::Guided => {
                self.pending.push(Event::Arrived);
                self.loiter = Some((target.leg.to, false));
            }
            _ => {}
        }
    }

    /// AUTO moves on to the first item at or after `first` that it sails or waits at (passing
    /// do-commands, following DO_JUMPs), and returns where to sail; a NAV_DELAY holds station
    /// where the boat is instead, and past the last item the mission is complete.
    fn start_item(&mut self, first: u16, from: Point) -> Option<Target> {
        let Some(seq) = next_sailed(&self.mission.items, first, &mut self.jumps) else {
            self.progress = Progress::Complete;
            self.pending.push(Event::MissionComplete);
            return None;
        };
        if seq != self.current {
            self.current = seq;
            self.pending.push(Event::CurrentItem(seq));
        }
        let item = self.item(seq)?;
        if role(item.command) == Some(Role::Delay) {
            let seconds = hold_seconds(item.param1);
            self.start_hold(seq, seconds, from);
            return None;
        }
        self.mission_target(from)
    }

    /// Holds station at `point` for `seconds` as item `seq` (LOITER's behaviour meanwhile).
    fn start_hold(&mut self, seq: u16, seconds: f64, point: Point) {
        self.loiter = Some((point, false));
        self.hold = Some(StationHold::new(seq, seconds));
        self.pending.push(Event::Holding { seq, seconds });
    }

    /// A timed hold whose time is up lets the mission go on; one that no longer applies (the
    /// mode or the item changed, which let the station go) is dropped.
    fn end_hold(&mut self, t: f64) {
        let Some(hold) = self.hold.as_mut() else {
            return;
        };
        if self.mode != Mode::Auto || self.loiter.is_none() || hold.seq != self.current {
            self.hold = None;
            return;
        }
        if hold.is_over(t) {
            let seq = hold.seq;
            self.hold = None;
            self.loiter = None;
            self.loiter_return_from = None;
            self.pending.push(Event::ItemReached(seq));
            self.target = self.start_item(seq + 1, self.position);
        }
    }
}

#[cfg(test)]
mod tests;
