//! The vehicle's side of the mission protocol: [`MissionServer`] holds the stored plan,
//! dispatches each mission message and answers the ones that need no transfer state
//! (current item, guided items, ACK, clear). Uploads and downloads are in `upload.rs` and
//! `download.rs`.

use mavlink::dialects::ardupilotmega::{
    MavMessage, MavMissionResult, MavMissionType, MavResult, MavSeverity, MissionState,
    MISSION_CURRENT_DATA, MISSION_ITEM_REACHED_DATA,
};
use thiserror::Error;

use super::super::{addressed_to, status_text, Address, Outgoing};
use super::download::Download;
use super::messages::{ack, ack_mission, is_fence_or_rally};
use super::upload::Upload;
use super::{InvalidItem, Mission, MissionItem};

/// Timeouts and limits of the mission protocol; the defaults are the spec's recommendation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MissionConfig {
    /// Wait for item 0 after MISSION_COUNT before asking again (1500 ms).
    pub first_item_timeout_ms: u64,
    /// Wait for each later item before asking again (250 ms).
    pub item_timeout_ms: u64,
    /// Requests repeated for one item before the upload is cancelled (5).
    pub max_retries: u8,
    /// Silence after which a download stops blocking other partners (3000 ms: two of a
    /// GCS's 1500 ms re-requests).
    pub download_idle_ms: u64,
    /// Largest upload accepted, home included; more is refused with NO_SPACE.
    pub max_items: u16,
}

impl Default for MissionConfig {
    fn default() -> Self {
        MissionConfig {
            first_item_timeout_ms: 1500,
            item_timeout_ms: 250,
            max_retries: 5,
            download_idle_ms: 3000,
            max_items: 2000,
        }
    }
}

impl MissionConfig {
    pub(super) fn timeout_for(&self, seq: u16) -> u64 {
        if seq == 0 {
            self.first_item_timeout_ms
        } else {
            self.item_timeout_ms
        }
    }
}

/// MISSION_CURRENT.mission_mode: whether the vehicle is in a mode that runs the mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MissionMode {
    /// Not known.
    #[default]
    Unknown = 0,
    /// In a mission mode (AUTO).
    InMissionMode = 1,
    /// Not in a mission mode; the mission is suspended.
    Suspended = 2,
}

/// Something the vehicle must act on after the server handled a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionEvent {
    /// The mission was replaced or cleared by a GCS: persist it and re-plan.
    Changed,
    /// A GCS chose the item to head for; `reset` asks to restart the mission from there.
    CurrentSet {
        /// The item now current.
        seq: u16,
        /// Whether the mission restarts (seq 0, or DO_SET_MISSION_CURRENT param2 = 1).
        reset: bool,
    },
    /// A "go to here" item (current = 2): sail to this point if in GUIDED, and answer
    /// `partner` with [`MissionServer::guided_ack`].
    GoTo {
        /// Who asked, for the ACK.
        partner: Address,
        /// Latitude, degE7.
        lat_e7: i32,
        /// Longitude, degE7.
        lon_e7: i32,
    },
}

/// A seq that names no item the vehicle can head for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("mission seq {seq} out of range ({len} items)")]
pub struct SeqOutOfRange {
    /// The seq asked for.
    pub seq: u16,
    /// Items in the mission, home included.
    pub len: usize,
}
/// The vehicle's side of the mission protocol, holding the stored mission.
#[derive(Debug)]
pub struct MissionServer {
    pub(super) own: Address,
    pub(super) config: MissionConfig,
    pub(super) mission: Mission,
    pub(super) opaque_id: u32,
    pub(super) current_seq: u16,
    pub(super) state: MissionState,
    pub(super) mode: MissionMode,
    pub(super) upload: Option<Upload>,
    pub(super) downloads: Vec<Download>,
    /// Partner and final seq of the last completed upload, to re-ACK a repeated final item.
    pub(super) last_upload: Option<(Address, u16)>,
    pub(super) events: Vec<MissionEvent>,
    /// Whether the hint to use MISSION_REQUEST_INT went out already (once, as ArduPilot).
    pub(super) float_request_warned: bool,
}

impl MissionServer {
    /// A server for the vehicle `own`, with an empty mission and the default config.
    pub fn new(own: Address) -> Self {
        let mission = Mission::default();
        MissionServer {
            own,
            config: MissionConfig::default(),
            opaque_id: mission.opaque_id(),
            mission,
            current_seq: 0,
            state: MissionState::MISSION_STATE_UNKNOWN,
            mode: MissionMode::Unknown,
            upload: None,
            downloads: Vec::new(),
            last_upload: None,
            events: Vec::new(),
            float_request_warned: false,
        }
    }

    /// The same server with other timeouts and limits.
    pub fn with_config(mut self, config: MissionConfig) -> Self {
        self.config = config;
        self
    }

    /// The stored mission.
    pub fn mission(&self) -> &Mission {
        &self.mission
    }

    /// The stored mission's opaque_id, as sent in MISSION_ACK, MISSION_COUNT, MISSION_CURRENT.
    pub fn opaque_id(&self) -> u32 {
        self.opaque_id
    }

    /// The item the vehicle heads for (0 when there is no mission).
    pub fn current_seq(&self) -> u16 {
        self.current_seq
    }

    /// Whether an upload is under way.
    pub fn is_uploading(&self) -> bool {
        self.upload.is_some()
    }

    /// Installs a mission from storage or a file; an invalid one is refused and the old kept.
    pub fn set_mission(&mut self, mission: Mission) -> Result<(), InvalidItem> {
        mission.validate()?;
        self.replace(mission);
        Ok(())
    }

    /// Records what guidance is doing, for MISSION_CURRENT.
    pub fn set_status(&mut self, state: MissionState, mode: MissionMode) {
        self.state = state;
        self.mode = mode;
    }

    /// Events since the last call, oldest first.
    pub fn take_events(&mut self) -> Vec<MissionEvent> {
        std::mem::take(&mut self.events)
    }

    /// MISSION_CURRENT as streamed at 1 Hz and broadcast whenever the current item changes.
    pub fn mission_current(&self) -> Outgoing {
        let has_items = self.mission.len() > 1;
        Outgoing::broadcast(MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: self.current_seq,
            // Home is not counted, so the last item's seq equals total.
            total: if has_items {
                (self.mission.len() - 1) as u16
            } else {
                u16::MAX
            },
            mission_state: if has_items {
                self.state
            } else {
                MissionState::MISSION_STATE_NO_MISSION
            },
            mission_mode: self.mode as u8,
            mission_id: self.opaque_id,
            fence_id: 0,
            rally_points_id: 0,
        }))
    }

    /// MISSION_ITEM_REACHED for everyone, sent by guidance on each arrival.
    pub fn item_reached(seq: u16) -> Outgoing {
        Outgoing::broadcast(MavMessage::MISSION_ITEM_REACHED(
            MISSION_ITEM_REACHED_DATA { seq },
        ))
    }

    /// Makes `seq` current (guidance advancing) and returns the MISSION_CURRENT to broadcast;
    /// seq 0 means item 1, as in ArduPilot. Queues no event: the caller knows.
    pub fn set_current(&mut self, seq: u16) -> Result<Outgoing, SeqOutOfRange> {
        let (seq, _) = self.resolve(seq)?;
        self.current_seq = seq;
        Ok(self.mission_current())
    }

    /// Carries out MAV_CMD_DO_SET_MISSION_CURRENT (param1: seq or -1 for the current one,
    /// param2: 1 to reset): `Ok` is the MISSION_CURRENT to broadcast, `Err` the COMMAND_ACK
    /// result (DENIED for malformed params, FAILED for a seq out of range, as the spec says).
    pub fn do_set_mission_current(
        &mut self,
        param1: f32,
        param2: f32,
    ) -> Result<Outgoing, MavResult> {
        let reset = match param2 {
            0.0 => false,
            1.0 => true,
            _ => return Err(MavResult::MAV_RESULT_DENIED),
        };
        let seq = if param1 == -1.0 {
            self.current_seq
        } else if param1 >= 0.0 && param1.fract() == 0.0 {
            // Saturates above u16::MAX, which is out of range anyway.
            param1 as u16
        } else {
            return Err(MavResult::MAV_RESULT_DENIED);
        };
        let (seq, restart) = self
            .resolve(seq)
            .map_err(|_| MavResult::MAV_RESULT_FAILED)?;
        self.current_seq = seq;
        let reset = reset || restart;
        self.events.push(MissionEvent::CurrentSet { seq, reset });
        Ok(self.mission_current())
    }

    /// Answers one message; anything that is not a mission message for us yields nothing.
    pub fn handle(&mut self, now_ms: u64, from: Address, msg: &MavMessage) -> Vec<Outgoing> {
        self.expire_downloads(now_ms);
        let own = self.own;
        let for_us = |system, component| addressed_to(own, system, component);
        match msg {
            MavMessage::MISSION_COUNT(m) if for_us(m.target_system, m.target_component) => {
                self.on_count(now_ms, from, m.count, m.mission_type)
            }
            MavMessage::MISSION_ITEM_INT(m) if for_us(m.target_system, m.target_component) => {
                let item = MissionItem::from(m);
                self.on_item(now_ms, from, m.mission_type, m.current, item)
            }
            MavMessage::MISSION_ITEM(m) if for_us(m.target_system, m.target_component) => {
                let item = MissionItem::from(m);
                self.on_item(now_ms, from, m.mission_type, m.current, item)
            }
            MavMessage::MISSION_REQUEST_LIST(m) if for_us(m.target_system, m.target_component) => {
                self.on_request_list(now_ms, from, m.mission_type)
            }
            MavMessage::MISSION_REQUEST_INT(m) if for_us(m.target_system, m.target_component) => {
                self.on_request(now_ms, from, m.seq, m.mission_type, false)
            }
            MavMessage::MISSION_REQUEST(m) if for_us(m.target_system, m.target_component) => {
                self.on_request(now_ms, from, m.seq, m.mission_type, true)
            }
            MavMessage::MISSION_ACK(m) if for_us(m.target_system, m.target_component) => {
                self.on_ack(from, m.mission_type)
            }
            MavMessage::MISSION_CLEAR_ALL(m) if for_us(m.target_system, m.target_component) => {
                self.on_clear_all(from, m.mission_type)
            }
            MavMessage::MISSION_SET_CURRENT(m) if for_us(m.target_system, m.target_component) => {
                self.on_set_current(m.seq)
            }
            _ => Vec::new(),
        }
    }

    /// An item from `from` that the MAVLink layer could not even decode (a command or frame
    /// number unknown to the dialect): when it is the one the upload expects, the upload ends
    /// with `result` and the old mission stays, as for an item that decodes but is refused.
    pub fn refuse_item(
        &mut self,
        from: Address,
        seq: u16,
        result: MavMissionResult,
    ) -> Vec<Outgoing> {
        match &self.upload {
            Some(u) if u.partner == from && u.next_seq() == seq => {
                self.upload = None;
                vec![ack_mission(from, result)]
            }
            _ => Vec::new(),
        }
    }

    /// Asks again for overdue items, cancels exhausted uploads, forgets stale downloads.
    pub fn poll(&mut self, now_ms: u64) -> Vec<Outgoing> {
        self.expire_downloads(now_ms);
        match &self.upload {
            Some(upload) if now_ms >= upload.deadline_ms => self.rerequest(now_ms),
            _ => Vec::new(),
        }
    }

    /// A single item with current = 2 ("go to here" of QGC and Mission Planner: sail there in
    /// GUIDED) or 3 (change altitude, nothing for a boat), outside any upload. As ArduPilot's
    /// GCS_MAVLINK::handle_mission_item: the item is checked as an uploaded one would be
    /// (refused with that result), an altitude change is ACCEPTED at once, and the go-to is
    /// queued as [`MissionEvent::GoTo`] for the vehicle, which answers with
    /// [`MissionServer::guided_ack`].
    pub(super) fn on_guided_item(
        &mut self,
        from: Address,
        current: u8,
        item: &MissionItem,
    ) -> Vec<Outgoing> {
        if let Err(result) = item.validate() {
            return vec![ack_mission(from, result)];
        }
        if current == 3 {
            return vec![ack_mission(from, MavMissionResult::MAV_MISSION_ACCEPTED)];
        }
        self.events.push(MissionEvent::GoTo {
            partner: from,
            lat_e7: item.x,
            lon_e7: item.y,
        });
        Vec::new()
    }

    /// The answer to a [`MissionEvent::GoTo`]: ACCEPTED when the vehicle took the target,
    /// MAV_MISSION_ERROR when not (ArduPilot's result when Rover is not in GUIDED).
    pub fn guided_ack(to: Address, taken: bool) -> Outgoing {
        let result = if taken {
            MavMissionResult::MAV_MISSION_ACCEPTED
        } else {
            MavMissionResult::MAV_MISSION_ERROR
        };
        ack_mission(to, result)
    }

    fn on_ack(&mut self, from: Address, mission_type: MavMissionType) -> Vec<Outgoing> {
        if mission_type != MavMissionType::MAV_MISSION_TYPE_MISSION {
            return Vec::new();
        }
        // Any ACK from the uploader ends its upload: that is how the spec cancels.
        if self.upload.as_ref().is_some_and(|u| u.partner == from) {
            self.upload = None;
        }
        self.downloads.retain(|d| d.partner != from);
        Vec::new()
    }

    fn on_clear_all(&mut self, from: Address, mission_type: MavMissionType) -> Vec<Outgoing> {
        use MavMissionResult::*;
        if is_fence_or_rally(mission_type) {
            return vec![ack(from, MAV_MISSION_ACCEPTED, mission_type, 0)];
        }
        // There is no fence or rally plan, so clearing "all" clears the mission.
        if !matches!(
            mission_type,
            MavMissionType::MAV_MISSION_TYPE_MISSION | MavMissionType::MAV_MISSION_TYPE_ALL
        ) {
            return vec![ack(from, MAV_MISSION_UNSUPPORTED, mission_type, 0)];
        }
        if self.busy_for(from) {
            return vec![ack_mission(from, MAV_MISSION_DENIED)];
        }
        self.upload = None;
        self.accept(from, Mission::default())
    }

    fn on_set_current(&mut self, seq: u16) -> Vec<Outgoing> {
        match self.resolve(seq) {
            Ok((seq, reset)) => {
                self.current_seq = seq;
                self.events.push(MissionEvent::CurrentSet { seq, reset });
                vec![self.mission_current()]
            }
            // The spec's answer to a failed MISSION_SET_CURRENT is a broadcast STATUSTEXT.
            Err(err) => vec![status_text(
                MavSeverity::MAV_SEVERITY_WARNING,
                &err.to_string(),
            )],
        }
    }

    /// The item `seq` selects and whether that restarts the mission.
    fn resolve(&self, seq: u16) -> Result<(u16, bool), SeqOutOfRange> {
        let len = self.mission.len();
        if len <= 1 || usize::from(seq) >= len {
            return Err(SeqOutOfRange { seq, len });
        }
        Ok(if seq == 0 { (1, true) } else { (seq, false) })
    }

    /// Whether a change from `from` would disturb another partner's transfer.
    pub(super) fn busy_for(&self, from: Address) -> bool {
        // Only another partner's upload: ArduPilot's `MissionItemProtocol::handle_mission_count`
        // refuses a second upload while one is `receiving`, and keeps no state for downloads,
        // so a companion reading the mission never blocks a ground station's upload.
        self.upload.as_ref().is_some_and(|u| u.partner != from)
    }
}
