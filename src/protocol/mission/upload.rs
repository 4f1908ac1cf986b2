//! Uploads (GCS to vehicle): MISSION_COUNT, each item requested in turn with re-requests on
//! a timeout, validation, and the switch to the new plan only once the last item arrived.

use mavlink::dialects::ardupilotmega::{MavMissionResult, MavMissionType};

use super::super::{Address, Outgoing};
use super::messages::{ack, ack_mission, is_fence_or_rally, request};
use super::server::MissionEvent;
use super::{Mission, MissionItem, MissionServer};

/// An upload in progress: the partner's items so far and when to ask again.
#[derive(Debug)]
pub(super) struct Upload {
    pub(super) partner: Address,
    pub(super) count: u16,
    pub(super) items: Vec<MissionItem>,
    pub(super) retries: u8,
    pub(super) deadline_ms: u64,
}

impl Upload {
    pub(super) fn next_seq(&self) -> u16 {
        // Below `count`, a u16, so the cast is exact.
        self.items.len() as u16
    }
}

impl MissionServer {
    pub(super) fn on_count(
        &mut self,
        now_ms: u64,
        from: Address,
        count: u16,
        mission_type: MavMissionType,
    ) -> Vec<Outgoing> {
        use MavMissionResult::*;
        if is_fence_or_rally(mission_type) {
            // An empty plan is what this vehicle holds; an empty upload changes nothing.
            let result = if count == 0 {
                MAV_MISSION_ACCEPTED
            } else {
                MAV_MISSION_UNSUPPORTED
            };
            return vec![ack(from, result, mission_type, 0)];
        }
        if mission_type != MavMissionType::MAV_MISSION_TYPE_MISSION {
            return vec![ack(from, MAV_MISSION_UNSUPPORTED, mission_type, 0)];
        }
        if self.busy_for(from) {
            return vec![ack_mission(from, MAV_MISSION_DENIED)];
        }
        // A partner that starts uploading is done downloading; a repeated COUNT restarts, and
        // a refused one still ends the partner's previous upload, as every error does.
        self.downloads.retain(|d| d.partner != from);
        self.upload = None;
        if count > self.config.max_items {
            return vec![ack_mission(from, MAV_MISSION_NO_SPACE)];
        }
        if count == 0 {
            return self.accept(from, Mission::default());
        }
        self.upload = Some(Upload {
            partner: from,
            count,
            items: Vec::with_capacity(usize::from(count)),
            retries: 0,
            deadline_ms: now_ms + self.config.timeout_for(0),
        });
        vec![request(from, 0)]
    }

    pub(super) fn on_item(
        &mut self,
        now_ms: u64,
        from: Address,
        mission_type: MavMissionType,
        current: u8,
        item: MissionItem,
    ) -> Vec<Outgoing> {
        use MavMissionResult::*;
        let is_mission = mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION;
        if is_mission && matches!(current, 2 | 3) {
            return self.on_guided_item(from, current, &item);
        }
        if !is_mission {
            return vec![ack(from, MAV_MISSION_UNSUPPORTED, mission_type, 0)];
        }
        let Some(upload) = self.upload.as_mut() else {
            return self.repeat_final_ack(from, item.seq);
        };
        if upload.partner != from {
            return vec![ack_mission(from, MAV_MISSION_DENIED)];
        }
        let expected = upload.next_seq();
        if item.seq < expected {
            return Vec::new();
        }
        if item.seq > expected {
            return self.rerequest(now_ms);
        }
        if let Err(result) = item.validate() {
            self.upload = None;
            return vec![ack_mission(from, result)];
        }
        upload.items.push(item);
        upload.retries = 0;
        if upload.items.len() < usize::from(upload.count) {
            upload.deadline_ms = now_ms + self.config.timeout_for(expected + 1);
            return vec![request(from, expected + 1)];
        }
        let items = std::mem::take(&mut upload.items);
        self.upload = None;
        let out = self.accept(from, Mission { items });
        self.last_upload = Some((from, expected));
        out
    }

    /// Asks again for the expected item, or cancels once the retries are spent.
    pub(super) fn rerequest(&mut self, now_ms: u64) -> Vec<Outgoing> {
        let Some(upload) = self.upload.as_mut() else {
            return Vec::new();
        };
        if upload.retries >= self.config.max_retries {
            let partner = upload.partner;
            self.upload = None;
            return vec![ack_mission(
                partner,
                MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
            )];
        }
        upload.retries += 1;
        let seq = upload.next_seq();
        upload.deadline_ms = now_ms + self.config.timeout_for(seq);
        vec![request(upload.partner, seq)]
    }

    /// Re-sends ACCEPTED when the partner repeats the final item: our ACK was lost.
    fn repeat_final_ack(&self, from: Address, seq: u16) -> Vec<Outgoing> {
        if self.last_upload == Some((from, seq)) {
            vec![self.accepted(from)]
        } else {
            Vec::new()
        }
    }

    /// Installs the mission a partner uploaded or cleared, and tells it so.
    pub(super) fn accept(&mut self, partner: Address, mission: Mission) -> Vec<Outgoing> {
        self.replace(mission);
        self.events.push(MissionEvent::Changed);
        vec![self.accepted(partner)]
    }

    fn accepted(&self, partner: Address) -> Outgoing {
        ack(
            partner,
            MavMissionResult::MAV_MISSION_ACCEPTED,
            MavMissionType::MAV_MISSION_TYPE_MISSION,
            self.opaque_id,
        )
    }

    /// Installs `mission`; the current item stays if it still exists (as in ArduPilot).
    pub(super) fn replace(&mut self, mission: Mission) {
        self.opaque_id = mission.opaque_id();
        self.mission = mission;
        let len = self.mission.len();
        if len <= 1 {
            self.current_seq = 0;
        } else if !(1..len).contains(&usize::from(self.current_seq)) {
            self.current_seq = 1;
        }
        // Readers of the old plan would get a mix; they see the new opaque_id instead.
        self.downloads.clear();
        self.last_upload = None;
    }
}
