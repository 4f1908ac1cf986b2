//! The ground-station side of the companion as one socket-free state machine: the mission,
//! parameter and FTP (the parameter file) microservices, the commands, and the telemetry
//! schedule, wired to the autopilot.
//! The GCS link hands it each inbound message with the wall time (protocol timeouts are the
//! GCS's, in wall time); the control loop hands it the vehicle time and the autopilot's events
//! (telemetry rates are the vehicle's, so they hold in lockstep).

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, MavSeverity, MissionState, AUTOPILOT_VERSION_DATA,
    HEARTBEAT_DATA, HOME_POSITION_DATA, MISSION_CURRENT_DATA,
};
use mavlink::MessageData;

use crate::params::ParamStore;
use crate::protocol::commands::{self, Request};
use crate::protocol::mission::{Mission, MissionEvent, MissionMode, MissionServer};
use crate::protocol::params::ParamServer;
use crate::protocol::{status_text, Address, Outgoing};

use super::servo_gate::{may_steer, ServoGate};
use super::streams::Schedule;
use super::telemetry::{self, Snapshot};
use crate::autopilot::{Autopilot, Event, Mode, Progress};

/// The links of the vehicle, each with its own stream rates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    /// The ground stations'.
    Gcs,
    /// The companion's (the emulated flight controller's companion port).
    Companion,
}

/// What handling a message changed, beyond the messages to send.
#[derive(Debug, Default)]
pub struct Effects {
    /// Messages to send.
    pub out: Vec<Outgoing>,
    /// The mission was replaced: persist it.
    pub mission_changed: bool,
    /// A parameter changed: persist them.
    pub params_changed: bool,
}

/// What to do about a frame the dialect could not decode.
#[derive(Debug, PartialEq)]
pub enum Undecodable {
    /// A command with a number the dialect has no name for: ACK it with this result.
    Command {
        /// The command number.
        command: u16,
        /// The ACK's result (UNSUPPORTED).
        result: MavResult,
    },
    /// Mission protocol messages to send (an upload refused).
    Messages(Vec<Outgoing>),
    /// Nothing to do.
    Ignore,
}

/// The global frames a mission item may use (MAV_FRAME values).
const GLOBAL_FRAMES: [u8; 6] = [0, 3, 5, 6, 10, 11];

/// The GCS-facing vehicle.
pub struct GcsSession {
    own: Address,
    /// The mission microservice.
    pub missions: MissionServer,
    /// The parameter microservice.
    pub params: ParamServer,
    /// MAVLink FTP: `@PARAM/param.pck` from the parameters.
    ftp: crate::protocol::ftp::FtpServer,
    schedule: Schedule,
    /// The stream rates of the companion's link (the emulated flight controller's companion
    /// port): as ArduPilot keeps rates per link, a companion asking for ATTITUDE at 10 Hz
    /// does not change what the ground stations get.
    port_schedule: Schedule,
    home_sent: bool,
    fallbacks_reported: u64,
    /// Sailing-guidance texts lately sent, so a decision flapping at a threshold repeats its
    /// text at most every REPEAT_WINDOW_S of vehicle time.
    sail_texts: crate::protocol::text_limit::RepeatLimit,
    /// The companion's holds on the servos (MAV_CMD_USER_1, the script's contract).
    pub servos: ServoGate,
    /// The ground station's RC override of the rudder and mainsail inputs (channels 1 and 4),
    /// us: what the outputs follow in MANUAL.
    pub rc_override: RcOverride,
}

/// The RC inputs a ground station overrides (RC_CHANNELS_OVERRIDE from SYSID_MYGCS).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RcOverride {
    /// Channel 1, the rudder, us.
    pub rudder: Option<u16>,
    /// Channel 4, the mainsail, us.
    pub sail: Option<u16>,
}

impl GcsSession {
    /// A session for the vehicle `own` serving `params`, with `mission` loaded (may be empty).
    pub fn new(own: Address, params: ParamStore, mission: Mission) -> Self {
        let mut missions = MissionServer::new(own);
        // A stored mission was validated when it was saved; one that no longer validates is
        // reported by the caller that loaded it, and the vehicle starts with none.
        let _ = missions.set_mission(mission);
        GcsSession {
            own,
            missions,
            params: ParamServer::new(own, params),
            ftp: Default::default(),
            schedule: Schedule::default(),
            port_schedule: Schedule::default(),
            home_sent: false,
            fallbacks_reported: 0,
            sail_texts: Default::default(),
            servos: ServoGate::default(),
            rc_override: RcOverride::default(),
        }
    }

    /// The vehicle's own address on the GCS link.
    pub fn own(&self) -> Address {
        self.own
    }

    /// One message from the GCS at `from`.
    pub fn handle(
        &mut self,
        wall_ms: u64,
        from: Address,
        msg: &MavMessage,
        ap: &mut Autopilot,
        snap: &Snapshot,
    ) -> Effects {
        let mut fx = Effects::default();
        fx.out.extend(self.missions.handle(wall_ms, from, msg));
        self.mission_events(ap, &mut fx);
        fx.out.extend(self.params.handle(wall_ms, from, msg));
        // MAVLink FTP: the parameter file, so a GCS gets every parameter in one burst.
        let store = self.params.store();
        let ftp = crate::protocol::ftp::handle(&mut self.ftp, self.own, wall_ms, from, msg, store);
        fx.out.extend(ftp);
        if self.params.take_changed() {
            ap.set_params(self.params.store().clone());
            fx.params_changed = true;
        }
        if let Some(out) = self
            .companion_servos(from, msg, ap, snap)
            .or_else(|| self.ardupilot_rules(from, msg))
        {
            fx.out.extend(out);
            return fx;
        }
        if let Some(decoded) = commands::decode(self.own, msg) {
            let (result, mut extra) = self.apply(from, decoded.request, ap, snap);
            if let Some(cmd) = decoded.ack {
                fx.out.push(commands::ack(from, cmd, result));
            }
            fx.out.append(&mut extra);
            // DO_SET_MISSION_CURRENT goes through the mission server, which queues the event.
            self.mission_events(ap, &mut fx);
        }
        fx
    }

    /// MAV_CMD_USER_1 (COMMAND_LONG, as the script takes it): the companion's servo pulses,
    /// taken only while it may steer; None for any other message.
    fn companion_servos(
        &mut self,
        from: Address,
        msg: &MavMessage,
        ap: &Autopilot,
        snap: &Snapshot,
    ) -> Option<Vec<Outgoing>> {
        let MavMessage::COMMAND_LONG(c) = msg else {
            return None;
        };
        let for_us = crate::protocol::addressed_to(self.own, c.target_system, c.target_component);
        if !for_us || c.command != MavCmd::MAV_CMD_USER_1 {
            return None;
        }
        let allowed = may_steer(ap.armed(), ap.mode());
        let now_us = snap.time_ms * 1000;
        let (result, text) = self
            .servos
            .command([c.param1, c.param2, c.param3], allowed, now_us);
        let mut out = vec![commands::ack(from, c.command, result)];
        out.extend(text.map(|t| status_text(MavSeverity::MAV_SEVERITY_INFO, t)));
        Some(out)
    }

    /// What ArduPilot answers from its servo, RC and stream code (the emulated flight
    /// controller's SERVOn_FUNCTION and SYSID_MYGCS, when its parameters have them):
    /// DO_SET_SERVO refused on an output a function drives, RC_CHANNELS_OVERRIDE taken from
    /// the ground station alone, no interval for a message it cannot stream. None: not one of
    /// these.
    fn ardupilot_rules(&mut self, from: Address, msg: &MavMessage) -> Option<Vec<Outgoing>> {
        use crate::sitl::{outputs, params as fc};
        let store = self.params.store();
        let for_us = |s, c| crate::protocol::addressed_to(self.own, s, c);
        match msg {
            MavMessage::COMMAND_LONG(c) if for_us(c.target_system, c.target_component) => {
                let result = match c.command {
                    MavCmd::MAV_CMD_DO_SET_SERVO if store.get(fc::SERVO_FUNCTIONS[0]).is_some() => {
                        // Accepted on a free output, which drives nothing on this boat (its
                        // rudder and sail outputs have functions, so they are refused).
                        outputs::do_set_servo(&fc::servo_functions(store), c.param1, c.param2)
                            .map_or_else(
                                |refused| refused,
                                |_| (MavResult::MAV_RESULT_ACCEPTED, None),
                            )
                    }
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                        let id =
                            (c.param1.is_finite() && c.param1 >= 0.0).then_some(c.param1 as u32);
                        let text = id.and_then(outputs::no_ap_message_text)?;
                        (MavResult::MAV_RESULT_DENIED, Some(text))
                    }
                    _ => return None,
                };
                let mut out = vec![commands::ack(from, c.command, result.0)];
                out.extend(
                    result
                        .1
                        .map(|t| status_text(MavSeverity::MAV_SEVERITY_INFO, &t)),
                );
                Some(out)
            }
            MavMessage::RC_CHANNELS_OVERRIDE(m) if for_us(m.target_system, m.target_component) => {
                // ArduPilot takes overrides from its ground station only (`msg.sysid !=
                // sysid_my_gcs()`: dropped without a word); 0 releases a channel, UINT16_MAX
                // leaves it alone.
                if store.get(fc::SYSID_MYGCS).is_some() && from.0 == fc::sysid_mygcs(store) {
                    let set = |now: Option<u16>, pwm: u16| match pwm {
                        0 => None,
                        u16::MAX => now,
                        p => Some(p),
                    };
                    self.rc_override = RcOverride {
                        rudder: set(self.rc_override.rudder, m.chan1_raw),
                        sail: set(self.rc_override.sail, m.chan4_raw),
                    };
                }
                Some(Vec::new())
            }
            _ => None,
        }
    }

    /// Hands the mission server's events to the autopilot.
    fn mission_events(&mut self, ap: &mut Autopilot, fx: &mut Effects) {
        for event in self.missions.take_events() {
            match event {
                MissionEvent::Changed => {
                    ap.set_mission(self.missions.mission().clone());
                    fx.mission_changed = true;
                }
                MissionEvent::CurrentSet { seq, reset } => {
                    // The server resolved seq (0 is item 1) against the same mission.
                    let _ = ap.set_current_item(seq.max(1), reset);
                }
                MissionEvent::GoTo {
                    partner,
                    lat_e7,
                    lon_e7,
                } => {
                    // Rover takes a "go to here" item only in GUIDED (GCS_MAVLink_Rover.cpp,
                    // handle_guided_request); 0,0 is no target, as for DO_REPOSITION.
                    let taken = ap.mode() == Mode::Guided
                        && (lat_e7, lon_e7) != (0, 0)
                        && ap.set_guided_target(lat_e7, lon_e7).is_ok();
                    fx.out.push(MissionServer::guided_ack(partner, taken));
                }
            }
        }
    }

    /// A valid frame from `from` whose content the dialect does not know: a COMMAND_LONG or
    /// COMMAND_INT with an unnamed command still gets its UNSUPPORTED, and a mission item with
    /// an unnamed command or frame ends the upload with the specific result.
    pub fn undecodable(&mut self, from: Address, frame: &crate::link::RawFrame) -> Undecodable {
        use mavlink::dialects::ardupilotmega::MavMissionResult;
        let for_us = |sys: u8, comp: u8| crate::protocol::addressed_to(self.own, sys, comp);
        match frame.message_id {
            // COMMAND_INT (75) and COMMAND_LONG (76): command u16 at 28, targets at 30 and 31.
            75 | 76 if for_us(frame.byte(30), frame.byte(31)) => Undecodable::Command {
                command: frame.u16_at(28),
                result: MavResult::MAV_RESULT_UNSUPPORTED,
            },
            // MISSION_ITEM (39) and MISSION_ITEM_INT (73): seq at 28, targets 32 and 33, frame 34.
            39 | 73 if for_us(frame.byte(32), frame.byte(33)) => {
                let result = if GLOBAL_FRAMES.contains(&frame.byte(34)) {
                    MavMissionResult::MAV_MISSION_UNSUPPORTED
                } else {
                    MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME
                };
                Undecodable::Messages(self.missions.refuse_item(from, frame.u16_at(28), result))
            }
            _ => Undecodable::Ignore,
        }
    }

    /// Carries out a request; the ACK result and any messages it asks for.
    fn apply(
        &mut self,
        from: Address,
        request: Request,
        ap: &mut Autopilot,
        snap: &Snapshot,
    ) -> (MavResult, Vec<Outgoing>) {
        use MavResult::*;
        let refused = |why: &str| {
            (
                MAV_RESULT_DENIED,
                vec![status_text(MavSeverity::MAV_SEVERITY_WARNING, why)],
            )
        };
        let mode = |ap: &mut Autopilot, m: Mode| match ap.set_mode(m) {
            Ok(()) => (MAV_RESULT_ACCEPTED, vec![]),
            Err(why) => (
                MAV_RESULT_DENIED,
                vec![status_text(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("{}: {why}", m.name()),
                )],
            ),
        };
        match request {
            Request::Arm { arm, force } => match ap.arm(arm, force) {
                Ok(()) => (MAV_RESULT_ACCEPTED, vec![]),
                Err(why) => refused(&format!("Arm: {why}")),
            },
            Request::SetMode(n) => match Mode::from_number(n) {
                Some(m) => mode(ap, m),
                None => refused(&format!("Mode {n} is not supported")),
            },
            Request::MissionStart => mode(ap, Mode::Auto),
            Request::ReturnToLaunch => mode(ap, Mode::Rtl),
            Request::LoiterUnlimited => mode(ap, Mode::Loiter),
            Request::Reposition {
                lat_e7,
                lon_e7,
                change_mode,
            } => match ap.reposition(lat_e7, lon_e7, change_mode) {
                Ok(()) => (MAV_RESULT_ACCEPTED, vec![]),
                Err(why) => refused(&format!("Reposition: {why}")),
            },
            // No ACK goes out for these (SET_POSITION_TARGET_GLOBAL_INT); outside GUIDED
            // ArduPilot Rover ignores them without a word.
            Request::GuidedTarget { lat_e7, lon_e7 } if ap.mode() == Mode::Guided => {
                let _ = ap.set_guided_target(lat_e7, lon_e7);
                (MAV_RESULT_ACCEPTED, vec![])
            }
            // ArduPilot's words ("Ignoring SET_POSITION_TARGET_GLOBAL_INT; set ACC_IGNORE in
            // mask") need two STATUSTEXT chunks; this says the same in one.
            Request::SetpointNeedsAccIgnore if ap.mode() == Mode::Guided => (
                MAV_RESULT_DENIED,
                vec![status_text(
                    MavSeverity::MAV_SEVERITY_INFO,
                    "Setpoint ignored: set ACC_IGNORE in type_mask",
                )],
            ),
            Request::GuidedTarget { .. } | Request::SetpointNeedsAccIgnore => {
                (MAV_RESULT_DENIED, vec![])
            }
            Request::MessageInterval { id, interval_us } => {
                if self
                    .schedule_for(from)
                    .set_interval(id, interval_us, snap.time_ms)
                {
                    (MAV_RESULT_ACCEPTED, vec![])
                } else {
                    (MAV_RESULT_DENIED, vec![])
                }
            }
            Request::RequestMessage(id) => match self.one_message(id, ap, snap) {
                Some(msgs) => (MAV_RESULT_ACCEPTED, msgs),
                None => (MAV_RESULT_DENIED, vec![]),
            },
            Request::Capabilities => (
                MAV_RESULT_ACCEPTED,
                vec![Outgoing::broadcast(telemetry::autopilot_version())],
            ),
            Request::HomePosition => match ap.home() {
                Some(h) => (
                    MAV_RESULT_ACCEPTED,
                    vec![Outgoing::broadcast(telemetry::home_position(
                        &h,
                        snap.time_ms,
                    ))],
                ),
                None => (MAV_RESULT_FAILED, vec![]),
            },
            Request::SetMissionCurrent { seq, reset } => {
                match self.missions.do_set_mission_current(seq, reset) {
                    Ok(current) => (MAV_RESULT_ACCEPTED, vec![current]),
                    Err(result) => (result, vec![]),
                }
            }
            Request::DataStream {
                stream,
                rate_hz,
                start,
            } => {
                // One group's messages only, as ArduPilot: QGC sends seven groups in a row.
                self.schedule_for(from).set_group(
                    stream,
                    if start { rate_hz } else { 0 },
                    snap.time_ms,
                );
                (MAV_RESULT_ACCEPTED, vec![])
            }
            Request::Denied => (MAV_RESULT_DENIED, vec![]),
            Request::Unsupported => (MAV_RESULT_UNSUPPORTED, vec![]),
        }
    }

    /// The stream rates of the link `from` is on: the companion's (component 191 of this
    /// system) or the ground stations'.
    fn schedule_for(&mut self, from: Address) -> &mut Schedule {
        if from == (self.own.0, crate::vehicle_link::COMPANION_COMPONENT) {
            &mut self.port_schedule
        } else {
            &mut self.schedule
        }
    }

    /// The messages REQUEST_MESSAGE `id` asks for, if this vehicle has them.
    fn one_message(&self, id: u32, ap: &Autopilot, snap: &Snapshot) -> Option<Vec<Outgoing>> {
        let msgs = match id {
            HEARTBEAT_DATA::ID => vec![telemetry::heartbeat(ap)],
            AUTOPILOT_VERSION_DATA::ID => vec![telemetry::autopilot_version()],
            HOME_POSITION_DATA::ID => vec![telemetry::home_position(&ap.home()?, snap.time_ms)],
            MISSION_CURRENT_DATA::ID => return Some(vec![self.missions.mission_current()]),
            id if self.schedule.streams(id) => telemetry::stream(id, snap, ap),
            _ => return None,
        };
        Some(msgs.into_iter().map(Outgoing::broadcast).collect())
    }

    /// Mission re-requests and paced parameter lists due at `wall_ms`.
    pub fn poll(&mut self, wall_ms: u64) -> Vec<Outgoing> {
        let mut out = self.missions.poll(wall_ms);
        out.extend(self.params.poll(wall_ms));
        out
    }

    /// After a control step: the autopilot's events as messages, then the streams due at the
    /// snapshot's vehicle time.
    pub fn telemetry(
        &mut self,
        snap: &Snapshot,
        ap: &Autopilot,
        events: &[Event],
    ) -> Vec<Outgoing> {
        let mut out = self.events(snap, ap, events);
        out.extend(self.streams(Link::Gcs, snap, ap));
        out
    }

    /// The messages `events` and the mission status call for, for every link.
    pub fn events(&mut self, snap: &Snapshot, ap: &Autopilot, events: &[Event]) -> Vec<Outgoing> {
        let mut out = Vec::new();
        let info = |text: String| status_text(MavSeverity::MAV_SEVERITY_INFO, &text);
        for e in events {
            match e {
                Event::ItemReached(seq) => {
                    out.push(MissionServer::item_reached(*seq));
                    out.push(info(format!("Reached waypoint #{seq}")));
                }
                Event::CurrentItem(seq) => {
                    if let Ok(current) = self.missions.set_current(*seq) {
                        out.push(current);
                    }
                }
                Event::MissionComplete => out.push(info("Mission complete".into())),
                Event::Holding { seq, seconds } => out.push(info(format!(
                    "Holding station at #{seq} for {seconds:.0} s"
                ))),
                Event::ModeChanged(m) => out.push(info(format!("Mode {}", m.name()))),
                Event::Armed(true) => out.push(info("Armed".into())),
                Event::Armed(false) => out.push(info("Disarmed".into())),
                Event::Arrived => out.push(info("Arrived".into())),
                Event::Sail(e) => {
                    let now = snap.time_ms as f64 / 1000.0;
                    if self.sail_texts.allow(&format!("{e:?}"), now) {
                        out.push(sail_status(e));
                    }
                }
                Event::Fallback => {
                    // Once at the first fallback and then at every hundredth, not every period.
                    let n = ap.fallbacks();
                    if self.fallbacks_reported == 0 || n >= self.fallbacks_reported + 100 {
                        self.fallbacks_reported = n;
                        out.push(status_text(
                            MavSeverity::MAV_SEVERITY_WARNING,
                            &format!("MPC fallback engaged ({n} periods)"),
                        ));
                    }
                }
            }
        }
        let (state, mode) = match ap.progress() {
            Progress::NoMission => (
                MissionState::MISSION_STATE_NO_MISSION,
                MissionMode::Suspended,
            ),
            Progress::NotStarted => (
                MissionState::MISSION_STATE_NOT_STARTED,
                MissionMode::Suspended,
            ),
            Progress::Active => (
                MissionState::MISSION_STATE_ACTIVE,
                MissionMode::InMissionMode,
            ),
            Progress::Paused => (MissionState::MISSION_STATE_PAUSED, MissionMode::Suspended),
            Progress::Complete => (MissionState::MISSION_STATE_COMPLETE, MissionMode::Suspended),
        };
        self.missions.set_status(
            state,
            if ap.mode() == Mode::Auto {
                MissionMode::InMissionMode
            } else {
                mode
            },
        );
        if !self.home_sent {
            if let Some(h) = ap.home() {
                out.push(Outgoing::broadcast(telemetry::home_position(
                    &h,
                    snap.time_ms,
                )));
                self.home_sent = true;
            }
        }
        out
    }

    /// The streams due on `link` at the vehicle time (each link has its own rates).
    pub fn streams(&mut self, link: Link, snap: &Snapshot, ap: &Autopilot) -> Vec<Outgoing> {
        let mut out = Vec::new();
        let schedule = match link {
            Link::Gcs => &mut self.schedule,
            Link::Companion => &mut self.port_schedule,
        };
        for id in schedule.due(snap.time_ms) {
            if id == MISSION_CURRENT_DATA::ID {
                out.push(self.missions.mission_current());
            } else if id == HOME_POSITION_DATA::ID {
                // Streamed once asked for (SET_MESSAGE_INTERVAL), and only once home is set.
                if let Some(h) = ap.home() {
                    out.push(Outgoing::broadcast(telemetry::home_position(
                        &h,
                        snap.time_ms,
                    )));
                }
            } else {
                out.extend(
                    telemetry::stream(id, snap, ap)
                        .into_iter()
                        .map(Outgoing::broadcast),
                );
            }
        }
        out
    }

    /// Whether a mission upload is under way (the caller may want to say so on the status line).
    pub fn uploading(&self) -> bool {
        self.missions.is_uploading()
    }

    /// What must hold whatever a ground station sent (the fuzz tests check it after every
    /// frame): every parameter finite and in its range, the stored mission valid. The error
    /// names what broke.
    pub fn check_consistent(&self) -> Result<(), String> {
        for (def, value) in self.params.store().iter() {
            if !(value.is_finite() && value >= def.min && value <= def.max) {
                return Err(format!(
                    "parameter {} = {value}, outside {}..{}",
                    def.name, def.min, def.max
                ));
            }
        }
        self.missions
            .mission()
            .validate()
            .map_err(|e| format!("the stored mission is invalid: {e}"))
    }
}

/// The STATUSTEXT for a sailing-guidance event ("Tacking to port", "In irons: bearing away").
fn sail_status(e: &crate::guidance::SailEvent) -> Outgoing {
    use crate::guidance::SailEvent;
    let (severity, text) = match e {
        SailEvent::StartedBeat { tack, upwind: true } => (
            MavSeverity::MAV_SEVERITY_INFO,
            format!("Beating upwind on {} tack", tack.name()),
        ),
        SailEvent::StartedBeat {
            tack,
            upwind: false,
        } => (
            MavSeverity::MAV_SEVERITY_INFO,
            format!("Gybing downwind, {} gybe", tack.name()),
        ),
        SailEvent::Turn { to, upwind: true } => (
            MavSeverity::MAV_SEVERITY_INFO,
            format!("Tacking to {}", to.name()),
        ),
        SailEvent::Turn { to, upwind: false } => (
            MavSeverity::MAV_SEVERITY_INFO,
            format!("Gybing to {}", to.name()),
        ),
        SailEvent::TurnDone { seconds } => (
            MavSeverity::MAV_SEVERITY_INFO,
            format!("Tack complete in {seconds:.1} s"),
        ),
        SailEvent::InIrons => (
            MavSeverity::MAV_SEVERITY_WARNING,
            "In irons: bearing away".to_string(),
        ),
        SailEvent::Recovered { seconds } => (
            MavSeverity::MAV_SEVERITY_INFO,
            format!("Out of irons after {seconds:.1} s"),
        ),
    };
    status_text(severity, &text)
}

#[cfg(test)]
#[allow(deprecated)] // REQUEST_AUTOPILOT_CAPABILITIES: QGC still sends it
mod tests {
    use super::*;
    use crate::guidance::geo::GeoOrigin;
    use crate::model::{Boat, State};
    use mavlink::dialects::ardupilotmega::{
        MavCmd, MavFrame, MavMissionResult, MavMissionType, GPS_RAW_INT_DATA, MISSION_COUNT_DATA,
        MISSION_ITEM_INT_DATA, PARAM_SET_DATA, SYS_STATUS_DATA,
    };

    const GCS: Address = (255, 190);
    const OWN: Address = (1, 1);

    fn setup() -> (GcsSession, Autopilot, Snapshot) {
        let ap = Autopilot::new(Boat::fujin(), crate::default_params());
        let gcs = GcsSession::new(OWN, crate::default_params(), Mission::default());
        (gcs, ap, Snapshot::default())
    }

    use crate::protocol::commands::command_long as command;

    fn ack_of(fx: &Effects) -> Option<MavResult> {
        fx.out.iter().find_map(|o| match &o.msg {
            MavMessage::COMMAND_ACK(a) => Some(a.result),
            _ => None,
        })
    }

    fn upload(gcs: &mut GcsSession, ap: &mut Autopilot, snap: &Snapshot, n: u16) -> Effects {
        let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: n,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        });
        gcs.handle(0, GCS, &count, ap, snap);
        let mut last = Effects::default();
        for seq in 0..n {
            let item = MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                seq,
                x: 360_664_000 + i32::from(seq) * 9_000,
                y: 1_203_700_000,
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                frame: MavFrame::MAV_FRAME_GLOBAL,
                target_system: 1,
                target_component: 1,
                autocontinue: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                ..Default::default()
            });
            last = gcs.handle(10 + u64::from(seq), GCS, &item, ap, snap);
        }
        last
    }

    #[test]
    fn every_command_is_acked_and_unknown_ones_are_unsupported() {
        let (mut gcs, mut ap, snap) = setup();
        let fx = gcs.handle(
            0,
            GCS,
            &command(MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION, [0.0; 7]),
            &mut ap,
            &snap,
        );
        assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_UNSUPPORTED));
        assert_eq!(fx.out[0].target, GCS, "the ACK goes to the asker");
        let fx = gcs.handle(
            0,
            GCS,
            &command(MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, [1.0; 7]),
            &mut ap,
            &snap,
        );
        assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_ACCEPTED));
        assert!(fx
            .out
            .iter()
            .any(|o| matches!(o.msg, MavMessage::AUTOPILOT_VERSION(_))));
    }

    #[test]
    fn arming_and_modes_follow_the_autopilot() {
        let (mut gcs, mut ap, snap) = setup();
        let arm = command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        let fx = gcs.handle(0, GCS, &arm, &mut ap, &snap);
        assert_eq!(
            ack_of(&fx),
            Some(MavResult::MAV_RESULT_DENIED),
            "no fix yet"
        );
        assert!(fx.out.iter().any(|o| matches!(&o.msg, MavMessage::STATUSTEXT(t) if t.text.to_str().unwrap_or("").contains("fix"))));
        ap.set_home(GeoOrigin::from_degrees(36.0664, 120.37));
        assert_eq!(
            ack_of(&gcs.handle(0, GCS, &arm, &mut ap, &snap)),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
        assert!(ap.armed());
        let auto = command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(
            ack_of(&gcs.handle(0, GCS, &auto, &mut ap, &snap)),
            Some(MavResult::MAV_RESULT_DENIED),
            "no mission"
        );
        let fx = upload(&mut gcs, &mut ap, &snap, 3);
        assert!(fx.mission_changed);
        assert!(fx.out.iter().any(|o| matches!(&o.msg, MavMessage::MISSION_ACK(a) if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED)));
        assert_eq!(
            ack_of(&gcs.handle(0, GCS, &auto, &mut ap, &snap)),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
        assert_eq!(ap.mode(), Mode::Auto);
        let bogus = command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 99.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(
            ack_of(&gcs.handle(0, GCS, &bogus, &mut ap, &snap)),
            Some(MavResult::MAV_RESULT_DENIED)
        );
        assert_eq!(ap.mode(), Mode::Auto, "a refused mode changes nothing");
    }

    fn setpoint(type_mask: u16, lat_int: i32, lon_int: i32) -> MavMessage {
        use mavlink::dialects::ardupilotmega::{
            PositionTargetTypemask, SET_POSITION_TARGET_GLOBAL_INT_DATA,
        };
        MavMessage::SET_POSITION_TARGET_GLOBAL_INT(SET_POSITION_TARGET_GLOBAL_INT_DATA {
            type_mask: PositionTargetTypemask::from_bits_retain(type_mask),
            lat_int,
            lon_int,
            target_system: 1,
            target_component: 1,
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_INT,
            ..Default::default()
        })
    }

    #[test]
    fn setpoints_and_reposition_follow_ardupilot_rover() {
        let (mut gcs, mut ap, snap) = setup();
        ap.set_home(GeoOrigin::from_degrees(36.0664, 120.37));
        let position = 0b1101_1111_1000;
        let yaw_only = 0b1001_1111_1111;
        // Outside GUIDED a setpoint is ignored, with no mode change.
        gcs.handle(
            0,
            GCS,
            &setpoint(position, 360_700_000, 1_203_700_000),
            &mut ap,
            &snap,
        );
        assert_eq!((ap.mode(), ap.checkpoint().guided), (Mode::Hold, None));
        // DO_REPOSITION outside GUIDED needs MAV_DO_REPOSITION_FLAGS_CHANGE_MODE; 0,0 is refused.
        let repo = |flags: f32, lat: f32, lon: f32| {
            command(
                MavCmd::MAV_CMD_DO_REPOSITION,
                [-1.0, flags, 0.0, 0.0, lat, lon, 0.0],
            )
        };
        let fx = gcs.handle(0, GCS, &repo(0.0, 36.07, 120.37), &mut ap, &snap);
        assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_DENIED));
        assert_eq!(ap.mode(), Mode::Hold);
        let fx = gcs.handle(0, GCS, &repo(1.0, 0.0, 0.0), &mut ap, &snap);
        assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_DENIED));
        let fx = gcs.handle(0, GCS, &repo(1.0, 36.07, 120.37), &mut ap, &snap);
        assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_ACCEPTED));
        assert_eq!(ap.mode(), Mode::Guided);
        let target = ap.checkpoint().guided.expect("a GUIDED target");
        assert!((target.north - 400.3).abs() < 1.0, "{target:?}");
        // In GUIDED: a yaw-only setpoint with lat/lon 0 leaves the target; a position one moves it.
        let fx = gcs.handle(0, GCS, &setpoint(yaw_only, 0, 0), &mut ap, &snap);
        assert!(fx.out.is_empty(), "no ACK, no text: {:?}", fx.out);
        assert_eq!(ap.checkpoint().guided, Some(target));
        gcs.handle(
            0,
            GCS,
            &setpoint(position, 360_664_000, 1_203_700_000),
            &mut ap,
            &snap,
        );
        let moved = ap.checkpoint().guided.expect("a GUIDED target");
        assert!(moved.north.hypot(moved.east) < 1.0, "{moved:?}");
        // Acceleration not ignored: ArduPilot's text, target unchanged.
        let fx = gcs.handle(
            0,
            GCS,
            &setpoint(0b1100_0011_1000, 360_700_000, 1_203_700_000),
            &mut ap,
            &snap,
        );
        assert!(fx.out.iter().any(|o| matches!(&o.msg, MavMessage::STATUSTEXT(t) if t.text.to_str().unwrap_or("").contains("ACC_IGNORE"))));
        assert_eq!(ap.checkpoint().guided, Some(moved));
    }

    #[test]
    fn set_mode_without_the_custom_mode_flag_is_denied() {
        let (mut gcs, mut ap, snap) = setup();
        for base in [0.0, 128.0, 64.0 + 16.0] {
            let fx = gcs.handle(
                0,
                GCS,
                &command(
                    MavCmd::MAV_CMD_DO_SET_MODE,
                    [base, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                ),
                &mut ap,
                &snap,
            );
            assert_eq!(
                ack_of(&fx),
                Some(MavResult::MAV_RESULT_DENIED),
                "base {base}"
            );
            assert_eq!(ap.mode(), Mode::Hold, "LOITER (5) not entered");
        }
        let legacy = |base: u8| {
            MavMessage::SET_MODE(mavlink::dialects::ardupilotmega::SET_MODE_DATA {
                custom_mode: 0,
                target_system: 1,
                base_mode: mavlink::dialects::ardupilotmega::MavModeFlag::from_bits_retain(base),
            })
        };
        let fx = gcs.handle(0, GCS, &legacy(0), &mut ap, &snap);
        assert!(ack_of(&fx).is_none() && ap.mode() == Mode::Hold);
        let fx = gcs.handle(0, GCS, &legacy(1), &mut ap, &snap);
        assert!(ack_of(&fx).is_none(), "ArduPilot acks no SET_MODE");
        assert_eq!(ap.mode(), Mode::Manual);
    }

    #[test]
    fn do_set_mission_current_goes_through_the_mission_server() {
        let (mut gcs, mut ap, snap) = setup();
        upload(&mut gcs, &mut ap, &snap, 4);
        let set = |seq: f32, reset: f32| {
            command(
                MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
                [seq, reset, 0.0, 0.0, 0.0, 0.0, 0.0],
            )
        };
        let current = |fx: &Effects| {
            fx.out.iter().find_map(|o| match &o.msg {
                MavMessage::MISSION_CURRENT(c) => Some(c.seq),
                _ => None,
            })
        };
        let fx = gcs.handle(0, GCS, &set(2.0, 0.0), &mut ap, &snap);
        assert_eq!(
            (ack_of(&fx), current(&fx)),
            (Some(MavResult::MAV_RESULT_ACCEPTED), Some(2))
        );
        assert_eq!(ap.current_item(), 2);
        // -1: keep the item (with the reset flag: reset the mission's progress there).
        let fx = gcs.handle(0, GCS, &set(-1.0, 1.0), &mut ap, &snap);
        assert_eq!(
            (ack_of(&fx), current(&fx)),
            (Some(MavResult::MAV_RESULT_ACCEPTED), Some(2))
        );
        assert_eq!(ap.current_item(), 2);
        // Out of range: FAILED, as the server's rule says; a reset flag of 2: DENIED.
        let fx = gcs.handle(0, GCS, &set(9.0, 0.0), &mut ap, &snap);
        assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_FAILED));
        let fx = gcs.handle(0, GCS, &set(1.0, 2.0), &mut ap, &snap);
        assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_DENIED));
        assert_eq!(ap.current_item(), 2);
    }

    #[test]
    fn parameter_changes_reach_the_controller_and_are_flagged_for_saving() {
        let (mut gcs, mut ap, snap) = setup();
        let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: 3.0,
            target_system: 1,
            target_component: 1,
            param_id: crate::protocol::params::param_id("CTRL_TYPE"),
            param_type: mavlink::dialects::ardupilotmega::MavParamType::MAV_PARAM_TYPE_INT32,
        });
        let fx = gcs.handle(0, GCS, &set, &mut ap, &snap);
        assert!(fx.params_changed);
        assert_eq!(
            ap.controller_kind(),
            crate::control::ControllerKind::ArduPilot
        );
    }

    #[test]
    fn streams_go_at_their_interval_on_the_vehicle_clock() {
        let (mut gcs, mut ap, mut snap) = setup();
        snap.state = Some(State {
            surge: 2.0,
            ..Default::default()
        });
        let interval = command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [30.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(
            ack_of(&gcs.handle(0, GCS, &interval, &mut ap, &snap)),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
        let mut attitudes = 0;
        for ms in (0..5000).step_by(50) {
            snap.time_ms = ms;
            attitudes += gcs
                .telemetry(&snap, &ap, &[])
                .iter()
                .filter(|o| matches!(o.msg, MavMessage::ATTITUDE(_)))
                .count();
        }
        assert_eq!(attitudes, 50, "10 Hz for 5 s of vehicle time");
    }

    #[test]
    fn a_sailing_text_repeated_within_ten_seconds_goes_out_once() {
        use crate::guidance::{SailEvent, Tack};
        let (mut gcs, ap, mut snap) = setup();
        let beat = Event::Sail(SailEvent::StartedBeat {
            tack: Tack::Starboard,
            upwind: true,
        });
        let mut sent = Vec::new();
        for ms in [0, 4_000, 8_000, 12_000, 16_000] {
            snap.time_ms = ms;
            let texts = gcs
                .telemetry(&snap, &ap, std::slice::from_ref(&beat))
                .iter()
                .filter(|o| matches!(&o.msg, MavMessage::STATUSTEXT(t) if t.text.to_str().is_ok_and(|x| x.starts_with("Beating"))))
                .count();
            sent.push(texts);
        }
        assert_eq!(sent, vec![1, 0, 0, 1, 0]);
    }

    #[test]
    fn a_go_to_here_item_is_obeyed_in_guided_only() {
        let (mut gcs, mut ap, snap) = setup();
        ap.set_home(GeoOrigin::from_degrees(36.0664, 120.37));
        let go_to = |lat: i32| {
            MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                x: lat,
                y: 1_203_700_000,
                current: 2,
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            })
        };
        let result = |fx: &Effects| {
            fx.out.iter().find_map(|o| match &o.msg {
                MavMessage::MISSION_ACK(a) => Some(a.mavtype),
                _ => None,
            })
        };
        // In HOLD: MAV_MISSION_ERROR and nothing changes, as ArduPilot Rover.
        let fx = gcs.handle(0, GCS, &go_to(360_674_000), &mut ap, &snap);
        assert_eq!(result(&fx), Some(MavMissionResult::MAV_MISSION_ERROR));
        assert_eq!((ap.mode(), ap.checkpoint().guided), (Mode::Hold, None));
        ap.set_mode(Mode::Guided).expect("guided");
        let fx = gcs.handle(0, GCS, &go_to(360_674_000), &mut ap, &snap);
        assert_eq!(result(&fx), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
        let target = ap.checkpoint().guided.expect("a target");
        assert!((target.north - 111.2).abs() < 0.5, "{target:?}");
        assert!(gcs.missions.mission().is_empty(), "not stored as a mission");
    }

    #[test]
    fn reached_items_become_mission_item_reached_and_mission_current() {
        let (mut gcs, mut ap, snap) = setup();
        upload(&mut gcs, &mut ap, &snap, 3);
        let out = gcs.telemetry(&snap, &ap, &[Event::ItemReached(1), Event::CurrentItem(2)]);
        assert!(out
            .iter()
            .any(|o| matches!(&o.msg, MavMessage::MISSION_ITEM_REACHED(r) if r.seq == 1)));
        assert!(out
            .iter()
            .any(|o| matches!(&o.msg, MavMessage::MISSION_CURRENT(c) if c.seq == 2)));
    }

    /// A session with the emulated flight controller's parameters (SERVOn_FUNCTION, SYSID_MYGCS).
    fn fc_setup() -> (GcsSession, Autopilot, Snapshot) {
        let ap = Autopilot::new(Boat::fujin(), crate::default_params());
        let gcs = GcsSession::new(OWN, crate::flight_controller_params(), Mission::default());
        (gcs, ap, Snapshot::default())
    }

    const COMPANION: Address = (1, 191);

    #[test]
    fn the_companions_pulses_are_taken_only_armed_in_auto() {
        let (mut gcs, mut ap, mut snap) = fc_setup();
        let user_1 = command(
            MavCmd::MAV_CMD_USER_1,
            [1600.0, 1800.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        let fx = gcs.handle(0, COMPANION, &user_1, &mut ap, &snap);
        assert_eq!(
            ack_of(&fx),
            Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
        );
        assert_eq!(fx.out[0].target, COMPANION, "the ACK goes to the companion");
        at_sea(&mut snap);
        upload(&mut gcs, &mut ap, &snap, 3);
        ap.arm(true, true).expect("armed");
        ap.set_mode(Mode::Auto).expect("auto");
        let fx = gcs.handle(0, COMPANION, &user_1, &mut ap, &snap);
        assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_ACCEPTED));
        let texts: Vec<_> = fx
            .out
            .iter()
            .filter(|o| matches!(o.msg, MavMessage::STATUSTEXT(_)))
            .collect();
        assert_eq!(texts.len(), 1, "'sailmpc: companion steering' once");
        let (p, _) = gcs.servos.pulses(snap.time_ms * 1000);
        assert_eq!((p.rudder, p.sail), (Some(1600), Some(1800)));
    }

    #[test]
    fn do_set_servo_on_an_assigned_output_is_refused_with_ardupilots_text() {
        let (mut gcs, mut ap, snap) = fc_setup();
        for (channel, want) in [
            (1.0, MavResult::MAV_RESULT_FAILED),
            (4.0, MavResult::MAV_RESULT_FAILED),
            (2.0, MavResult::MAV_RESULT_ACCEPTED),
        ] {
            let msg = command(
                MavCmd::MAV_CMD_DO_SET_SERVO,
                [channel, 1500.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            );
            let fx = gcs.handle(0, GCS, &msg, &mut ap, &snap);
            assert_eq!(ack_of(&fx), Some(want), "SERVO{channel}");
            let text = fx.out.iter().find_map(|o| match &o.msg {
                MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap_or("").to_string()),
                _ => None,
            });
            let expect = (want == MavResult::MAV_RESULT_FAILED)
                .then(|| format!("ServoRelayEvent: Channel {channel} is already in use"));
            assert_eq!(text, expect);
        }
        let named = command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [251.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(
            ack_of(&gcs.handle(0, GCS, &named, &mut ap, &snap)),
            Some(MavResult::MAV_RESULT_DENIED)
        );
    }

    #[test]
    fn rc_override_is_taken_from_the_ground_station_alone() {
        let (mut gcs, mut ap, snap) = fc_setup();
        let rc = |chan1_raw, chan4_raw| {
            MavMessage::RC_CHANNELS_OVERRIDE(
                mavlink::dialects::ardupilotmega::RC_CHANNELS_OVERRIDE_DATA {
                    chan1_raw,
                    chan4_raw,
                    target_system: 1,
                    target_component: 1,
                    ..Default::default()
                },
            )
        };
        gcs.handle(0, COMPANION, &rc(1900, 1100), &mut ap, &snap);
        assert_eq!(
            gcs.rc_override,
            RcOverride::default(),
            "from system 1: dropped"
        );
        gcs.handle(0, GCS, &rc(1900, u16::MAX), &mut ap, &snap);
        assert_eq!(
            gcs.rc_override,
            RcOverride {
                rudder: Some(1900),
                sail: None
            }
        );
        gcs.handle(0, GCS, &rc(0, 1200), &mut ap, &snap);
        assert_eq!(
            gcs.rc_override,
            RcOverride {
                rudder: None,
                sail: Some(1200)
            }
        );
    }

    #[test]
    fn each_link_has_its_own_stream_rates() {
        let (mut gcs, mut ap, mut snap) = fc_setup();
        at_sea(&mut snap);
        let interval = command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [30.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        gcs.handle(0, COMPANION, &interval, &mut ap, &snap);
        let off = command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [30.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        gcs.handle(0, GCS, &off, &mut ap, &snap);
        let (mut to_gcs, mut to_companion) = (0, 0);
        for t in (0..1000).step_by(50) {
            snap.time_ms = t;
            to_gcs += count(&gcs.streams(Link::Gcs, &snap, &ap), 30);
            to_companion += count(&gcs.streams(Link::Companion, &snap, &ap), 30);
        }
        assert_eq!((to_gcs, to_companion), (0, 10), "ATTITUDE in 1 s");
    }

    fn count(out: &[Outgoing], id: u32) -> usize {
        use mavlink::Message;
        out.iter().filter(|o| o.msg.message_id() == id).count()
    }

    /// Telemetry from 0 to `ms` (exclusive) of vehicle time in 50 ms steps: messages of `id`.
    fn sent(gcs: &mut GcsSession, ap: &Autopilot, snap: &mut Snapshot, ms: u64, id: u32) -> usize {
        let start = snap.time_ms;
        let mut n = 0;
        for t in (start..start + ms).step_by(50) {
            snap.time_ms = t;
            n += count(&gcs.telemetry(snap, ap, &[]), id);
        }
        snap.time_ms = start + ms;
        n
    }

    fn interval(id: f32, us: f32) -> MavMessage {
        command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id, us, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    }

    fn at_sea(snap: &mut Snapshot) {
        snap.state = Some(State {
            surge: 2.0,
            ..Default::default()
        });
        snap.lat_lon = Some((36.0664_f64.to_radians(), 120.37_f64.to_radians()));
    }

    #[test]
    fn gps_raw_int_streams_with_the_receivers_fix_and_follows_its_interval() {
        use mavlink::dialects::ardupilotmega::GpsFixType;
        let (mut gcs, mut ap, mut snap) = setup();
        at_sea(&mut snap);
        snap.gps = Some(crate::vehicle_link::view::GpsReceiver {
            fix_type: 3,
            satellites: 12,
            eph: 100,
            epv: 150,
        });
        assert_eq!(
            sent(&mut gcs, &ap, &mut snap, 5000, 24),
            5,
            "1 Hz by default"
        );
        snap.time_ms = 0;
        let out = gcs.telemetry(&snap, &ap, &[]);
        let fx = gcs.handle(0, GCS, &interval(24.0, 200_000.0), &mut ap, &snap);
        assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_ACCEPTED));
        assert_eq!(
            sent(&mut gcs, &ap, &mut snap, 2000, 24),
            10,
            "5 Hz once asked"
        );
        let gps = out
            .iter()
            .chain(gcs.telemetry(&snap, &ap, &[]).iter())
            .find_map(|o| match &o.msg {
                MavMessage::GPS_RAW_INT(g) => Some(g.clone()),
                _ => None,
            })
            .expect("a GPS_RAW_INT");
        assert_eq!(gps.fix_type, GpsFixType::GPS_FIX_TYPE_3D_FIX);
        assert_eq!((gps.satellites_visible, gps.eph, gps.epv), (12, 100, 150));
        assert_eq!((gps.lat, gps.lon), (360_664_000, 1_203_700_000));
        assert_eq!((gps.vel, gps.cog), (200, 0), "2 m/s heading north");
        // No receiver report yet: a position is a 3D fix, the rest unknown.
        snap.gps = None;
        let MavMessage::GPS_RAW_INT(g) =
            telemetry::stream(GPS_RAW_INT_DATA::ID, &snap, &ap).remove(0)
        else {
            panic!("not GPS_RAW_INT")
        };
        assert_eq!(g.fix_type, GpsFixType::GPS_FIX_TYPE_3D_FIX);
        assert_eq!((g.satellites_visible, g.eph), (u8::MAX, u16::MAX));
        snap.lat_lon = None;
        let MavMessage::GPS_RAW_INT(g) =
            telemetry::stream(GPS_RAW_INT_DATA::ID, &snap, &ap).remove(0)
        else {
            panic!("not GPS_RAW_INT")
        };
        assert_eq!(
            (g.fix_type, g.lat, g.lon),
            (GpsFixType::GPS_FIX_TYPE_NO_FIX, 0, 0)
        );
    }

    #[test]
    fn sys_status_says_what_the_boat_has_and_mavsdks_checks_pass_at_sea() {
        use mavlink::dialects::ardupilotmega::MavSysStatusSensor as S;
        let (_, mut ap, mut snap) = setup();
        let status = |snap: &Snapshot, ap: &Autopilot| match telemetry::stream(
            SYS_STATUS_DATA::ID,
            snap,
            ap,
        )
        .remove(0)
        {
            MavMessage::SYS_STATUS(s) => s,
            _ => panic!("not SYS_STATUS"),
        };
        // What MAVSDK's health_all_ok and is_armable read.
        let needed = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
            | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | S::MAV_SYS_STATUS_SENSOR_3D_MAG
            | S::MAV_SYS_STATUS_SENSOR_GPS
            | S::MAV_SYS_STATUS_PREARM_CHECK;
        let s = status(&snap, &ap);
        assert!(s
            .onboard_control_sensors_present
            .contains(needed | S::MAV_SYS_STATUS_AHRS));
        assert_eq!(
            s.onboard_control_sensors_enabled,
            s.onboard_control_sensors_present
        );
        assert!(s.onboard_control_sensors_health.is_empty(), "nothing yet");
        assert!(!s
            .onboard_control_sensors_present
            .intersects(S::MAV_SYS_STATUS_SENSOR_RC_RECEIVER | S::MAV_SYS_STATUS_SENSOR_BATTERY));
        at_sea(&mut snap);
        let s = status(&snap, &ap);
        assert!(!s
            .onboard_control_sensors_health
            .contains(S::MAV_SYS_STATUS_PREARM_CHECK));
        ap.set_home(GeoOrigin::from_degrees(36.0664, 120.37));
        let s = status(&snap, &ap);
        assert!(s.onboard_control_sensors_health.contains(needed), "{s:?}");
        snap.gps = Some(crate::vehicle_link::view::GpsReceiver {
            fix_type: 1,
            ..Default::default()
        });
        let s = status(&snap, &ap);
        assert!(
            !s.onboard_control_sensors_health
                .contains(S::MAV_SYS_STATUS_SENSOR_GPS),
            "no fix"
        );
    }

    #[test]
    fn home_position_streams_once_asked_for() {
        let (mut gcs, mut ap, mut snap) = setup();
        ap.set_home(GeoOrigin::from_degrees(36.0664, 120.37));
        assert_eq!(
            sent(&mut gcs, &ap, &mut snap, 5000, 242),
            1,
            "once when home is set"
        );
        let fx = gcs.handle(0, GCS, &interval(242.0, 1_000_000.0), &mut ap, &snap);
        assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_ACCEPTED));
        assert_eq!(sent(&mut gcs, &ap, &mut snap, 5000, 242), 5, "then at 1 Hz");
        let fx = gcs.handle(0, GCS, &interval(242.0, -1.0), &mut ap, &snap);
        assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_ACCEPTED));
        assert_eq!(sent(&mut gcs, &ap, &mut snap, 5000, 242), 0, "and stops");
    }

    #[test]
    fn request_data_stream_sets_one_groups_rates() {
        use mavlink::dialects::ardupilotmega::{MavDataStream, REQUEST_DATA_STREAM_DATA};
        let (mut gcs, mut ap, mut snap) = setup();
        at_sea(&mut snap);
        let request = |stream, rate| {
            MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
                req_message_rate: rate,
                target_system: 1,
                target_component: 1,
                req_stream_id: stream,
                start_stop: 1,
            })
        };
        gcs.handle(
            0,
            GCS,
            &request(MavDataStream::MAV_DATA_STREAM_EXTRA1, 10),
            &mut ap,
            &snap,
        );
        gcs.handle(
            0,
            GCS,
            &request(MavDataStream::MAV_DATA_STREAM_EXTRA3, 1),
            &mut ap,
            &snap,
        );
        assert_eq!(
            sent(&mut gcs, &ap, &mut snap, 2000, 30),
            20,
            "ATTITUDE at EXTRA1's 10 Hz"
        );
        assert_eq!(
            sent(&mut gcs, &ap, &mut snap, 2000, 33),
            4,
            "GLOBAL_POSITION_INT untouched"
        );
    }
}
