//! The ground station of a run on ArduPilot's firmware, socket-free: what a user does with
//! QGroundControl or MAVProxy before and during a mission, as a state machine on the flight
//! controller's clock.
//!
//! The phases, each entered once:
//!
//! 1. **Heartbeat**: the first HEARTBEAT of the flight controller (system `fc.0`, component 1)
//!    starts everything: the streams this station needs (SYSTEM_TIME at 25 Hz, so that every
//!    event is stamped on the flight controller's clock within 40 ms, the fastest Rover's 50 Hz
//!    loop sends it; MISSION_CURRENT at 2 Hz)
//!    and the mission upload ([`MissionUploader`]).
//! 2. **Arming**: MAV_CMD_COMPONENT_ARM_DISARM every second of vehicle time until the
//!    HEARTBEAT says armed, then waiting for the EKF to say it uses GPS (Rover arms in HOLD
//!    without a position, but refuses AUTO until it has one). ArduPilot refuses an arm at
//!    first ("Arm: System not initialised", "PreArm: ..."); the last refusal is kept for the
//!    error. [`GcsEvent::Armed`] comes when both hold.
//! 3. **Engaging**: MAV_CMD_DO_SET_MODE AUTO every second until it is ACCEPTED or the
//!    HEARTBEAT says AUTO: the mission starts ([`GcsEvent::AutoEngaged`]).
//! 4. **Sailing**: MISSION_ITEM_REACHED stamps each arrival; the last item ends the mission.
//!    A mode other than AUTO afterwards (a failsafe, the pilot) is reported.
//!
//! A flight controller that is not armed in AUTO by [`GroundStation::engage_by_ms`] of its own
//! time fails the run, naming the phase and ArduPilot's last refusal.

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, MISSION_CURRENT_DATA, SYSTEM_TIME_DATA,
};
use mavlink::MessageData;

use crate::protocol::commands::command_long_to;
use crate::protocol::mission::Mission;
use crate::protocol::mission_upload::{MissionUploader, UploadOutcome};
use crate::protocol::{Address, Outgoing};
use crate::vehicle_link::view::VehicleView;

/// ArduPilot Rover's AUTO mode number (Rover/mode.h).
pub const AUTO_MODE: u32 = 10;
/// MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: DO_SET_MODE's param1 for a custom (ArduPilot) mode.
const CUSTOM_MODE_ENABLED: f32 = 1.0;
/// Vehicle time between arming, mode or upload attempts, ms.
pub const RETRY_MS: u64 = 1000;
/// What ArduPilot says once its EKF has a position (EKF3's STATUSTEXT "EKF3 IMU0 is using
/// GPS"): AUTO is refused before.
pub const POSITION_TEXT: &str = "is using GPS";
/// Uploads refused before the run fails.
pub const UPLOAD_TRIES: u32 = 10;
/// The default limit for being armed in AUTO, vehicle time since boot, ms: ArduPilot's EKF
/// takes about 41 s of physics time to use GPS; five times that is a firmware that will not
/// arm.
pub const ENGAGE_BY_MS: u64 = 200_000;

/// Where the station is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Waiting for the flight controller's first HEARTBEAT.
    Heartbeat,
    /// Writing the mission.
    Uploading,
    /// Asking to arm.
    Arming,
    /// Asking for AUTO.
    Engaging,
    /// The mission runs.
    Sailing,
    /// The last item was reached.
    Complete,
    /// The run cannot go on ([`GcsEvent::Failed`] says why).
    Failed,
}

impl Phase {
    fn name(self) -> &'static str {
        match self {
            Phase::Heartbeat => "waiting for the flight controller's HEARTBEAT",
            Phase::Uploading => "uploading the mission",
            Phase::Arming => "arming",
            Phase::Engaging => "switching to AUTO",
            Phase::Sailing => "sailing",
            Phase::Complete => "mission complete",
            Phase::Failed => "failed",
        }
    }
}

/// What happened, with the flight controller's time, ms since its boot.
#[derive(Debug, Clone, PartialEq)]
pub enum GcsEvent {
    /// The flight controller stored the mission (items, home included).
    Uploaded(u16),
    /// The HEARTBEAT said armed.
    Armed(u64),
    /// AUTO was accepted: the mission starts.
    AutoEngaged(u64),
    /// MISSION_ITEM_REACHED for the item.
    Reached {
        /// The item's seq (0 is home).
        seq: u16,
        /// When, ms.
        time_ms: u64,
    },
    /// The last item was reached.
    MissionComplete(u64),
    /// The mode left AUTO while sailing (a failsafe, the pilot, the end of the mission).
    LeftAuto {
        /// The new mode number.
        mode: u32,
        /// When, ms.
        time_ms: u64,
    },
    /// A STATUSTEXT from the flight controller's system (any component).
    Text {
        /// The text.
        text: String,
        /// When, ms.
        time_ms: u64,
    },
    /// The run cannot go on.
    Failed(String),
}

/// The ground station.
#[derive(Debug)]
pub struct GroundStation {
    own: Address,
    fc: Address,
    view: VehicleView,
    phase: Phase,
    mission: Mission,
    uploader: MissionUploader,
    next_try_ms: u64,
    upload_tries: u32,
    /// The HEARTBEAT said armed (while arming).
    armed_seen: bool,
    /// When the EKF said it uses GPS.
    position_at: Option<u64>,
    last_refusal: Option<String>,
    was_auto: bool,
    /// Vehicle time by which the flight controller must be armed in AUTO, ms.
    pub engage_by_ms: u64,
    /// AUTO is asked for only once [`Self::engage_now`] says so (the caller first stops the
    /// flight controller's clock, so the mission starts at a frame of its choosing).
    pub engage_on_request: bool,
    engage_requested: bool,
    events: Vec<GcsEvent>,
}

impl GroundStation {
    /// A station `own` that will upload `mission` (item 0 home) to the flight controller `fc`,
    /// arm it and start the mission.
    pub fn new(own: Address, fc: Address, mission: Mission) -> Self {
        GroundStation {
            own,
            fc,
            view: VehicleView::new(fc.0),
            phase: Phase::Heartbeat,
            mission,
            uploader: MissionUploader::new(own, fc),
            next_try_ms: 0,
            upload_tries: 0,
            armed_seen: false,
            position_at: None,
            last_refusal: None,
            was_auto: false,
            engage_by_ms: ENGAGE_BY_MS,
            engage_on_request: false,
            engage_requested: false,
            events: Vec::new(),
        }
    }

    /// Where the station is.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The flight controller as this station sees it.
    pub fn view(&self) -> &VehicleView {
        &self.view
    }

    /// The flight controller's time, ms since its boot, from its timed messages.
    pub fn time_ms(&self) -> u64 {
        self.view.time_ms()
    }

    /// What happened since the last call.
    pub fn take_events(&mut self) -> Vec<GcsEvent> {
        std::mem::take(&mut self.events)
    }

    fn command(&self, command: MavCmd, p: [f32; 7]) -> Outgoing {
        Outgoing::to(self.fc, command_long_to(self.fc, command, p))
    }

    fn interval(&self, id: u32, hz: f32) -> Outgoing {
        let us = 1e6 / hz;
        self.command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id as f32, us, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    }

    fn fail(&mut self, why: String) {
        self.phase = Phase::Failed;
        self.events.push(GcsEvent::Failed(why));
    }

    /// Takes one message from `from`; returns what to send.
    pub fn handle(&mut self, from: Address, msg: &MavMessage) -> Vec<Outgoing> {
        if from.0 != self.fc.0 {
            return Vec::new();
        }
        self.view.fold(from, msg);
        let now = self.view.time_ms();
        let mut out = Vec::new();
        match msg {
            MavMessage::STATUSTEXT(t) => {
                let text = t
                    .text
                    .to_str()
                    .unwrap_or("")
                    .trim_end_matches('\0')
                    .to_string();
                if text.starts_with("Arm") || text.starts_with("PreArm") {
                    self.last_refusal = Some(text.clone());
                }
                if text.contains(POSITION_TEXT) && self.position_at.is_none() {
                    self.position_at = Some(now);
                    self.armed_and_positioned(now);
                }
                self.events.push(GcsEvent::Text { text, time_ms: now });
            }
            MavMessage::HEARTBEAT(_) if from == self.fc => {
                if self.phase == Phase::Heartbeat {
                    out.push(self.interval(SYSTEM_TIME_DATA::ID, 25.0));
                    out.push(self.interval(MISSION_CURRENT_DATA::ID, 2.0));
                    out.extend(self.uploader.start(self.mission.clone(), now));
                    self.phase = Phase::Uploading;
                }
                self.follow_heartbeat(now);
            }
            MavMessage::COMMAND_ACK(ack)
                if from == self.fc
                    && ack.command == MavCmd::MAV_CMD_DO_SET_MODE
                    && ack.result == MavResult::MAV_RESULT_ACCEPTED
                    && self.phase == Phase::Engaging =>
            {
                self.engaged(now);
            }
            MavMessage::MISSION_ITEM_REACHED(r) if from == self.fc => {
                if matches!(self.phase, Phase::Sailing | Phase::Complete) {
                    self.events.push(GcsEvent::Reached {
                        seq: r.seq,
                        time_ms: now,
                    });
                    let last = self.mission.items.len().saturating_sub(1) as u16;
                    if r.seq == last && self.phase == Phase::Sailing {
                        self.phase = Phase::Complete;
                        self.events.push(GcsEvent::MissionComplete(now));
                    }
                }
            }
            _ => {}
        }
        if self.phase == Phase::Uploading {
            let step = self.uploader.handle(from, msg, now);
            out.extend(step.out);
            if let Some(outcome) = step.outcome {
                self.uploaded(outcome, now);
            }
        }
        out
    }

    fn uploaded(&mut self, outcome: UploadOutcome, now: u64) {
        match outcome {
            UploadOutcome::Accepted(n) => {
                self.events.push(GcsEvent::Uploaded(n));
                self.phase = Phase::Arming;
                self.next_try_ms = now;
            }
            // ArduPilot refuses an upload while it is still starting (MAV_MISSION_NO_SPACE
            // in its first instants): try again a second later, a few times.
            UploadOutcome::Failed(e) if self.upload_tries < UPLOAD_TRIES => {
                self.last_refusal = Some(e.to_string());
                self.upload_tries += 1;
                self.next_try_ms = now + RETRY_MS;
            }
            UploadOutcome::Failed(e) => {
                self.fail(format!("{e} (after {} attempts)", self.upload_tries + 1))
            }
        }
    }

    /// Armed with the EKF using GPS: AUTO can be asked for (Rover arms in HOLD before its EKF
    /// has a position, and refuses AUTO until it has one).
    fn armed_and_positioned(&mut self, now: u64) {
        if self.phase == Phase::Arming && self.armed_seen && self.position_at.is_some() {
            self.events.push(GcsEvent::Armed(now));
            self.phase = Phase::Engaging;
            self.next_try_ms = now;
        }
    }

    fn engaged(&mut self, now: u64) {
        self.phase = Phase::Sailing;
        self.was_auto = true;
        self.events.push(GcsEvent::AutoEngaged(now));
    }

    fn follow_heartbeat(&mut self, now: u64) {
        let Some(hb) = self.view.heartbeat() else {
            return;
        };
        let (armed, mode) = (hb.value.armed, hb.value.custom_mode);
        match self.phase {
            Phase::Arming if armed => {
                self.armed_seen = true;
                self.armed_and_positioned(now);
            }
            Phase::Engaging if armed && mode == AUTO_MODE => self.engaged(now),
            // ArduPilot now and then undoes an arm at once ("Throttle disarmed"): again.
            Phase::Engaging if !armed => {
                self.phase = Phase::Arming;
                self.armed_seen = false;
                self.next_try_ms = now;
            }
            Phase::Sailing | Phase::Complete => {
                let auto = armed && mode == AUTO_MODE;
                if self.was_auto && !auto {
                    self.events.push(GcsEvent::LeftAuto { mode, time_ms: now });
                }
                self.was_auto = auto;
            }
            _ => {}
        }
    }

    /// Retries what is due on the flight controller's clock; fails a flight controller that is
    /// not armed in AUTO by [`Self::engage_by_ms`].
    pub fn poll(&mut self) -> Vec<Outgoing> {
        let now = self.view.time_ms();
        let waiting = matches!(
            self.phase,
            Phase::Heartbeat | Phase::Uploading | Phase::Arming | Phase::Engaging
        );
        if waiting && now > self.engage_by_ms {
            let refusal = self
                .last_refusal
                .as_deref()
                .map(|r| format!("; ArduPilot's last refusal: \"{r}\""))
                .unwrap_or_default();
            let why = format!(
                "the flight controller was not armed in AUTO after {:.0} s of its time (still {}){refusal}",
                now as f64 / 1000.0,
                self.phase.name()
            );
            self.fail(why);
            return Vec::new();
        }
        let mut out = Vec::new();
        match self.phase {
            Phase::Uploading if !self.uploader.is_running() && now >= self.next_try_ms => {
                out.extend(self.uploader.start(self.mission.clone(), now));
            }
            Phase::Uploading => {
                let step = self.uploader.poll(now);
                out.extend(step.out);
                if let Some(outcome) = step.outcome {
                    self.uploaded(outcome, now);
                }
            }
            Phase::Arming if now >= self.next_try_ms => {
                self.next_try_ms = now + RETRY_MS;
                out.push(self.command(
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                ));
            }
            Phase::Engaging
                if now >= self.next_try_ms
                    && (self.engage_requested || !self.engage_on_request) =>
            {
                self.next_try_ms = now + RETRY_MS;
                out.push(self.command(
                    MavCmd::MAV_CMD_DO_SET_MODE,
                    [
                        CUSTOM_MODE_ENABLED,
                        AUTO_MODE as f32,
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                    ],
                ));
            }
            _ => {}
        }
        out
    }

    /// Our (system, component) ids.
    pub fn own(&self) -> Address {
        self.own
    }

    /// With [`Self::engage_on_request`]: ask for AUTO now (armed, its clock stopped by the
    /// caller); later attempts follow every [`RETRY_MS`] until it is accepted.
    pub fn engage_now(&mut self) -> Vec<Outgoing> {
        if self.phase != Phase::Engaging {
            return Vec::new();
        }
        self.engage_requested = true;
        self.next_try_ms = 0;
        self.poll()
    }

    /// Where the station is, in words (for errors).
    pub fn phase_name(&self) -> &'static str {
        self.phase.name()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{
        MavAutopilot, MavModeFlag, MavState, MavType, COMMAND_ACK_DATA, HEARTBEAT_DATA,
        MISSION_ITEM_REACHED_DATA, STATUSTEXT_DATA,
    };

    use crate::protocol::mission::MissionServer;

    const GCS: Address = (255, 190);
    const FC: Address = (1, 1);

    fn plan() -> Mission {
        Mission::from_wpl(include_str!("../../scenarios/four_point.waypoints")).expect("plan")
    }

    fn heartbeat(armed: bool, mode: u32) -> MavMessage {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: mode,
            mavtype: MavType::MAV_TYPE_SURFACE_BOAT,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: base,
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        })
    }

    fn time(ms: u32) -> MavMessage {
        MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: 0,
            time_boot_ms: ms,
        })
    }

    /// A stand-in flight controller: the real mission server, arming from `ready_ms` on (in
    /// HOLD, before its "EKF" has a position), saying it uses GPS at `gps_ms`, AUTO only when
    /// armed.
    struct Fc {
        missions: MissionServer,
        armed: bool,
        mode: u32,
        ready_ms: u32,
        gps_ms: u32,
    }

    fn text(s: &str) -> MavMessage {
        MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity: mavlink::dialects::ardupilotmega::MavSeverity::MAV_SEVERITY_INFO,
            text: s.into(),
            id: 0,
            chunk_seq: 0,
        })
    }

    impl Fc {
        fn answer(&mut self, now: u32, o: &Outgoing) -> Vec<MavMessage> {
            if let MavMessage::COMMAND_LONG(c) = &o.msg {
                let result = match c.command {
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if now >= self.ready_ms => {
                        self.armed = true;
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                        return vec![MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                            severity:
                                mavlink::dialects::ardupilotmega::MavSeverity::MAV_SEVERITY_CRITICAL,
                            text: "Arm: System not initialised".into(),
                            id: 0,
                            chunk_seq: 0,
                        })];
                    }
                    MavCmd::MAV_CMD_DO_SET_MODE if self.armed => {
                        self.mode = c.param2 as u32;
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    _ => MavResult::MAV_RESULT_ACCEPTED,
                };
                return vec![MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                    command: c.command,
                    result,
                    progress: 0,
                    result_param2: 0,
                    target_system: GCS.0,
                    target_component: GCS.1,
                })];
            }
            self.missions
                .handle(u64::from(now), GCS, &o.msg)
                .into_iter()
                .map(|o| o.msg)
                .collect()
        }
    }

    fn run_until_sailing(ready_ms: u32, limit_ms: u32) -> (GroundStation, Vec<GcsEvent>, Fc) {
        run_with_gps_at(ready_ms, ready_ms, limit_ms)
    }

    fn run_with_gps_at(
        ready_ms: u32,
        gps_ms: u32,
        limit_ms: u32,
    ) -> (GroundStation, Vec<GcsEvent>, Fc) {
        let mut gcs = GroundStation::new(GCS, FC, plan());
        let mut fc = Fc {
            missions: MissionServer::new(FC),
            armed: false,
            mode: 4,
            ready_ms,
            gps_ms,
        };
        let mut events = Vec::new();
        for now in (0..limit_ms).step_by(20) {
            let mut inbound = vec![time(now)];
            if now % 1000 == 0 {
                inbound.push(heartbeat(fc.armed, fc.mode));
            }
            if now == fc.gps_ms {
                inbound.push(text("EKF3 IMU0 is using GPS"));
            }
            let mut out = Vec::new();
            for m in inbound {
                out.extend(gcs.handle(FC, &m));
            }
            out.extend(gcs.poll());
            while !out.is_empty() {
                let mut next = Vec::new();
                for o in &out {
                    for reply in fc.answer(now, o) {
                        next.extend(gcs.handle(FC, &reply));
                    }
                }
                out = next;
            }
            events.extend(gcs.take_events());
            if matches!(gcs.phase(), Phase::Sailing | Phase::Failed) {
                break;
            }
        }
        (gcs, events, fc)
    }

    #[test]
    fn it_uploads_arms_when_the_fc_is_ready_then_engages_auto() {
        let (gcs, events, fc) = run_until_sailing(41_000, 100_000);
        assert_eq!(gcs.phase(), Phase::Sailing, "{events:?}");
        assert_eq!(fc.missions.mission(), &plan());
        let armed = events.iter().find_map(|e| match e {
            GcsEvent::Armed(t) => Some(*t),
            _ => None,
        });
        let auto = events.iter().find_map(|e| match e {
            GcsEvent::AutoEngaged(t) => Some(*t),
            _ => None,
        });
        // Armed at the first attempt after the FC was ready (attempts every second), seen at
        // the next HEARTBEAT; AUTO at the attempt that follows.
        let armed = armed.expect("armed");
        assert!((41_000..=43_000).contains(&armed), "{armed}");
        assert!(auto.expect("auto") >= armed);
        assert!(events
            .iter()
            .any(|e| matches!(e, GcsEvent::Uploaded(n) if usize::from(*n) == plan().items.len())));
    }

    #[test]
    fn auto_waits_for_the_ekf_to_use_gps_though_the_fc_arms_before() {
        let (gcs, events, _) = run_with_gps_at(2_000, 41_000, 100_000);
        assert_eq!(gcs.phase(), Phase::Sailing, "{events:?}");
        let armed = events.iter().find_map(|e| match e {
            GcsEvent::Armed(t) => Some(*t),
            _ => None,
        });
        assert_eq!(armed, Some(41_000), "armed and positioned: {events:?}");
    }

    #[test]
    fn a_fc_that_never_arms_fails_the_run_with_its_last_refusal() {
        let (gcs, events, _) = run_until_sailing(u32::MAX, 300_000);
        assert_eq!(gcs.phase(), Phase::Failed);
        let Some(GcsEvent::Failed(why)) = events.last() else {
            panic!("the failure is the last event: {:?}", events.last());
        };
        assert!(
            why.contains("not armed in AUTO") && why.contains("arming"),
            "{why}"
        );
        assert!(why.contains("Arm: System not initialised"), "{why}");
    }

    #[test]
    fn arrivals_are_stamped_on_the_fc_clock_and_the_last_one_completes() {
        let (mut gcs, _, _) = run_until_sailing(1_000, 100_000);
        assert_eq!(gcs.phase(), Phase::Sailing);
        let last = plan().items.len() as u16 - 1;
        for (seq, t) in (1..=last).zip([70_020u32, 150_040, 230_000, 310_000]) {
            gcs.handle(FC, &time(t));
            gcs.handle(
                FC,
                &MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq }),
            );
        }
        let events = gcs.take_events();
        assert!(events.contains(&GcsEvent::Reached {
            seq: 1,
            time_ms: 70_020
        }));
        assert_eq!(events.last(), Some(&GcsEvent::MissionComplete(310_000)));
        assert_eq!(gcs.phase(), Phase::Complete);
        // Leaving AUTO afterwards (ArduPilot holds at the end) is reported.
        gcs.handle(FC, &heartbeat(true, 4));
        assert!(gcs.take_events().contains(&GcsEvent::LeftAuto {
            mode: 4,
            time_ms: 310_000
        }));
    }
}
