//! Downloads (vehicle to GCS): MISSION_COUNT, any item in any order, and the bookkeeping
//! that lets a download block other partners' changes only until it is done or goes quiet.

use mavlink::dialects::ardupilotmega::{MavMessage, MavMissionResult, MavMissionType, MavSeverity};

use super::super::{status_text, Address, Outgoing};
use super::messages::{ack, ack_mission, count_message, is_fence_or_rally};
use super::MissionServer;

/// A download in progress: how many items the partner still lacks, and when it goes stale.
#[derive(Debug)]
pub(super) struct Download {
    pub(super) partner: Address,
    pub(super) sent: Vec<bool>,
    pub(super) missing: usize,
    pub(super) idle_deadline_ms: u64,
}

impl MissionServer {
    /// Why a download request cannot be served now, if it cannot: another mission type, or an
    /// upload in progress (the mission is about to change under any reader; ArduPilot refuses
    /// too).
    fn refuse_download(
        &self,
        from: Address,
        mission_type: MavMissionType,
    ) -> Option<Vec<Outgoing>> {
        if mission_type != MavMissionType::MAV_MISSION_TYPE_MISSION {
            return Some(vec![ack(
                from,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                mission_type,
                0,
            )]);
        }
        if self.upload.is_some() {
            return Some(vec![ack_mission(
                from,
                MavMissionResult::MAV_MISSION_DENIED,
            )]);
        }
        None
    }

    pub(super) fn on_request_list(
        &mut self,
        now_ms: u64,
        from: Address,
        mission_type: MavMissionType,
    ) -> Vec<Outgoing> {
        if is_fence_or_rally(mission_type) {
            return vec![count_message(from, 0, mission_type, 0)];
        }
        if let Some(refusal) = self.refuse_download(from, mission_type) {
            return refusal;
        }
        let len = self.mission.len();
        self.downloads.retain(|d| d.partner != from);
        if len > 0 {
            self.downloads.push(Download {
                partner: from,
                sent: vec![false; len],
                missing: len,
                idle_deadline_ms: now_ms + self.config.download_idle_ms,
            });
        }
        // Validation keeps missions within u16.
        let count = len as u16;
        vec![count_message(
            from,
            count,
            MavMissionType::MAV_MISSION_TYPE_MISSION,
            self.opaque_id,
        )]
    }

    pub(super) fn on_request(
        &mut self,
        now_ms: u64,
        from: Address,
        seq: u16,
        mission_type: MavMissionType,
        float: bool,
    ) -> Vec<Outgoing> {
        use MavMissionResult::*;
        if is_fence_or_rally(mission_type) {
            // The plan is empty: every seq is beyond it.
            return vec![ack(from, MAV_MISSION_INVALID_SEQUENCE, mission_type, 0)];
        }
        if let Some(refusal) = self.refuse_download(from, mission_type) {
            return refusal;
        }
        let Some(item) = self.mission.items.get(usize::from(seq)) else {
            return vec![ack_mission(from, MAV_MISSION_INVALID_SEQUENCE)];
        };
        let mut item = item.clone();
        item.current = seq == self.current_seq;
        self.note_sent(now_ms, from, seq);
        if !float {
            return vec![Outgoing::to(
                from,
                MavMessage::MISSION_ITEM_INT(item.to_mavlink(from)),
            )];
        }
        // The deprecated request gets the deprecated item, and the client a hint once, as
        // ArduPilot's MissionItemProtocol::handle_mission_request does.
        let mut out = vec![Outgoing::to(
            from,
            MavMessage::MISSION_ITEM(item.to_mavlink_float(from)),
        )];
        if !std::mem::replace(&mut self.float_request_warned, true) {
            out.push(status_text(
                MavSeverity::MAV_SEVERITY_WARNING,
                "got MISSION_REQUEST; use MISSION_REQUEST_INT!",
            ));
        }
        out
    }

    /// Records that `from` now has item `seq`; a download with every item stops blocking.
    fn note_sent(&mut self, now_ms: u64, from: Address, seq: u16) {
        let idle_deadline_ms = now_ms + self.config.download_idle_ms;
        if let Some(download) = self.downloads.iter_mut().find(|d| d.partner == from) {
            download.idle_deadline_ms = idle_deadline_ms;
            let first_time = download
                .sent
                .get_mut(usize::from(seq))
                .is_some_and(|sent| !std::mem::replace(sent, true));
            if first_time {
                download.missing -= 1;
            }
        }
        self.downloads.retain(|d| d.missing > 0);
    }

    pub(super) fn expire_downloads(&mut self, now_ms: u64) {
        self.downloads.retain(|d| now_ms < d.idle_deadline_ms);
    }
}
