//! The flight controller's ground-station session as one socket-free state machine: the mission,
//! parameter and FTP (the parameter file) microservices, the commands, and the telemetry
//! schedule, wired to the autopilot.
//! The GCS link hands it each inbound message with the wall time (protocol timeouts are the
//! GCS's, in wall time); the control loop hands it the vehicle time and the autopilot's events
//! (telemetry rates are the vehicle's, so they hold in lockstep).

use mavlink::dialects::ardupilotmega::{
    MavMessage, MavResult, MavSeverity, MissionState, AUTOPILOT_VERSION_DATA, COMMAND_INT_DATA,
    COMMAND_LONG_DATA, HEARTBEAT_DATA, HOME_POSITION_DATA, MISSION_CURRENT_DATA,
    MISSION_ITEM_INT_DATA,
};
use mavlink::MessageData;

use crate::params::ParamStore;
use crate::protocol::commands::{self, Request};
use crate::protocol::mission::{Mission, MissionEvent, MissionMode, MissionServer};
use crate::protocol::params::ParamServer;
use crate::protocol::{status_text, Address, Outgoing};

mod reports;

use super::servo_gate::{may_steer, ServoGate};
use super::telemetry::{self, Snapshot};
use crate::autopilot::{Autopilot, Event, Mode, Progress};
use crate::protocol::streams::Schedule;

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
            schedule: super::streams::schedule(),
            port_schedule: super::streams::schedule(),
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
        if let Some(out) = self.rc_override(from, msg) {
            fx.out.extend(out);
            return fx;
        }
        if let Some(decoded) = commands::decode(self.own, msg) {
            let first = decoded.request.reply_precedes_ack();
            let (result, extra) = self.apply(from, decoded.request, ap, snap);
            let ack = decoded.ack.map(|cmd| commands::ack(from, cmd, result));
            if first {
                fx.out.extend(extra.into_iter().chain(ack));
            } else {
                fx.out.extend(ack.into_iter().chain(extra));
            }
            // DO_SET_MISSION_CURRENT goes through the mission server, which queues the event.
            self.mission_events(ap, &mut fx);
        }
        fx
    }

    /// RC_CHANNELS_OVERRIDE as ArduPilot takes it (the emulated flight controller's
    /// SYSID_MYGCS, when its parameters have it): from the ground station alone, dropped
    /// without a word otherwise; 0 releases a channel, UINT16_MAX leaves it alone. None: not
    /// an override for this vehicle.
    fn rc_override(&mut self, from: Address, msg: &MavMessage) -> Option<Vec<Outgoing>> {
        use crate::protocol::outputs;
        let MavMessage::RC_CHANNELS_OVERRIDE(m) = msg else {
            return None;
        };
        if !crate::protocol::addressed_to(self.own, m.target_system, m.target_component) {
            return None;
        }
        let store = self.params.store();
        // ArduPilot takes overrides from its ground station only (`msg.sysid !=
        // sysid_my_gcs()`: dropped without a word).
        if store.get(outputs::SYSID_MYGCS).is_some() && from.0 == outputs::sysid_mygcs(store) {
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

    /// MAV_CMD_USER_1 (as the script takes it): the companion's servo pulses, taken only while
    /// it may steer; the result and the script's STATUSTEXT.
    fn companion_servos(
        &mut self,
        params: [f32; 3],
        ap: &Autopilot,
        snap: &Snapshot,
    ) -> (MavResult, Vec<Outgoing>) {
        let allowed = may_steer(ap.armed(), ap.mode());
        let now_us = snap.time_ms * 1000;
        let (result, text) = self.servos.command(params, allowed, now_us);
        let text = text.map(|t| status_text(MavSeverity::MAV_SEVERITY_INFO, t));
        (result, text.into_iter().collect())
    }

    /// MAV_CMD_DO_SET_SERVO as ArduPilot answers it from its servo code (the emulated flight
    /// controller's SERVOn_FUNCTION, when its parameters have them): refused on an output a
    /// function drives, accepted on a free one, which drives nothing on this boat. Without
    /// the parameters: not implemented.
    fn set_servo(&self, channel: f32, pwm: f32) -> (MavResult, Vec<Outgoing>) {
        use crate::protocol::outputs;
        let store = self.params.store();
        if store.get(outputs::SERVO_FUNCTIONS[0]).is_none() {
            return (MavResult::MAV_RESULT_UNSUPPORTED, Vec::new());
        }
        let (result, text) = outputs::do_set_servo(&outputs::servo_functions(store), channel, pwm)
            .map_or_else(
                |refused| refused,
                |_| (MavResult::MAV_RESULT_ACCEPTED, None),
            );
        let text = text.map(|t| status_text(MavSeverity::MAV_SEVERITY_INFO, &t));
        (result, text.into_iter().collect())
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
    // MISSION_ITEM is deprecated, but old ground stations still upload with it.
    #[allow(deprecated)]
    pub fn undecodable(&mut self, from: Address, frame: &crate::link::RawFrame) -> Undecodable {
        use mavlink::dialects::ardupilotmega::MavMissionResult;
        let for_us = |sys: u8, comp: u8| crate::protocol::addressed_to(self.own, sys, comp);
        match frame.message_id {
            // COMMAND_INT and COMMAND_LONG: command u16 at 28, targets at 30 and 31.
            COMMAND_INT_DATA::ID | COMMAND_LONG_DATA::ID
                if for_us(frame.byte(30), frame.byte(31)) =>
            {
                Undecodable::Command {
                    command: frame.u16_at(28),
                    result: MavResult::MAV_RESULT_UNSUPPORTED,
                }
            }
            // MISSION_ITEM and MISSION_ITEM_INT: seq at 28, targets 32 and 33, frame 34.
            mavlink::dialects::ardupilotmega::MISSION_ITEM_DATA::ID | MISSION_ITEM_INT_DATA::ID
                if for_us(frame.byte(32), frame.byte(33)) =>
            {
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
                let now_us = snap.time_ms * 1000;
                let (result, text) =
                    self.schedule_for(from)
                        .set_message_interval(id, interval_us, now_us);
                let text = text.map(|t| status_text(MavSeverity::MAV_SEVERITY_INFO, &t));
                (result, text.into_iter().collect())
            }
            Request::GetMessageInterval(id) => {
                let (result, reply) = self.schedule_for(from).message_interval(id);
                (result, vec![Outgoing::to(from, reply)])
            }
            Request::SetServo { channel, pwm } => self.set_servo(channel, pwm),
            Request::ServoContract(params) => self.companion_servos(params, ap, snap),
            // The emulated flight controller does not reboot (its state is the sim's).
            Request::Reboot { .. } => (MAV_RESULT_UNSUPPORTED, vec![]),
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
                let now_us = snap.time_ms * 1000;
                self.schedule_for(from)
                    .request_data_stream(stream, rate_hz, start, now_us);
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

    /// Mission re-requests and paced parameter lists due at `wall_ms`.
    pub fn poll(&mut self, wall_ms: u64) -> Vec<Outgoing> {
        let mut out = self.missions.poll(wall_ms);
        out.extend(self.params.poll(wall_ms));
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

#[cfg(test)]
#[allow(deprecated)] // REQUEST_AUTOPILOT_CAPABILITIES: QGC still sends it
mod tests;
