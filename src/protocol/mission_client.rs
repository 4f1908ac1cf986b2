//! Mission protocol, client side: the companion reads the flight plan (mission type 0) from the
//! flight controller, and reads it again when it changes.
//!
//! [`MissionClient`] is socket-free like the servers in this module: the caller passes decoded
//! messages with the sender's address and the time as `now_ms`, and sends the [`Outgoing`]
//! messages it gets back. The exchange (<https://mavlink.io/en/services/mission.html>):
//! MISSION_REQUEST_LIST, MISSION_COUNT, then MISSION_REQUEST_INT for each seq in order, answered
//! by MISSION_ITEM_INT (or the deprecated float MISSION_ITEM of old firmware), then our
//! MISSION_ACK ACCEPTED. Every call returns a [`Step`]: messages to send, and at most once per
//! download an [`Outcome`].
//!
//! - Timeouts are QGroundControl's (mavlink/qgroundcontrol `src/MissionManager/PlanManager.h`,
//!   applied in `PlanManager::_startAckTimeout`):
//!   `_ackTimeoutMilliseconds = 1500` while waiting for MISSION_COUNT, `_retryTimeoutMilliseconds
//!   = 250` while waiting for each item, `_maxRetryCount = 5`. Here that is 5 re-requests after
//!   the first request (6 in all), then the download fails naming what never came. (QGC's check
//!   is `_retryCount > _maxRetryCount`, one more re-request than its name says.)
//! - Only the flight controller (`fc_system`, component 1) is listened to, only for mission type
//!   MISSION, only messages addressed to us (or broadcast). An item with another seq than the one
//!   requested (a duplicate, a late answer to a re-request, ArduPilot's unrequested home item) is
//!   dropped; the timeout asks again if needed.
//! - A MISSION_ACK with an error from the flight controller ends the download (ArduPilot answers
//!   DENIED while a GCS uploads). [`MissionWatch`] then downloads again at the next
//!   MISSION_CURRENT.
//! - Items the companion cannot take do not fail the download. [`MissionItem::validate`] refuses
//!   commands ArduPilot itself does not store (see [`super::mission_commands`]; DO_* commands,
//!   jumps and delays are kept and sequenced as ArduPilot does), and located items outside a
//!   global frame or with bad params. A refused item cannot stay in the [`Mission`], so every
//!   refused item is *left out*, the
//!   rest renumbered 0, 1, 2, ... (the [`Mission`] invariant), and each omission reported as a
//!   [`SkippedItem`] with the flight controller's seq, its command number and the validation
//!   result. [`Downloaded::fc_seqs`] maps each kept item back to the flight controller's seq, for
//!   MISSION_CURRENT and MISSION_ITEM_REACHED. Only a refused *home* (item 0, which ArduPilot
//!   always sends as a global NAV_WAYPOINT) fails the download, as the plan has no home without
//!   it. An item the dialect cannot even decode (a command number the `mavlink` crate does not
//!   know) never reaches [`MissionClient::handle`]; the caller passes its seq and command to
//!   [`MissionClient::undecodable_item`], which skips it the same way.
//! - [`MissionClient::start`] while a download runs starts over: the mission changed again.

// MISSION_ITEM is deprecated but old ArduPilot firmware still sends it.
#![allow(deprecated)]

use mavlink::dialects::ardupilotmega::{
    MavMessage, MavMissionResult, MavMissionType, MISSION_CURRENT_DATA, MISSION_REQUEST_LIST_DATA,
};
use thiserror::Error;

use super::mission::{ack_mission, request, InvalidItem, Mission, MissionItem};
use super::{addressed_to, Address, Outgoing};

/// MAV_COMP_ID_AUTOPILOT1: the flight controller's component id.
pub const AUTOPILOT_COMPONENT: u8 = 1;

/// Timeouts and retries of the download; the defaults are QGroundControl's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MissionClientConfig {
    /// Wait for MISSION_COUNT before asking again (1500 ms, QGC `_ackTimeoutMilliseconds`).
    pub list_timeout_ms: u64,
    /// Wait for each item before asking again (250 ms, QGC `_retryTimeoutMilliseconds`).
    pub item_timeout_ms: u64,
    /// Re-requests of one message before the download fails (5, QGC `_maxRetryCount`).
    pub max_retries: u8,
}

impl Default for MissionClientConfig {
    fn default() -> Self {
        MissionClientConfig {
            list_timeout_ms: 1500,
            item_timeout_ms: 250,
            max_retries: 5,
        }
    }
}

/// An item of the flight controller's mission that the companion left out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkippedItem {
    /// Its seq on the flight controller.
    pub seq: u16,
    /// Its MAV_CMD number.
    pub command: u16,
    /// Why [`MissionItem::validate`] refused it (UNSUPPORTED for an unknown command).
    pub result: MavMissionResult,
}

/// A completed download.
#[derive(Debug, Clone, PartialEq)]
pub struct Downloaded {
    /// The items the companion can sail, home first, renumbered 0, 1, 2, ...; validated.
    pub mission: Mission,
    /// For each item of `mission`, its seq on the flight controller.
    pub fc_seqs: Vec<u16>,
    /// Items left out, in order.
    pub skipped: Vec<SkippedItem>,
    /// Items on the flight controller, home included (MISSION_COUNT.count).
    pub count: u16,
    /// MISSION_COUNT.opaque_id (0 from ArduPilot, which does not fill it).
    pub opaque_id: u32,
}

/// Why a download failed; the companion keeps whatever mission it had.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum DownloadError {
    /// The flight controller never answered MISSION_REQUEST_LIST.
    #[error("mission download: no MISSION_COUNT after {requests} requests")]
    NoCount {
        /// MISSION_REQUEST_LISTs sent.
        requests: u8,
    },
    /// The flight controller never sent item `seq`.
    #[error("mission download: no item {seq} after {requests} requests")]
    NoItem {
        /// The missing item.
        seq: u16,
        /// MISSION_REQUEST_INTs sent for it.
        requests: u8,
    },
    /// The flight controller answered with a MISSION_ACK error (DENIED: a GCS is uploading).
    #[error("mission download: the flight controller answered {0:?}")]
    Refused(MavMissionResult),
    /// The home item, or the assembled plan, does not validate.
    #[error("mission download: {0}")]
    Invalid(InvalidItem),
}

/// How a download ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Every item arrived; the MISSION_ACK was sent.
    Downloaded(Downloaded),
    /// The download gave up.
    Failed(DownloadError),
}

/// The result of one call: messages for the caller to send, and the end of a download.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Step {
    /// Messages to send, in order.
    pub out: Vec<Outgoing>,
    /// Set once, when a download completes or fails.
    pub outcome: Option<Outcome>,
}

impl Step {
    fn send(out: Outgoing) -> Self {
        Step {
            out: vec![out],
            outcome: None,
        }
    }

    fn end(out: Vec<Outgoing>, outcome: Outcome) -> Self {
        Step {
            out,
            outcome: Some(outcome),
        }
    }
}

/// What the flight controller reports of its mission, as compared by [`MissionWatch`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Signature {
    /// Items without home: MISSION_CURRENT.total, or MISSION_COUNT.count - 1.
    total: u16,
    /// Mission id; 0 when not known.
    id: u32,
}

impl Signature {
    fn seen(m: &MISSION_CURRENT_DATA) -> Self {
        Signature {
            // UINT16_MAX is the spec's "no mission"; ArduPilot sends 0 for that (home only).
            total: if m.total == u16::MAX { 0 } else { m.total },
            id: m.mission_id,
        }
    }

    fn downloaded(d: &Downloaded) -> Self {
        Signature {
            total: d.count.saturating_sub(1),
            id: d.opaque_id,
        }
    }

    /// Same mission as far as both sides tell: ids are compared only when both are known.
    fn same(self, other: Signature) -> bool {
        self.total == other.total && (self.id == 0 || other.id == 0 || self.id == other.id)
    }
}

/// When to download again, from the flight controller's MISSION_CURRENT.
///
/// The rule: download at start, and again whenever MISSION_CURRENT's `total`, or its
/// `mission_id` when both it and the downloaded MISSION_COUNT.opaque_id are non-zero, differs
/// from what was downloaded. ArduPilot (GCS_Common.cpp `GCS_MAVLINK::send_mission_current`, read
/// at commit 0009b323) fills only `seq`, `total` (AP_Mission `num_commands() - 1`, so 0 for a
/// home-only mission), `mission_state` and `mission_mode`; `mission_id` stays 0, and
/// MissionItemProtocol.cpp sends MISSION_COUNT and MISSION_ACK without an opaque_id. AP_Mission
/// tracks `_last_change_time_ms` but does not publish it over MAVLink. So against ArduPilot only
/// a change of the item count is seen here: a new plan with as many items as the old one is
/// caught only through the uploader's MISSION_ACK ACCEPTED, when that reaches us
/// ([`MissionClient::handle`] restarts on it).
///
/// A download in flight is not restarted while MISSION_CURRENT reports the state it started
/// from, only when that changes. After a failure the next MISSION_CURRENT starts another
/// download, so a lost link is retried at the flight controller's MISSION_CURRENT rate.
#[derive(Debug, Clone, Default)]
pub struct MissionWatch {
    /// What the last completed download found.
    have: Option<Signature>,
    /// A download is in flight; with the MISSION_CURRENT state it is for, once one was seen.
    fetching: Option<Option<Signature>>,
}

impl MissionWatch {
    /// A watch with nothing downloaded yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records that a download started (at start, or for any other reason).
    pub fn started(&mut self) {
        self.fetching = Some(None);
    }

    /// A MISSION_CURRENT from the flight controller: whether to start a download now.
    pub fn observe(&mut self, m: &MISSION_CURRENT_DATA) -> bool {
        let seen = Signature::seen(m);
        match self.fetching {
            // The download in flight started before any report: it is for this state.
            Some(None) => {
                self.fetching = Some(Some(seen));
                false
            }
            Some(Some(basis)) if basis.same(seen) => false,
            None if self.have.is_some_and(|have| have.same(seen)) => false,
            _ => {
                self.fetching = Some(Some(seen));
                true
            }
        }
    }

    /// Records how a download ended.
    pub fn finished(&mut self, outcome: &Outcome) {
        self.fetching = None;
        self.have = match outcome {
            Outcome::Downloaded(d) => Some(Signature::downloaded(d)),
            Outcome::Failed(_) => None,
        };
    }
}

/// One entry of a download in progress: an item, or one left out.
#[derive(Debug)]
enum Entry {
    Item(MissionItem),
    Skipped(SkippedItem),
}

#[derive(Debug)]
enum State {
    Idle,
    AwaitCount {
        retries: u8,
        deadline_ms: u64,
    },
    AwaitItems {
        count: u16,
        opaque_id: u32,
        entries: Vec<Entry>,
        retries: u8,
        deadline_ms: u64,
    },
}

/// The companion's side of the mission download from the flight controller.
#[derive(Debug)]
pub struct MissionClient {
    own: Address,
    fc: Address,
    config: MissionClientConfig,
    state: State,
    watch: MissionWatch,
}

impl MissionClient {
    /// A client for the companion `own` reading the mission of the flight controller
    /// `(fc_system, 1)`, with QGC's timeouts.
    pub fn new(own: Address, fc_system: u8) -> Self {
        MissionClient {
            own,
            fc: (fc_system, AUTOPILOT_COMPONENT),
            config: MissionClientConfig::default(),
            state: State::Idle,
            watch: MissionWatch::new(),
        }
    }

    /// The same client with other timeouts and retries.
    pub fn with_config(mut self, config: MissionClientConfig) -> Self {
        self.config = config;
        self
    }

    /// Whether a download is under way.
    pub fn is_running(&self) -> bool {
        !matches!(self.state, State::Idle)
    }

    /// Starts a download, abandoning any in progress: sends MISSION_REQUEST_LIST.
    pub fn start(&mut self, now_ms: u64) -> Vec<Outgoing> {
        self.watch.started();
        self.state = State::AwaitCount {
            retries: 0,
            deadline_ms: now_ms + self.config.list_timeout_ms,
        };
        vec![self.request_list()]
    }

    /// Asks again for what is overdue, or gives up once the retries are spent.
    pub fn poll(&mut self, now_ms: u64) -> Step {
        let max_retries = self.config.max_retries;
        let (retries, deadline_ms, timeout_ms) = match &mut self.state {
            State::Idle => return Step::default(),
            State::AwaitCount {
                retries,
                deadline_ms,
            } => (retries, deadline_ms, self.config.list_timeout_ms),
            State::AwaitItems {
                retries,
                deadline_ms,
                ..
            } => (retries, deadline_ms, self.config.item_timeout_ms),
        };
        if now_ms < *deadline_ms {
            return Step::default();
        }
        if *retries >= max_retries {
            let requests = retries.saturating_add(1);
            let error = match &self.state {
                State::AwaitItems { entries, .. } => DownloadError::NoItem {
                    // Below count, a u16.
                    seq: entries.len() as u16,
                    requests,
                },
                _ => DownloadError::NoCount { requests },
            };
            return self.fail(error);
        }
        *retries += 1;
        *deadline_ms = now_ms + timeout_ms;
        Step::send(self.next_request())
    }

    /// Handles one message from `from`; anything not part of the download yields nothing.
    ///
    /// Also restarts the download when the flight controller's mission changed: on a
    /// MISSION_CURRENT that [`MissionWatch`] finds different, and on a MISSION_ACK ACCEPTED the
    /// flight controller sends to an uploader other than us.
    pub fn handle(&mut self, from: Address, msg: &MavMessage, now_ms: u64) -> Step {
        if from != self.fc {
            return Step::default();
        }
        let own = self.own;
        let for_us = |system, component| addressed_to(own, system, component);
        const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;
        match msg {
            MavMessage::MISSION_CURRENT(m) => {
                if self.watch.observe(m) {
                    return self.restart(now_ms);
                }
                Step::default()
            }
            MavMessage::MISSION_COUNT(m)
                if m.mission_type == MISSION && for_us(m.target_system, m.target_component) =>
            {
                self.on_count(m.count, m.opaque_id, now_ms)
            }
            MavMessage::MISSION_ITEM_INT(m)
                if m.mission_type == MISSION && for_us(m.target_system, m.target_component) =>
            {
                self.on_item(MissionItem::from(m), now_ms)
            }
            MavMessage::MISSION_ITEM(m)
                if m.mission_type == MISSION && for_us(m.target_system, m.target_component) =>
            {
                self.on_item(MissionItem::from(m), now_ms)
            }
            MavMessage::MISSION_ACK(m) if m.mission_type == MISSION => {
                let accepted = m.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED;
                let to_us = (m.target_system, m.target_component) == own;
                if to_us && !accepted && self.is_running() {
                    self.fail(DownloadError::Refused(m.mavtype))
                } else if !to_us && accepted {
                    // Someone else's upload just completed.
                    self.restart(now_ms)
                } else {
                    Step::default()
                }
            }
            _ => Step::default(),
        }
    }

    /// An item from `from` that the MAVLink layer could not decode (a command or frame number
    /// unknown to the dialect; in MISSION_ITEM(_INT) `seq` is the u16 at 28, `command` at 30):
    /// when it is the one requested, it is left out with `result` and the download goes on.
    pub fn undecodable_item(
        &mut self,
        from: Address,
        seq: u16,
        command: u16,
        result: MavMissionResult,
        now_ms: u64,
    ) -> Step {
        if from != self.fc || self.expected_seq() != Some(seq) {
            return Step::default();
        }
        self.push(
            Entry::Skipped(SkippedItem {
                seq,
                command,
                result,
            }),
            now_ms,
        )
    }

    fn on_count(&mut self, count: u16, opaque_id: u32, now_ms: u64) -> Step {
        if !matches!(self.state, State::AwaitCount { .. }) {
            // A duplicate answer to a repeated MISSION_REQUEST_LIST.
            return Step::default();
        }
        self.state = State::AwaitItems {
            count,
            opaque_id,
            entries: Vec::with_capacity(usize::from(count)),
            retries: 0,
            deadline_ms: now_ms + self.config.item_timeout_ms,
        };
        if count == 0 {
            return self.complete();
        }
        Step::send(request(self.fc, 0))
    }

    fn on_item(&mut self, item: MissionItem, now_ms: u64) -> Step {
        if self.expected_seq() != Some(item.seq) {
            return Step::default();
        }
        let entry = match item.validate() {
            Ok(()) => Entry::Item(item),
            Err(result) => Entry::Skipped(SkippedItem {
                seq: item.seq,
                command: item.command as u16,
                result,
            }),
        };
        self.push(entry, now_ms)
    }

    /// Stores the expected entry and requests the next one, or completes.
    fn push(&mut self, entry: Entry, now_ms: u64) -> Step {
        let State::AwaitItems {
            count,
            entries,
            retries,
            deadline_ms,
            ..
        } = &mut self.state
        else {
            return Step::default();
        };
        entries.push(entry);
        if entries.len() >= usize::from(*count) {
            return self.complete();
        }
        *retries = 0;
        *deadline_ms = now_ms + self.config.item_timeout_ms;
        Step::send(self.next_request())
    }

    /// Every entry is in: assemble, validate, ACK.
    fn complete(&mut self) -> Step {
        let State::AwaitItems {
            count,
            opaque_id,
            entries,
            ..
        } = std::mem::replace(&mut self.state, State::Idle)
        else {
            return Step::default();
        };
        let mut items = Vec::with_capacity(entries.len());
        let mut fc_seqs = Vec::with_capacity(entries.len());
        let mut skipped = Vec::new();
        for entry in entries {
            match entry {
                Entry::Item(mut item) => {
                    fc_seqs.push(item.seq);
                    // Fewer than `count` items, so within u16.
                    item.seq = items.len() as u16;
                    items.push(item);
                }
                Entry::Skipped(s) if s.seq == 0 => {
                    let invalid = InvalidItem {
                        seq: 0,
                        result: s.result,
                    };
                    return self.fail(DownloadError::Invalid(invalid));
                }
                Entry::Skipped(s) => skipped.push(s),
            }
        }
        let mission = Mission::new(items);
        if let Err(invalid) = mission.validate() {
            return self.fail(DownloadError::Invalid(invalid));
        }
        let outcome = Outcome::Downloaded(Downloaded {
            mission,
            fc_seqs,
            skipped,
            count,
            opaque_id,
        });
        self.watch.finished(&outcome);
        let ack = ack_mission(self.fc, MavMissionResult::MAV_MISSION_ACCEPTED);
        Step::end(vec![ack], outcome)
    }

    fn fail(&mut self, error: DownloadError) -> Step {
        self.state = State::Idle;
        let outcome = Outcome::Failed(error);
        self.watch.finished(&outcome);
        Step::end(Vec::new(), outcome)
    }

    fn restart(&mut self, now_ms: u64) -> Step {
        Step {
            out: self.start(now_ms),
            outcome: None,
        }
    }

    /// The seq the download waits for, if it waits for an item.
    fn expected_seq(&self) -> Option<u16> {
        match &self.state {
            // Below count, a u16.
            State::AwaitItems { entries, .. } => Some(entries.len() as u16),
            _ => None,
        }
    }

    /// The request for what the download waits for.
    fn next_request(&self) -> Outgoing {
        match self.expected_seq() {
            Some(seq) => request(self.fc, seq),
            None => self.request_list(),
        }
    }

    fn request_list(&self) -> Outgoing {
        Outgoing::to(
            self.fc,
            MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system: self.fc.0,
                target_component: self.fc.1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            }),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{
        MavCmd, MavFrame, MissionState, MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_ITEM_DATA,
    };

    const OWN: Address = (1, 191);
    const FC: Address = (1, 1);
    const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;

    /// Home plus `n` waypoints, as the flight controller holds them.
    fn plan(n: u16) -> Vec<MissionItem> {
        (0..=n)
            .map(|seq| {
                MissionItem::waypoint(seq, 356_000_000 + i32::from(seq) * 3000, 1_397_000_000)
            })
            .collect()
    }

    fn count(n: u16) -> MavMessage {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: n,
            target_system: OWN.0,
            target_component: OWN.1,
            mission_type: MISSION,
            opaque_id: 0,
        })
    }

    fn item(it: &MissionItem) -> MavMessage {
        MavMessage::MISSION_ITEM_INT(it.to_mavlink(OWN))
    }

    fn current(total: u16, mission_id: u32) -> MavMessage {
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: 1,
            total,
            mission_state: MissionState::MISSION_STATE_ACTIVE,
            mission_mode: 1,
            mission_id,
            fence_id: 0,
            rally_points_id: 0,
        })
    }

    fn ack_to(target: Address, mavtype: MavMissionResult) -> MavMessage {
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: target.0,
            target_component: target.1,
            mavtype,
            mission_type: MISSION,
            opaque_id: 0,
        })
    }

    /// Seqs requested with MISSION_REQUEST_INT of the flight controller.
    fn requested(out: &[Outgoing]) -> Vec<u16> {
        out.iter()
            .filter_map(|o| match &o.msg {
                MavMessage::MISSION_REQUEST_INT(m) if o.target == FC => {
                    assert_eq!((m.target_system, m.target_component), FC);
                    assert_eq!(m.mission_type, MISSION);
                    Some(m.seq)
                }
                _ => None,
            })
            .collect()
    }

    fn is_request_list(out: &[Outgoing]) -> bool {
        matches!(out, [Outgoing { target: FC, msg: MavMessage::MISSION_REQUEST_LIST(m) }]
            if m.mission_type == MISSION && (m.target_system, m.target_component) == FC)
    }

    fn is_accepted_ack(out: &[Outgoing]) -> bool {
        matches!(out, [Outgoing { target: FC, msg: MavMessage::MISSION_ACK(m) }]
            if m.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED && m.mission_type == MISSION)
    }

    fn downloaded(step: Step) -> Downloaded {
        match step.outcome {
            Some(Outcome::Downloaded(d)) => d,
            other => panic!("expected a download, got {other:?}"),
        }
    }

    fn failed(step: Step) -> DownloadError {
        match step.outcome {
            Some(Outcome::Failed(e)) => e,
            other => panic!("expected a failure, got {other:?}"),
        }
    }

    /// Answers each request from `items` until the download ends; the last step.
    fn serve(client: &mut MissionClient, items: &[MissionItem], now_ms: u64) -> Step {
        let mut step = client.handle(FC, &count(items.len() as u16), now_ms);
        while let [seq] = requested(&step.out)[..] {
            step = client.handle(FC, &item(&items[usize::from(seq)]), now_ms);
        }
        step
    }

    #[test]
    fn full_download_of_five_items_acks_and_returns_the_mission() {
        let items = plan(4);
        let mut client = MissionClient::new(OWN, FC.0);
        assert!(is_request_list(&client.start(0)));
        let step = client.handle(FC, &count(5), 10);
        assert_eq!(requested(&step.out), [0]);
        assert!(step.outcome.is_none());
        for (seq, it) in (1u16..).zip(&items[..4]) {
            let step = client.handle(FC, &item(it), 20);
            assert_eq!(requested(&step.out), [seq]);
            assert!(step.outcome.is_none());
        }
        let step = client.handle(FC, &item(&items[4]), 30);
        assert!(is_accepted_ack(&step.out));
        let d = downloaded(step);
        assert_eq!(d.mission, Mission::new(items));
        assert_eq!(d.fc_seqs, [0, 1, 2, 3, 4]);
        assert!(d.skipped.is_empty());
        assert_eq!(d.count, 5);
        assert!(!client.is_running());
        assert_eq!(client.poll(10_000), Step::default());
    }

    #[test]
    fn lost_count_is_requested_again_after_1500_ms() {
        let mut client = MissionClient::new(OWN, FC.0);
        client.start(0);
        assert_eq!(client.poll(1499), Step::default());
        assert!(is_request_list(&client.poll(1500).out));
        assert_eq!(client.poll(2999), Step::default());
        assert!(is_request_list(&client.poll(3000).out));
        let d = downloaded(serve(&mut client, &plan(1), 3100));
        assert_eq!(d.mission.len(), 2);
    }

    #[test]
    fn lost_item_is_requested_again_after_250_ms() {
        let items = plan(3);
        let mut client = MissionClient::new(OWN, FC.0);
        client.start(0);
        client.handle(FC, &count(4), 100);
        client.handle(FC, &item(&items[0]), 100);
        client.handle(FC, &item(&items[1]), 100);
        // Item 2 is lost.
        assert_eq!(client.poll(349), Step::default());
        assert_eq!(requested(&client.poll(350).out), [2]);
        assert_eq!(client.poll(599), Step::default());
        assert_eq!(requested(&client.poll(600).out), [2]);
        client.handle(FC, &item(&items[2]), 650);
        let d = downloaded(client.handle(FC, &item(&items[3]), 650));
        assert_eq!(d.mission, Mission::new(items));
    }

    #[test]
    fn gives_up_after_five_re_requests_naming_what_is_missing() {
        let mut client = MissionClient::new(OWN, FC.0);
        client.start(0);
        for k in 1..=5 {
            assert!(is_request_list(&client.poll(k * 1500).out));
        }
        let step = client.poll(6 * 1500);
        assert!(step.out.is_empty());
        let err = failed(step);
        assert_eq!(err, DownloadError::NoCount { requests: 6 });
        assert_eq!(
            err.to_string(),
            "mission download: no MISSION_COUNT after 6 requests"
        );
        assert!(!client.is_running());

        let items = plan(4);
        client.start(0);
        client.handle(FC, &count(5), 0);
        for it in &items[..3] {
            client.handle(FC, &item(it), 0);
        }
        for k in 1..=5 {
            assert_eq!(requested(&client.poll(k * 250).out), [3]);
        }
        let err = failed(client.poll(6 * 250));
        assert_eq!(
            err.to_string(),
            "mission download: no item 3 after 6 requests"
        );
        // A late item after giving up belongs to no download.
        assert_eq!(client.handle(FC, &item(&items[3]), 2000), Step::default());
    }

    #[test]
    fn wrong_seq_duplicates_strangers_and_other_types_are_ignored() {
        let items = plan(2);
        let mut client = MissionClient::new(OWN, FC.0);
        client.start(0);
        // A COUNT from another component, or for the fence, is not the answer.
        assert_eq!(client.handle((1, 2), &count(3), 0), Step::default());
        let fence_count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            count: 3,
            target_system: OWN.0,
            target_component: OWN.1,
            opaque_id: 0,
        });
        assert_eq!(client.handle(FC, &fence_count, 0), Step::default());
        client.handle(FC, &count(3), 0);
        // A duplicate COUNT does not restart the item requests.
        assert_eq!(client.handle(FC, &count(3), 0), Step::default());
        // Item 1 before item 0, and items from another system, are dropped.
        assert_eq!(client.handle(FC, &item(&items[1]), 0), Step::default());
        assert_eq!(client.handle((2, 1), &item(&items[0]), 0), Step::default());
        // An item addressed to another component is not ours.
        let mut other = items[0].to_mavlink(OWN);
        other.target_component = 190;
        let other = MavMessage::MISSION_ITEM_INT(other);
        assert_eq!(client.handle(FC, &other, 0), Step::default());
        let mut rally = items[0].to_mavlink(OWN);
        rally.mission_type = MavMissionType::MAV_MISSION_TYPE_RALLY;
        let rally = MavMessage::MISSION_ITEM_INT(rally);
        assert_eq!(client.handle(FC, &rally, 0), Step::default());
        assert_eq!(requested(&client.handle(FC, &item(&items[0]), 0).out), [1]);
        // The duplicate of item 0 is dropped too.
        assert_eq!(client.handle(FC, &item(&items[0]), 0), Step::default());
        client.handle(FC, &item(&items[1]), 0);
        let d = downloaded(client.handle(FC, &item(&items[2]), 0));
        assert_eq!(d.mission, Mission::new(items));
    }

    #[test]
    fn mission_item_in_float_degrees_is_accepted() {
        let mut client = MissionClient::new(OWN, FC.0);
        client.start(0);
        client.handle(FC, &count(2), 0);
        let mut step = Step::default();
        for (seq, lat) in [(0u16, 35.6_f32), (1, 35.6003)] {
            let msg = MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                seq,
                x: lat,
                y: 139.7,
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                target_system: OWN.0,
                target_component: OWN.1,
                autocontinue: 1,
                mission_type: MISSION,
                ..Default::default()
            });
            step = client.handle(FC, &msg, 0);
        }
        let d = downloaded(step);
        let wp = &d.mission.items[1];
        // f32 degrees carry about 7 digits: a few decimetres.
        assert!((wp.x - 356_003_000).abs() < 10, "x = {}", wp.x);
        assert!((wp.y - 1_397_000_000).abs() < 100, "y = {}", wp.y);
    }

    #[test]
    fn start_during_a_download_restarts_it() {
        let old = plan(3);
        let new = plan(1);
        let mut client = MissionClient::new(OWN, FC.0);
        client.start(0);
        client.handle(FC, &count(4), 0);
        client.handle(FC, &item(&old[0]), 0);
        assert!(is_request_list(&client.start(100)));
        // Items of the abandoned download are not taken for the new one.
        assert_eq!(client.handle(FC, &item(&old[1]), 100), Step::default());
        // The old item timeout no longer applies; the list timeout does.
        assert_eq!(client.poll(400), Step::default());
        let d = downloaded(serve(&mut client, &new, 200));
        assert_eq!(d.mission, Mission::new(new));
    }

    #[test]
    fn count_zero_gives_an_empty_mission() {
        let mut client = MissionClient::new(OWN, FC.0);
        client.start(0);
        let step = client.handle(FC, &count(0), 0);
        assert!(is_accepted_ack(&step.out));
        let d = downloaded(step);
        assert!(d.mission.is_empty());
        assert_eq!(d.count, 0);
        assert!(!client.is_running());
    }

    #[test]
    fn unsupported_items_are_left_out_and_reported() {
        let mut items = plan(4);
        items[2].command = MavCmd::MAV_CMD_NAV_TAKEOFF_LOCAL;
        items[2].x = 0;
        items[2].y = 0;
        items[4].frame = MavFrame::MAV_FRAME_LOCAL_NED;
        let mut client = MissionClient::new(OWN, FC.0);
        client.start(0);
        let step = serve(&mut client, &items, 0);
        assert!(is_accepted_ack(&step.out));
        let d = downloaded(step);
        assert_eq!(d.fc_seqs, [0, 1, 3]);
        let seqs: Vec<u16> = d.mission.items.iter().map(|i| i.seq).collect();
        assert_eq!(seqs, [0, 1, 2]);
        assert_eq!(d.mission.items[2].x, items[3].x);
        assert_eq!(
            d.skipped,
            [
                SkippedItem {
                    seq: 2,
                    command: MavCmd::MAV_CMD_NAV_TAKEOFF_LOCAL as u16,
                    result: MavMissionResult::MAV_MISSION_UNSUPPORTED,
                },
                SkippedItem {
                    seq: 4,
                    command: MavCmd::MAV_CMD_NAV_WAYPOINT as u16,
                    result: MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
                },
            ]
        );
        assert_eq!(d.count, 5);

        // An item the dialect cannot decode is skipped the same way, when it is the one due.
        client.start(0);
        client.handle(FC, &count(3), 0);
        client.handle(FC, &item(&items[0]), 0);
        let unsupported = MavMissionResult::MAV_MISSION_UNSUPPORTED;
        let early = client.undecodable_item(FC, 2, 31_000, unsupported, 0);
        assert_eq!(early, Step::default());
        let step = client.undecodable_item(FC, 1, 31_000, unsupported, 0);
        assert_eq!(requested(&step.out), [2]);
        let last = MissionItem::waypoint(2, 356_010_000, 1_397_000_000);
        let d = downloaded(client.handle(FC, &item(&last), 0));
        assert_eq!(d.fc_seqs, [0, 2]);
        assert_eq!(
            d.skipped,
            [SkippedItem {
                seq: 1,
                command: 31_000,
                result: unsupported
            }]
        );
    }

    #[test]
    fn a_refused_home_or_a_refusal_ack_fails_the_download() {
        let mut items = plan(1);
        items[0].x = 950_000_000;
        let mut client = MissionClient::new(OWN, FC.0);
        client.start(0);
        let step = serve(&mut client, &items, 0);
        assert!(step.out.is_empty());
        assert_eq!(
            failed(step),
            DownloadError::Invalid(InvalidItem {
                seq: 0,
                result: MavMissionResult::MAV_MISSION_INVALID_PARAM5_X
            })
        );

        // ArduPilot denies downloads while a GCS uploads.
        client.start(0);
        client.handle(FC, &count(2), 0);
        let denied = ack_to(OWN, MavMissionResult::MAV_MISSION_DENIED);
        let err = failed(client.handle(FC, &denied, 0));
        assert_eq!(
            err,
            DownloadError::Refused(MavMissionResult::MAV_MISSION_DENIED)
        );
        assert!(!client.is_running());
    }

    #[test]
    fn redownload_rule_follows_total_and_known_mission_ids() {
        let done = |count, opaque_id| {
            Outcome::Downloaded(Downloaded {
                mission: Mission::default(),
                fc_seqs: Vec::new(),
                skipped: Vec::new(),
                count,
                opaque_id,
            })
        };
        let observe = |watch: &mut MissionWatch, total, id| match current(total, id) {
            MavMessage::MISSION_CURRENT(m) => watch.observe(&m),
            _ => unreachable!(),
        };
        // Nothing downloaded yet: the first report starts a download, once.
        let mut watch = MissionWatch::new();
        assert!(observe(&mut watch, 4, 0));
        assert!(!observe(&mut watch, 4, 0));
        watch.finished(&done(5, 0));
        assert!(!observe(&mut watch, 4, 0));
        // ArduPilot: no ids, so only the item count tells.
        assert!(observe(&mut watch, 5, 0));
        // Changed again while that download runs: start over.
        assert!(observe(&mut watch, 6, 0));
        watch.finished(&done(7, 0));
        assert!(!observe(&mut watch, 6, 0));
        // An id is ignored while the download's was 0...
        assert!(!observe(&mut watch, 6, 77));
        // ...and compared when both are known.
        watch.finished(&done(7, 77));
        assert!(!observe(&mut watch, 6, 77));
        assert!(observe(&mut watch, 6, 78));
        // A failed download is tried again at the next report.
        watch.finished(&Outcome::Failed(DownloadError::NoCount { requests: 6 }));
        assert!(observe(&mut watch, 6, 78));
        // Home only and "no mission" are the same.
        watch.finished(&done(1, 0));
        assert!(!observe(&mut watch, u16::MAX, 0));
        assert!(!observe(&mut watch, 0, 0));
        // A download started without a report is for the first state reported.
        let mut watch = MissionWatch::new();
        watch.started();
        assert!(!observe(&mut watch, 3, 0));
        assert!(observe(&mut watch, 2, 0));
    }

    #[test]
    fn client_downloads_again_when_the_flight_controller_mission_changes() {
        let mut client = MissionClient::new(OWN, FC.0);
        client.start(0);
        // The report during the first download does not restart it.
        assert_eq!(client.handle(FC, &current(2, 0), 0), Step::default());
        downloaded(serve(&mut client, &plan(2), 0));
        assert_eq!(client.handle(FC, &current(2, 0), 1000), Step::default());
        // Another component's report is not the flight controller's.
        assert_eq!(client.handle((1, 2), &current(3, 0), 1000), Step::default());
        assert!(is_request_list(
            &client.handle(FC, &current(3, 0), 2000).out
        ));
        downloaded(serve(&mut client, &plan(3), 2000));
        // A same-size upload by a GCS shows only in its ACK, when that reaches us.
        let gcs_done = ack_to((255, 190), MavMissionResult::MAV_MISSION_ACCEPTED);
        assert!(is_request_list(&client.handle(FC, &gcs_done, 3000).out));
        assert!(client.is_running());
    }
}
