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

pub mod failsafe;

use crate::control::{Controller, ControllerKind};
use crate::guidance::geo::GeoOrigin;
use crate::guidance::{Leg, Navigator, Point, SailEvent, Situation, WP_RADIUS};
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

/// ArduPilot Rover's flight modes (the numbers are its `custom_mode` values).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// 0: the companion does not command.
    Manual,
    /// 4: sail eased, rudder centred.
    Hold,
    /// 5: stay near a point.
    Loiter,
    /// 10: sail the mission.
    Auto,
    /// 11: return to launch.
    Rtl,
    /// 15: sail to a commanded point.
    Guided,
}

impl Mode {
    /// Rover's custom_mode number.
    pub fn number(self) -> u32 {
        match self {
            Mode::Manual => 0,
            Mode::Hold => 4,
            Mode::Loiter => 5,
            Mode::Auto => 10,
            Mode::Rtl => 11,
            Mode::Guided => 15,
        }
    }

    /// The mode with Rover's number `n`, if this companion flies it.
    pub fn from_number(n: u32) -> Option<Mode> {
        [
            Mode::Manual,
            Mode::Hold,
            Mode::Loiter,
            Mode::Auto,
            Mode::Rtl,
            Mode::Guided,
        ]
        .into_iter()
        .find(|m| m.number() == n)
    }

    /// Upper-case name, as ground stations print it.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Manual => "MANUAL",
            Mode::Hold => "HOLD",
            Mode::Loiter => "LOITER",
            Mode::Auto => "AUTO",
            Mode::Rtl => "RTL",
            Mode::Guided => "GUIDED",
        }
    }
}

/// What happened during a step or a request, for STATUSTEXT, MISSION_ITEM_REACHED and logs.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// The mode changed.
    ModeChanged(Mode),
    /// Armed (true) or disarmed.
    Armed(bool),
    /// Mission item `seq` was reached.
    ItemReached(u16),
    /// The mission's current item moved to `seq`.
    CurrentItem(u16),
    /// The last mission item is done.
    MissionComplete,
    /// AUTO holds station at item `seq` for `seconds` (LOITER_TIME, a waypoint's hold time,
    /// NAV_DELAY) before going on.
    Holding {
        /// The item.
        seq: u16,
        /// How long, s.
        seconds: f64,
    },
    /// RTL or GUIDED arrived at its target.
    Arrived,
    /// The controller fell back to its baseline this period.
    Fallback,
    /// The sailing guidance tacked, gybed, or found the boat in irons.
    Sail(SailEvent),
}

/// Mission progress, as MISSION_CURRENT reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// No mission loaded.
    NoMission,
    /// A mission is loaded but not started.
    NotStarted,
    /// AUTO is sailing it.
    Active,
    /// Started, but the mode is not AUTO.
    Paused,
    /// Every item done.
    Complete,
}

/// What the navigator steers for this period, for NAV_CONTROLLER_OUTPUT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavStatus {
    /// Heading asked of the controller, rad.
    pub heading_ref: f64,
    /// Bearing to the target, rad.
    pub target_bearing: f64,
    /// Distance to the target, m.
    pub distance: f64,
    /// Cross-track error from the leg, m (positive = right of it).
    pub cross_track: f64,
}

/// One step's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// Sail and rudder to command, or None to command nothing.
    pub input: Option<Input>,
    /// Navigation, when steering for a target.
    pub nav: Option<NavStatus>,
    /// Events, oldest first.
    pub events: Vec<Event>,
}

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
    /// Behind a flight controller: the last item is reached when the flight controller says
    /// so (its radius and its finish line), not by this autopilot's own rule.
    fc_ends_mission: bool,
    /// DO_JUMPs taken in this run of the mission.
    jumps: JumpCounts,
    /// The timed station hold AUTO is in, if any.
    hold: Option<StationHold>,
}

/// What a restart needs to carry on where the autopilot was: the state directory keeps the
/// last one (see [`super::resume`]) and [`Autopilot::restore`] takes it back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Checkpoint {
    /// Whether it was armed.
    pub armed: bool,
    /// The mode.
    pub mode: Mode,
    /// The mission item being sailed to.
    pub current: u16,
    /// Mission progress.
    pub progress: Progress,
    /// The opaque_id of the mission `current` refers to.
    pub mission_id: u32,
    /// Home, the local frame's origin (positions below are measured from it).
    pub home: Option<GeoOrigin>,
    /// The GUIDED target, local frame.
    pub guided: Option<Point>,
    /// The point being loitered at (LOITER, or after RTL, GUIDED or a loiter item), local frame.
    pub loiter: Option<Point>,
}

impl Autopilot {
    /// A disarmed autopilot in HOLD with no mission, flying the controller CTRL_TYPE selects.
    pub fn new(boat: Boat, params: ParamStore) -> Self {
        let kind = ControllerKind::from_params(&params);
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
            fc_ends_mission: false,
            jumps: JumpCounts::default(),
            hold: None,
        }
    }

    /// Behind a flight controller, whose sequencing is the one that counts: on the last item
    /// the boat sails on along the leg, past the mark, until the flight controller's own rule
    /// (inside its WP_RADIUS, or past the finish line) ends the mission. Stopping at this
    /// autopilot's radius would leave the boat short of the flight controller's.
    pub fn leave_the_last_arrival_to_the_fc(&mut self, on: bool) {
        self.fc_ends_mission = on;
    }

    fn last_item_is_the_fcs(&self) -> bool {
        self.fc_ends_mission
            && self.mode == Mode::Auto
            && next_sailed(
                &self.mission.items,
                self.current + 1,
                &mut self.jumps.clone(),
            )
            .is_none()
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

    /// Where the autopilot is now, for the state directory.
    pub fn checkpoint(&self) -> Checkpoint {
        Checkpoint {
            armed: self.armed,
            mode: self.mode,
            current: self.current,
            progress: self.progress,
            mission_id: self.mission_id,
            home: self.origin,
            guided: self.guided,
            loiter: self.loiter.map(|(p, _)| p),
        }
    }

    /// Carries on from `cp` after a restart, with the mission already installed: armed, mode,
    /// home and targets as they were, and the current item when `cp` belongs to this mission.
    /// Refused with the reason, changing nothing, when AUTO's mission is not the one `cp` was
    /// sailing, its item is not in it, or the mode lacks what it steers for.
    pub fn restore(&mut self, cp: &Checkpoint) -> Result<(), String> {
        let items = self.mission_items();
        let same_mission = cp.mission_id == self.mission_id;
        if cp.mode == Mode::Auto && items == 0 {
            return Err("no mission".into());
        }
        if cp.mode == Mode::Auto && !same_mission {
            return Err("the mission changed".into());
        }
        if same_mission && items > 0 && (cp.current == 0 || usize::from(cp.current) > items) {
            return Err(format!("mission has {items} items"));
        }
        let home = cp.home.or(self.origin);
        if matches!(cp.mode, Mode::Rtl | Mode::Guided) && home.is_none() {
            return Err("home is not known".into());
        }
        if cp.mode == Mode::Guided && cp.guided.is_none() {
            return Err("no GUIDED target".into());
        }
        self.origin = home;
        // Another mission (only RTL, LOITER and GUIDED get here with one) starts at its item 1.
        if same_mission && items > 0 {
            self.current = cp.current;
            self.progress = match cp.progress {
                Progress::NoMission => Progress::NotStarted,
                p => p,
            };
            self.pending.push(Event::CurrentItem(cp.current));
        }
        self.guided = cp.guided;
        self.loiter = cp.loiter.map(|p| (p, false));
        self.target = None;
        if self.armed != cp.armed {
            self.armed = cp.armed;
            self.pending.push(Event::Armed(cp.armed));
        }
        if self.mode != cp.mode {
            self.mode = cp.mode;
            self.pending.push(Event::ModeChanged(cp.mode));
        }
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
        let situation = Situation {
            t,
            position: self.position,
            heading: state.heading,
            surge: state.surge,
            wind: *wind,
        };
        let mut nav = None;
        let mut heading_ref = None;
        // Arriving hands over to the next item within the same period, as the experiment's
        // waypoint tracker does; the bound stops a mission of coincident points from spinning.
        for _ in 0..=self.mission.items.len() {
            let Some(target) = self.target else { break };
            let pos = target.leg.locate(&self.position);
            let distance = self.position.distance(&target.leg.to);
            let arrived = crate::guidance::reached(&target.leg, &self.position, target.radius);
            if arrived && !self.last_item_is_the_fcs() {
                self.arrive();
                continue;
            }
            let n = self.nav.steer(&situation, &target.leg);
            if let Some(e) = n.course.event {
                self.pending.push(Event::Sail(e));
            }
            let h = n.heading_ref;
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
                    let n = self.nav.steer(&situation, &leg);
                    if let Some(e) = n.course.event {
                        self.pending.push(Event::Sail(e));
                    }
                    let h = n.heading_ref;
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
mod tests {
    use super::*;
    use crate::guidance::geo::to_deg_e7;
    use crate::model::rk4_step;
    use mavlink::dialects::ardupilotmega::MavFrame;

    const HOME: (f64, f64) = (36.0664, 120.37);

    fn origin() -> GeoOrigin {
        GeoOrigin::from_degrees(HOME.0, HOME.1)
    }

    fn item(seq: u16, command: MavCmd, north: f64, east: f64) -> MissionItem {
        let (lat, lon) = origin().to_global(north, east);
        let mut it = MissionItem::waypoint(seq, to_deg_e7(lat), to_deg_e7(lon));
        it.command = command;
        it.frame = MavFrame::MAV_FRAME_GLOBAL;
        it
    }

    /// The paper's four points as a mission, with home at the origin.
    fn four_point() -> Mission {
        let wp = MavCmd::MAV_CMD_NAV_WAYPOINT;
        Mission::new(vec![
            item(0, wp, 0.0, 0.0),
            item(1, wp, 100.0, 100.0),
            item(2, wp, 200.0, 0.0),
            item(3, wp, 100.0, -100.0),
            item(4, wp, 0.0, 0.0),
        ])
    }

    fn autopilot() -> Autopilot {
        Autopilot::new(Boat::fujin(), crate::default_params())
    }

    /// One control period of the log: time, the boat before the step, the decision.
    type Period = (f64, State, Decision);

    /// Sails the model under the autopilot for `duration` s, one entry per control period.
    fn sail(ap: &mut Autopilot, start: State, wind: TrueWind, duration: f64) -> Vec<Period> {
        let boat = Boat::fujin();
        let (mut s, mut log) = (start, Vec::new());
        let mut input = Input::default();
        for k in 0..(duration / 0.5) as usize {
            let t = k as f64 * 0.5;
            let (lat, lon) = origin().to_global(s.north, s.east);
            let d = ap.step(t, &s, lat, lon, &wind);
            if let Some(u) = d.input {
                input = u;
            }
            log.push((t, s, d));
            for _ in 0..25 {
                s = rk4_step(&boat, &s, &input, &wind, 0.02);
            }
        }
        log
    }

    fn events(log: &[Period]) -> Vec<(f64, State, Event)> {
        log.iter()
            .flat_map(|(t, s, d)| d.events.iter().map(move |e| (*t, *s, e.clone())))
            .collect()
    }

    /// Where the boat was when RTL or GUIDED declared its arrival.
    fn arrival(log: &[Period]) -> State {
        events(log)
            .into_iter()
            .find(|(_, _, e)| *e == Event::Arrived)
            .map(|(_, s, _)| s)
            .expect("arrives")
    }

    fn reached(log: &[Period]) -> Vec<u16> {
        events(log)
            .into_iter()
            .filter_map(|(_, _, e)| {
                if let Event::ItemReached(s) = e {
                    Some(s)
                } else {
                    None
                }
            })
            .collect()
    }

    #[test]
    fn auto_sails_the_four_point_mission_in_order_and_then_holds() {
        let mut ap = autopilot();
        ap.set_mission(four_point());
        assert_eq!(ap.progress(), Progress::NotStarted);
        ap.arm(true, false).expect("home came from the mission");
        ap.set_mode(Mode::Auto).expect("mission loaded");
        let start = State {
            heading: 315f64.to_radians(),
            surge: 2.0,
            ..Default::default()
        };
        let log = sail(&mut ap, start, TrueWind::from_degrees(3.0, 270.0), 450.0);
        assert_eq!(reached(&log), vec![1, 2, 3, 4]);
        let (_, at_end, _) = events(&log)
            .into_iter()
            .find(|(_, _, e)| *e == Event::MissionComplete)
            .expect("completes");
        assert!(
            at_end.north.hypot(at_end.east) <= 10.5,
            "completes at home: {at_end:?}"
        );
        assert_eq!(ap.progress(), Progress::Complete);
        // After completion: HOLD behaviour, sail fully out and rudder centred.
        let last = log
            .last()
            .and_then(|(_, _, d)| d.input)
            .expect("armed: commands");
        assert!((last.sail.to_degrees() - 90.0).abs() < 1e-9 && last.rudder == 0.0);
    }

    #[test]
    fn disarmed_or_manual_commands_nothing_and_auto_needs_a_mission() {
        let mut ap = autopilot();
        assert_eq!(ap.set_mode(Mode::Auto), Err("no mission loaded"));
        let s = State {
            surge: 2.0,
            ..Default::default()
        };
        let (lat, lon) = origin().to_global(0.0, 0.0);
        assert_eq!(
            ap.step(0.0, &s, lat, lon, &TrueWind::default()).input,
            None,
            "disarmed"
        );
        ap.arm(true, false).expect("the first step set home");
        ap.set_mode(Mode::Manual).expect("manual");
        let d = ap.step(0.5, &s, lat, lon, &TrueWind::default());
        assert_eq!(d.input, None, "manual");
        assert_eq!(
            d.events,
            vec![Event::Armed(true), Event::ModeChanged(Mode::Manual)]
        );
        ap.set_mode(Mode::Hold).expect("hold");
        let d = ap.step(1.0, &s, lat, lon, &TrueWind::default());
        assert_eq!(
            d.input.map(|u| (u.sail.to_degrees().round(), u.rudder)),
            Some((90.0, 0.0))
        );
        assert_eq!(d.events, vec![Event::ModeChanged(Mode::Hold)]);
    }

    #[test]
    fn arming_needs_a_fix_unless_forced() {
        let mut ap = autopilot();
        assert_eq!(ap.arm(true, false), Err("no position fix yet"));
        assert!(ap.arm(true, true).is_ok() && ap.armed());
    }

    #[test]
    fn rtl_sails_home() {
        let mut ap = autopilot();
        ap.set_home(origin());
        ap.arm(true, false).expect("home set");
        ap.set_mode(Mode::Rtl).expect("home known");
        let start = State {
            north: 120.0,
            east: 60.0,
            heading: 200f64.to_radians(),
            surge: 2.0,
            ..Default::default()
        };
        let log = sail(&mut ap, start, TrueWind::from_degrees(4.0, 90.0), 300.0);
        let at = arrival(&log);
        assert!(at.north.hypot(at.east) <= 10.5, "{at:?}");
    }

    #[test]
    fn a_loitering_boat_blown_downwind_beats_back_to_its_point() {
        let mut ap = autopilot();
        ap.set_home(origin());
        ap.arm(true, false).expect("home set");
        // Loiter at the origin; the boat is 60 m downwind of it (wind from the north), past
        // LOIT_RADIUS, and must beat back.
        ap.set_mode(Mode::Loiter).expect("loiter");
        let at_start = State {
            heading: 45f64.to_radians(),
            surge: 2.0,
            ..Default::default()
        };
        // The first period fixes the loiter point where the boat is; then it is blown away.
        let (lat, lon) = origin().to_global(0.0, 0.0);
        ap.step(0.0, &at_start, lat, lon, &TrueWind::from_degrees(5.0, 0.0));
        let start = State {
            north: -60.0,
            ..at_start
        };
        let log = sail(&mut ap, start, TrueWind::from_degrees(5.0, 0.0), 300.0);
        let tacks = events(&log)
            .iter()
            .filter(|(_, _, e)| matches!(e, Event::Sail(SailEvent::Turn { upwind: true, .. })))
            .count();
        let closest = log
            .iter()
            .map(|(_, s, _)| s.north.hypot(s.east))
            .fold(f64::MAX, f64::min);
        assert!(closest <= 10.5, "closest {closest:.1} m, {tacks} tacks");
        assert!(tacks >= 1, "a dead beat back needs a tack");
        // Along the return leg (due north) the beat stays inside the corridor.
        let widest = log
            .iter()
            .take_while(|(_, s, _)| s.north.hypot(s.east) > 10.5)
            .map(|(_, s, _)| s.east.abs())
            .fold(0.0, f64::max);
        assert!(widest <= 25.0, "{widest:.1} m off the return line");
    }

    #[test]
    fn guided_goes_to_the_commanded_point() {
        let mut ap = autopilot();
        ap.set_home(origin());
        ap.arm(true, false).expect("armed");
        let (lat, lon) = origin().to_global(-80.0, 80.0);
        ap.set_guided_target(to_deg_e7(lat), to_deg_e7(lon))
            .expect("home known");
        assert_eq!(ap.mode(), Mode::Guided);
        let start = State {
            heading: 135f64.to_radians(),
            surge: 2.0,
            ..Default::default()
        };
        let log = sail(&mut ap, start, TrueWind::from_degrees(4.0, 45.0), 200.0);
        let at = arrival(&log);
        assert!((at.north + 80.0).hypot(at.east - 80.0) <= 10.5, "{at:?}");
    }

    #[test]
    fn a_reset_starts_a_paused_mission_over_from_the_item() {
        let mut ap = autopilot();
        ap.set_mission(four_point());
        ap.arm(true, false).expect("home from the mission");
        ap.set_mode(Mode::Auto).expect("mission loaded");
        let s = State::default();
        let (lat, lon) = origin().to_global(0.0, 0.0);
        ap.step(0.0, &s, lat, lon, &TrueWind::default());
        assert_eq!(ap.progress(), Progress::Active);
        ap.set_mode(Mode::Hold).expect("hold");
        ap.step(0.5, &s, lat, lon, &TrueWind::default());
        assert_eq!(ap.progress(), Progress::Paused);
        ap.set_current_item(3, false).expect("exists");
        assert_eq!((ap.current_item(), ap.progress()), (3, Progress::Paused));
        ap.set_current_item(2, true).expect("exists");
        assert_eq!(
            (ap.current_item(), ap.progress()),
            (2, Progress::NotStarted)
        );
        assert!(ap.set_current_item(9, true).is_err());
    }

    #[test]
    fn reposition_switches_to_guided_only_when_allowed() {
        let mut ap = autopilot();
        ap.set_home(origin());
        let (lat, lon) = origin().to_global(50.0, 0.0);
        let (lat, lon) = (to_deg_e7(lat), to_deg_e7(lon));
        assert!(ap.reposition(lat, lon, false).is_err());
        assert_eq!(ap.mode(), Mode::Hold);
        ap.reposition(lat, lon, true).expect("allowed");
        assert_eq!(ap.mode(), Mode::Guided);
        ap.reposition(lat, lon, false).expect("already GUIDED");
    }

    /// A mission item without a location (do-commands, delays, jumps).
    fn command(seq: u16, command: MavCmd, param1: f32, param2: f32) -> MissionItem {
        MissionItem {
            param1,
            param2,
            x: 0,
            y: 0,
            frame: MavFrame::MAV_FRAME_MISSION,
            ..item(seq, command, 0.0, 0.0)
        }
    }

    fn armed_in_auto(mission: Mission) -> Autopilot {
        let mut ap = autopilot();
        ap.set_mission(mission);
        ap.arm(true, false).expect("home from the mission");
        ap.set_mode(Mode::Auto).expect("mission loaded");
        ap
    }

    /// Heading north at 2 m/s, wind 3 m/s from the west: north-south legs are beam reaches.
    fn reaching(ap: &mut Autopilot, duration: f64) -> Vec<Period> {
        let start = State {
            surge: 2.0,
            ..Default::default()
        };
        sail(ap, start, TrueWind::from_degrees(3.0, 270.0), duration)
    }

    #[test]
    fn do_commands_are_passed_and_a_jump_repeats_its_loop_as_ardupilot_counts() {
        let wp = MavCmd::MAV_CMD_NAV_WAYPOINT;
        let mut ap = armed_in_auto(Mission::new(vec![
            item(0, wp, 0.0, 0.0),
            item(1, wp, 80.0, 0.0),
            command(2, MavCmd::MAV_CMD_DO_CHANGE_SPEED, 1.0, 1.5),
            item(3, wp, 0.0, 5.0),
            // Back to 1 once more, then on to 5.
            command(4, MavCmd::MAV_CMD_DO_JUMP, 1.0, 1.0),
            item(5, wp, 40.0, 0.0),
        ]));
        let log = reaching(&mut ap, 500.0);
        assert_eq!(reached(&log), vec![1, 3, 1, 3, 5]);
        assert_eq!(ap.progress(), Progress::Complete);
        let currents: Vec<u16> = events(&log)
            .into_iter()
            .filter_map(|(_, _, e)| match e {
                Event::CurrentItem(s) => Some(s),
                _ => None,
            })
            .collect();
        assert_eq!(
            currents,
            vec![3, 1, 3, 5],
            "the do-command and the jump are never current"
        );
    }

    #[test]
    fn loiter_time_and_nav_delay_hold_station_for_their_time_then_go_on() {
        let wp = MavCmd::MAV_CMD_NAV_WAYPOINT;
        let mut loiter = item(1, MavCmd::MAV_CMD_NAV_LOITER_TIME, 60.0, 0.0);
        loiter.param1 = 30.0;
        let mut ap = armed_in_auto(Mission::new(vec![
            item(0, wp, 0.0, 0.0),
            loiter,
            command(2, MavCmd::MAV_CMD_NAV_DELAY, 20.0, -1.0),
            item(3, wp, 0.0, 0.0),
        ]));
        let log = reaching(&mut ap, 300.0);
        let at = |want: &Event| {
            events(&log)
                .into_iter()
                .find(|(_, _, e)| e == want)
                .map(|(t, s, _)| (t, s))
                .unwrap_or_else(|| panic!("no {want:?}"))
        };
        let (arrived_1, _) = at(&Event::Holding {
            seq: 1,
            seconds: 30.0,
        });
        let (reached_1, _) = at(&Event::ItemReached(1));
        let (delay_start, _) = at(&Event::CurrentItem(2));
        let (delay_end, _) = at(&Event::CurrentItem(3));
        // Reached once the hold is over, as ArduPilot reports it; the hold counts from the
        // period after the arrival.
        assert_eq!(reached_1, delay_start);
        let hold = delay_start - arrived_1;
        assert!((30.0..=31.0).contains(&hold), "held {hold} s");
        let delay = delay_end - delay_start;
        assert!((20.0..=21.0).contains(&delay), "delayed {delay} s");
        assert_eq!(reached(&log), vec![1, 2, 3]);
        // Meanwhile the boat keeps station near the loiter point (LOIT_RADIUS 20 m, plus the
        // way it takes to turn back).
        let widest = log
            .iter()
            .filter(|(t, _, _)| (arrived_1..delay_start).contains(t))
            .map(|(_, s, _)| (s.north - 60.0).hypot(s.east))
            .fold(0.0, f64::max);
        assert!(widest <= 40.0, "{widest:.1} m from the loiter point");
    }

    #[test]
    fn set_current_skips_ahead() {
        let mut ap = autopilot();
        ap.set_mission(four_point());
        assert!(ap.set_current(5).is_err() && ap.set_current(0).is_err());
        ap.set_current(3).expect("exists");
        ap.arm(true, false).expect("armed");
        ap.set_mode(Mode::Auto).expect("auto");
        let start = State {
            heading: 315f64.to_radians(),
            surge: 2.0,
            ..Default::default()
        };
        let log = sail(&mut ap, start, TrueWind::from_degrees(3.0, 270.0), 400.0);
        assert_eq!(reached(&log), vec![3, 4]);
    }
}
