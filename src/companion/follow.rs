//! The companion behind a flight controller (the topology of a real boat, and of ArduPilot's
//! SITL): the flight controller owns the mission, the modes, arming and the waypoint
//! sequencing; the companion mirrors them into its [`Autopilot`] and sails the current leg
//! with LOS and its controller, only while the flight controller lets it.
//!
//! Pure: [`Follower::step`] takes the time and the [`VehicleView`], returns what to command and
//! what to say. The rules, each one place:
//! - **Mode and arming** are the flight controller's (HEARTBEAT). The companion commands only
//!   in [`COMPANION_MODES`] (AUTO: the Lua script accepts the companion there and nowhere
//!   else), armed, with a mission downloaded from the flight controller.
//! - **The current item** is the flight controller's (MISSION_CURRENT). A mark the boat sails
//!   through is reached when MISSION_CURRENT moves on, not at the companion's own radius: the
//!   boat sails on along the leg until then (see [`Autopilot::leave_arrivals_to_the_fc`]).
//!   Only a *change* of MISSION_CURRENT moves the companion's item, so a flight controller
//!   that is one item behind does not pull the boat back.
//! - **Taking control** needs a fresh flight-controller heartbeat ([`FC_HEARTBEAT_TIMEOUT_MS`]),
//!   a fresh state and wind (FS_SENS_TIMEOUT), and a rudder that is not driven stop to stop
//!   ([`super::rudder_watch`]). Otherwise the companion sends nothing and the flight
//!   controller's own sailing carries on; the reason goes out once as a STATUSTEXT.

use mavlink::dialects::ardupilotmega::MavSeverity;

use crate::guidance::geo::GeoOrigin;
use crate::model::{Boat, Input};
use crate::params::ParamStore;
use crate::protocol::mission::Mission;
use crate::protocol::{status_text, Outgoing};

use super::rudder_watch::RudderWatch;
use crate::autopilot::failsafe::{Change, Failsafe};
use crate::autopilot::{Autopilot, Event, Mode};
use crate::vehicle_link::view::VehicleView;

/// The flight controller's modes in which the companion sails (its Lua script's `SAIL_MODES`).
pub const COMPANION_MODES: &[Mode] = &[Mode::Auto];

/// MISSION_CURRENT's mission_state when the mission is done (MISSION_STATE_COMPLETE).
const MISSION_STATE_COMPLETE: u8 = 5;

/// A flight-controller heartbeat older than this (vehicle time) stops the companion, ms.
pub const FC_HEARTBEAT_TIMEOUT_MS: u64 = 3_000;

/// Why the companion is not commanding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Standby {
    /// No heartbeat from the flight controller, or a stale one.
    NoHeartbeat,
    /// Disarmed, or a mode where the flight controller sails (or the pilot steers).
    NotEngaged,
    /// AUTO, but the flight controller's mission is not downloaded yet.
    NoMission,
    /// No state or wind, or stale ones.
    NoData,
    /// The rudder watch tripped: the controller does not know this boat.
    RudderStopToStop,
    /// The flight controller says its mission is complete.
    MissionComplete,
}

impl Standby {
    /// The operator's text (one STATUSTEXT).
    pub fn text(self) -> &'static str {
        match self {
            Standby::NoHeartbeat => "Companion standby: no FC heartbeat",
            Standby::NotEngaged => "Companion standby: FC not armed in AUTO",
            Standby::NoMission => "Companion standby: FC mission not read yet",
            Standby::NoData => "Companion standby: no fresh state or wind",
            Standby::RudderStopToStop => crate::protocol::outputs::HANDED_BACK_TEXT,
            Standby::MissionComplete => "Companion standby: FC mission complete",
        }
    }
}

/// One control period's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowStep {
    /// Sail and rudder to command (None: command nothing, the flight controller sails).
    pub input: Option<Input>,
    /// Why not, when not.
    pub standby: Option<Standby>,
    /// STATUSTEXTs and the autopilot's events worth telling.
    pub out: Vec<Outgoing>,
    /// The autopilot's events (arrivals, sailing events), for the track and the summary.
    pub events: Vec<Event>,
}

/// The companion's side of the flight controller: its autopilot in mirror, the failsafes it
/// keeps (data, heel) and the rudder watch.
pub struct Follower {
    ap: Autopilot,
    failsafe: Failsafe,
    watch: RudderWatch,
    params: ParamStore,
    fc_current: Option<u16>,
    /// For each item of the autopilot's mission, its seq on the flight controller (the
    /// download leaves out items the companion cannot sail, such as DO_CHANGE_SPEED).
    fc_seqs: Vec<u16>,
    has_mission: bool,
    standby: Option<Standby>,
    engaged: bool,
}

impl Follower {
    /// A follower predicting with `boat`, with `params` (CTRL_TYPE, MPC_*, ...).
    pub fn new(boat: Boat, params: ParamStore) -> Self {
        let rudder_max = params.read_deg(&crate::control::RUD_MAX);
        let mut ap = Autopilot::new(boat, params.clone());
        ap.leave_arrivals_to_the_fc(true);
        Follower {
            ap,
            failsafe: Failsafe::new(&params),
            watch: RudderWatch::new(rudder_max),
            params,
            fc_current: None,
            fc_seqs: Vec::new(),
            has_mission: false,
            standby: None,
            engaged: false,
        }
    }

    /// The autopilot (mode, item, progress as mirrored).
    pub fn autopilot(&self) -> &Autopilot {
        &self.ap
    }

    /// Why the companion is not commanding now (None: it is).
    pub fn standby(&self) -> Option<Standby> {
        self.standby
    }

    /// New parameters (a ground station set one on component 191).
    pub fn set_params(&mut self, params: ParamStore) {
        self.ap.set_params(params.clone());
        self.failsafe.set_params(&params);
        self.watch = RudderWatch::new(params.read_deg(&crate::control::RUD_MAX));
        self.params = params;
    }

    /// The flight controller's mission, as downloaded, with each item's seq on the flight
    /// controller: the item it is on stays current.
    pub fn set_mission(&mut self, mission: Mission, fc_seqs: Vec<u16>) {
        self.has_mission = mission.items.len() > 1;
        self.ap.set_mission(mission);
        self.fc_seqs = fc_seqs;
        if let Some(item) = self.fc_current.and_then(|s| self.item_for(s)) {
            let _ = self.ap.set_current(item);
        }
    }

    /// The autopilot's item for the flight controller's `fc_seq`: that item, or, when the
    /// companion left it out (a DO_ command the flight controller runs on the way), the next
    /// one it sails to.
    fn item_for(&self, fc_seq: u16) -> Option<u16> {
        let i = self
            .fc_seqs
            .iter()
            .enumerate()
            .skip(1)
            .find(|(_, &s)| s >= fc_seq)?
            .0;
        u16::try_from(i).ok()
    }

    /// Mirrors the flight controller's arming, mode, home and current item.
    fn mirror(&mut self, view: &VehicleView) {
        if let Some((lat, lon)) = view.home() {
            let home = GeoOrigin::from_degrees(lat, lon);
            if self.ap.home() != Some(home) {
                self.ap.set_home(home);
            }
        }
        if let Some(hb) = view.heartbeat() {
            let _ = self.ap.arm(hb.value.armed, true);
            let mode = fc_mode(view);
            if self.ap.mode() != mode {
                // AUTO without a mission is refused until the download lands; retried each step.
                let _ = self.ap.set_mode(mode);
            }
        }
        if let Some(mc) = view.mission_current() {
            let seq = mc.value.seq;
            if self.fc_current != Some(seq) {
                self.fc_current = Some(seq);
                if let Some(item) = self.item_for(seq).filter(|&i| i != self.ap.current_item()) {
                    let _ = self.ap.set_current(item);
                }
            }
        }
    }

    fn why_not(&self, view: &VehicleView, now_ms: u64) -> Option<Standby> {
        let fresh_hb = view
            .heartbeat()
            .is_some_and(|h| now_ms.saturating_sub(h.time_ms) <= FC_HEARTBEAT_TIMEOUT_MS);
        if !fresh_hb {
            return Some(Standby::NoHeartbeat);
        }
        if !self.ap.armed() || !COMPANION_MODES.contains(&fc_mode(view)) {
            return Some(Standby::NotEngaged);
        }
        if !self.has_mission || self.ap.mode() != Mode::Auto {
            return Some(Standby::NoMission);
        }
        if view
            .mission_current()
            .is_some_and(|m| m.value.state == MISSION_STATE_COMPLETE)
        {
            return Some(Standby::MissionComplete);
        }
        if self.failsafe.sensors_stale() {
            return Some(Standby::NoData);
        }
        if self.watch.tripped() {
            return Some(Standby::RudderStopToStop);
        }
        None
    }

    /// One control period at vehicle time `now_ms`.
    pub fn step(&mut self, now_ms: u64, view: &VehicleView) -> FollowStep {
        self.mirror(view);
        let mut out = Vec::new();
        let age = view
            .state_time_ms()
            .zip(view.wind_with_source().map(|w| w.2))
            .map(|(s, w)| now_ms.saturating_sub(s.min(w)));
        if let Some(ch) = self.failsafe.check_sensors(age) {
            out.push(change_text(ch));
        }
        let engaged = self.ap.armed() && COMPANION_MODES.contains(&fc_mode(view));
        if engaged && !self.engaged {
            // Engaged anew by the pilot or the ground station: the watch starts afresh.
            self.watch.reset();
        }
        self.engaged = engaged;
        let t = now_ms as f64 / 1000.0;
        let data = (view.state(), view.lat_lon(), view.wind());
        let mut input = None;
        let mut events = Vec::new();
        let mut standby = self.why_not(view, now_ms);
        if let (None, (Some(state), Some((lat, lon)), Some(wind))) = (standby, data) {
            let d = self
                .ap
                .step(t, &state, lat.to_radians(), lon.to_radians(), &wind);
            events = d.events;
            if let Some(u) = d.input {
                let sail_max = self.params.read_deg(&crate::control::SAIL_ANGLE_MAX);
                let (limited, ch) = self.failsafe.limit_heel(state.heel, u, sail_max);
                out.extend(ch.map(change_text));
                if self.watch.observe(t, limited.rudder) {
                    standby = Some(Standby::RudderStopToStop);
                } else {
                    input = Some(limited);
                }
            }
        } else if standby.is_none() {
            standby = Some(Standby::NoData);
        }
        if standby != self.standby {
            let text = match standby {
                Some(s) => status_text(
                    if s == Standby::RudderStopToStop {
                        MavSeverity::MAV_SEVERITY_WARNING
                    } else {
                        MavSeverity::MAV_SEVERITY_INFO
                    },
                    s.text(),
                ),
                None => status_text(
                    MavSeverity::MAV_SEVERITY_INFO,
                    crate::protocol::outputs::COMPANION_SAILING_TEXT,
                ),
            };
            out.push(text);
            self.standby = standby;
        }
        FollowStep {
            input,
            standby,
            out,
            events,
        }
    }
}

/// The flight controller's mode as the autopilot knows modes: those it does not fly (ACRO,
/// STEERING, SMART_RTL, ...), and no heartbeat at all, are MANUAL to it, where the companion
/// does not command.
fn fc_mode(view: &VehicleView) -> Mode {
    view.heartbeat()
        .and_then(|h| Mode::from_number(h.value.custom_mode))
        .unwrap_or(Mode::Manual)
}

fn change_text(ch: Change) -> Outgoing {
    let severity = match ch {
        Change::SensorsBack | Change::GcsBack | Change::HeelCleared => {
            MavSeverity::MAV_SEVERITY_INFO
        }
        _ => MavSeverity::MAV_SEVERITY_CRITICAL,
    };
    status_text(severity, ch.text())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guidance::geo::to_deg_e7;
    use crate::model::{State, TrueWind};
    use crate::physics::sensors::{GeoOrigin as SimOrigin, Noise, Sensors};
    use crate::physics::streams::Stream;
    use crate::physics::telemetry::{self, Truth};
    use crate::protocol::mission::MissionItem;
    use mavlink::dialects::ardupilotmega::{
        MavAutopilot, MavFrame, MavMessage, MavModeFlag, MavState, MavType, MissionState,
        HEARTBEAT_DATA, MISSION_CURRENT_DATA,
    };

    const FC: (u8, u8) = (1, 1);
    const HOME: (f64, f64) = (36.0664, 120.37);

    /// A waypoint `n`, `e` metres from home.
    fn mark(seq: u16, n: f64, e: f64) -> MissionItem {
        let (lat, lon) = GeoOrigin::from_degrees(HOME.0, HOME.1).to_global(n, e);
        let mut it = MissionItem::waypoint(seq, to_deg_e7(lat), to_deg_e7(lon));
        it.frame = MavFrame::MAV_FRAME_GLOBAL;
        it
    }

    fn mission() -> (Mission, Vec<u16>) {
        // On the flight controller, item 2 was a DO_CHANGE_SPEED the download left out.
        let m = Mission::new(vec![
            mark(0, 0.0, 0.0),
            mark(1, 100.0, 100.0),
            mark(2, 200.0, 0.0),
        ]);
        (m, vec![0, 1, 3])
    }

    /// A follower with `items` (seq on the FC = index), WP_RADIUS 50 m, the flight controller
    /// armed in AUTO on its item 1, telemetry at 1 s: item 1 (30 m N, 30 m E, 42 m away) is
    /// inside the companion's radius from the start.
    fn inside_the_radius_of_mark_1(items: Vec<MissionItem>) -> (Follower, VehicleView) {
        let mut f = follower();
        let seqs = (0..items.len() as u16).collect();
        f.set_mission(Mission::new(items), seqs);
        let mut params = crate::default_params();
        params.set("WP_RADIUS", 50.0).expect("in range");
        f.set_params(params);
        let mut view = VehicleView::new(1);
        view.fold(FC, &heartbeat(Mode::Auto, true));
        view.fold(FC, &mission_current(1));
        telemetry(&mut view, 1000);
        (f, view)
    }

    fn heartbeat(mode: Mode, armed: bool) -> MavMessage {
        let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed {
            base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: mode.number(),
            mavtype: MavType::MAV_TYPE_SURFACE_BOAT,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn mission_current(seq: u16) -> MavMessage {
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq,
            total: 3,
            mission_state: MissionState::MISSION_STATE_ACTIVE,
            ..Default::default()
        })
    }

    /// The flight controller's telemetry of a boat at `t_ms`, sailing a beam reach.
    fn telemetry(view: &mut VehicleView, t_ms: u64) {
        let truth = Truth {
            t_us: t_ms * 1000,
            state: State {
                heading: 45f64.to_radians(),
                surge: 2.0,
                ..Default::default()
            },
            wind: TrueWind::from_degrees(6.0, 315.0),
            outputs: Truth::stock_outputs(1500, 1300),
            epoch_unix_us: 1_700_000_000_000_000,
        };
        let origin = SimOrigin::from_degrees(HOME.0, HOME.1);
        let mut sensors = Sensors::new(0, Noise::default());
        for s in [
            Stream::Attitude,
            Stream::GlobalPositionInt,
            Stream::LocalPositionNed,
            Stream::Wind,
            Stream::AppWind,
        ] {
            for m in telemetry::messages(s, &truth, &origin, &mut sensors) {
                view.fold(FC, &m);
            }
        }
        view.fold(FC, &telemetry::home_position(&origin, t_ms * 1000));
    }

    fn follower() -> Follower {
        Follower::new(Boat::fujin(), crate::default_params())
    }

    /// A follower with the mission, the flight controller armed in AUTO, telemetry at 1 s.
    fn sailing_in_auto() -> (Follower, VehicleView) {
        let mut f = follower();
        let (m, seqs) = mission();
        f.set_mission(m, seqs);
        let mut view = VehicleView::new(1);
        view.fold(FC, &heartbeat(Mode::Auto, true));
        telemetry(&mut view, 1000);
        (f, view)
    }

    #[test]
    fn sails_only_armed_in_auto_with_the_flight_controllers_mission() {
        let mut f = follower();
        let mut view = VehicleView::new(1);
        telemetry(&mut view, 1000);
        view.fold(FC, &heartbeat(Mode::Auto, true));
        let s = f.step(1000, &view);
        assert_eq!((s.input, s.standby), (None, Some(Standby::NoMission)));
        let (m, seqs) = mission();
        f.set_mission(m, seqs);
        telemetry(&mut view, 1500);
        let s = f.step(1500, &view);
        assert!(s.input.is_some(), "{:?}", s.standby);
        assert_eq!(f.autopilot().mode(), Mode::Auto);
        // The pilot takes HOLD: the companion lets go at once.
        view.fold(FC, &heartbeat(Mode::Hold, true));
        telemetry(&mut view, 2000);
        let s = f.step(2000, &view);
        assert_eq!((s.input, s.standby), (None, Some(Standby::NotEngaged)));
        // Said once, not every period.
        assert_eq!(s.out.len(), 1, "{:?}", s.out);
        telemetry(&mut view, 2500);
        assert!(f.step(2500, &view).out.is_empty());
        // Disarmed in AUTO: not either.
        view.fold(FC, &heartbeat(Mode::Auto, false));
        assert_eq!(f.step(2500, &view).standby, Some(Standby::NotEngaged));
    }

    #[test]
    fn a_silent_flight_controller_or_stale_data_stop_the_companion() {
        let (mut f, mut view) = sailing_in_auto();
        assert!(f.step(1000, &view).input.is_some());
        // Telemetry goes on, the heartbeat stops.
        telemetry(&mut view, 1000 + FC_HEARTBEAT_TIMEOUT_MS + 500);
        let s = f.step(1000 + FC_HEARTBEAT_TIMEOUT_MS + 500, &view);
        assert_eq!((s.input, s.standby), (None, Some(Standby::NoHeartbeat)));
        // The heartbeat is back but the state is old.
        view.fold(FC, &heartbeat(Mode::Auto, true));
        let late = 1000 + FC_HEARTBEAT_TIMEOUT_MS + 500 + 3_000;
        view.observe_time(late as u32);
        view.fold(FC, &heartbeat(Mode::Auto, true));
        let s = f.step(late, &view);
        assert_eq!((s.input, s.standby), (None, Some(Standby::NoData)));
    }

    #[test]
    fn the_flight_controllers_current_item_wins_when_it_changes() {
        let (mut f, mut view) = sailing_in_auto();
        view.fold(FC, &mission_current(1));
        f.step(1000, &view);
        assert_eq!(f.autopilot().current_item(), 1);
        // The flight controller is on its item 2 (the DO_CHANGE_SPEED left out): the
        // companion sails to the next item it has, the FC's item 3.
        view.fold(FC, &mission_current(2));
        telemetry(&mut view, 1500);
        f.step(1500, &view);
        assert_eq!(f.autopilot().current_item(), 2);
        // An unchanged MISSION_CURRENT does not pull the companion back after it moved on.
        let _ = f.ap.set_current(1);
        telemetry(&mut view, 2000);
        view.fold(FC, &mission_current(2));
        f.step(2000, &view);
        assert_eq!(f.autopilot().current_item(), 1);
    }

    #[test]
    fn the_last_mark_is_reached_when_the_flight_controller_says_so() {
        // One mark, inside the radius at once.
        let (mut f, mut view) =
            inside_the_radius_of_mark_1(vec![mark(0, 0.0, 0.0), mark(1, 30.0, 30.0)]);
        let s = f.step(1000, &view);
        assert!(
            s.input.is_some(),
            "sails on past its own radius: {:?}",
            s.standby
        );
        assert!(
            !s.events.contains(&Event::MissionComplete),
            "{:?}",
            s.events
        );
        let done = MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: 1,
            total: 1,
            mission_state: MissionState::MISSION_STATE_COMPLETE,
            ..Default::default()
        });
        view.fold(FC, &done);
        telemetry(&mut view, 1500);
        let s = f.step(1500, &view);
        assert_eq!((s.input, s.standby), (None, Some(Standby::MissionComplete)));
    }

    #[test]
    fn a_mark_on_the_way_is_left_when_the_flight_controller_moves_on() {
        // Mark 1 inside the companion's radius, mark 2 beyond it.
        let (mut f, mut view) = inside_the_radius_of_mark_1(vec![
            mark(0, 0.0, 0.0),
            mark(1, 30.0, 30.0),
            mark(2, 200.0, 0.0),
        ]);
        let s = f.step(1000, &view);
        assert!(s.input.is_some(), "{:?}", s.standby);
        assert_eq!(f.autopilot().current_item(), 1, "{:?}", s.events);
        assert!(!s.events.contains(&Event::ItemReached(1)), "{:?}", s.events);
        // The flight controller reaches the mark by its own rule: now the companion turns.
        view.fold(FC, &mission_current(2));
        telemetry(&mut view, 1500);
        f.step(1500, &view);
        assert_eq!(f.autopilot().current_item(), 2);
    }

    #[test]
    fn a_rudder_driven_stop_to_stop_hands_the_boat_back_until_engaged_again() {
        let (mut f, mut view) = sailing_in_auto();
        assert!(f.step(1000, &view).input.is_some());
        // The controller has been driving the rudder from stop to stop.
        let max = f.params.read_deg(&crate::control::RUD_MAX);
        for k in 0..5 {
            f.watch
                .observe(f64::from(k), if k % 2 == 0 { max } else { -max });
        }
        telemetry(&mut view, 1500);
        let s = f.step(1500, &view);
        assert_eq!(
            (s.input, s.standby),
            (None, Some(Standby::RudderStopToStop))
        );
        assert!(s.out.iter().any(|o| matches!(&o.msg,
            MavMessage::STATUSTEXT(t) if t.text.to_str().is_ok_and(|x| x.contains("stop-to-stop")))));
        // HOLD and AUTO again: the pilot engaged the companion anew.
        telemetry(&mut view, 2000);
        assert_eq!(f.step(2000, &view).input, None, "and stays handed back");
        view.fold(FC, &heartbeat(Mode::Hold, true));
        f.step(2000, &view);
        view.fold(FC, &heartbeat(Mode::Auto, true));
        telemetry(&mut view, 2500);
        assert!(f.step(2500, &view).input.is_some());
    }
}
