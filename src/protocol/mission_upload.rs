//! Mission protocol, ground-station side of an upload: a plan written to a flight controller
//! (ArduPilot Rover's SITL in `sailmpc sim --ardupilot`) as QGroundControl writes one.
//!
//! [`MissionUploader`] is socket-free: the caller passes decoded messages with the sender's
//! address and the time as `now_ms`, and sends the [`Outgoing`] messages it gets back. The
//! exchange (<https://mavlink.io/en/services/mission.html>): our MISSION_COUNT, the vehicle's
//! MISSION_REQUEST_INT (or ArduPilot's float MISSION_REQUEST) for each seq, answered with
//! MISSION_ITEM_INT, then the vehicle's MISSION_ACK.
//!
//! - Timeouts are QGroundControl's (`src/MissionManager/PlanManager.h`): 1500 ms for the
//!   first request after MISSION_COUNT and for the ACK after the last item, with
//!   MISSION_COUNT sent again; `_maxRetryCount = 5` repeats, then the upload fails naming what
//!   never came. Between items the vehicle owns the timing (ArduPilot re-requests after 1 s).
//! - A request for any seq in the plan is answered, in any order (a re-request after a lost
//!   item, a duplicate): the vehicle decides which item it needs.
//! - A MISSION_ACK other than ACCEPTED ends the upload with that result: the vehicle keeps its
//!   old plan.

// The float MISSION_REQUEST is deprecated but it is what ArduPilot sends.
#![allow(deprecated)]

use mavlink::dialects::ardupilotmega::{MavMessage, MavMissionResult, MavMissionType};
use thiserror::Error;

use super::mission::Mission;
use super::{addressed_to, Address, Outgoing};

/// Wait for the vehicle's first request or its final ACK before sending MISSION_COUNT again,
/// ms (QGC `_ackTimeoutMilliseconds`).
pub const ACK_TIMEOUT_MS: u64 = 1500;
/// MISSION_COUNT repeats before giving up (QGC `_maxRetryCount`).
pub const MAX_RETRIES: u8 = 5;

/// Why an upload failed; the vehicle keeps its previous plan.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum UploadError {
    /// No MISSION_REQUEST after MISSION_COUNT, nor a MISSION_ACK after the last item.
    #[error("mission upload: no answer from the vehicle after {counts} MISSION_COUNTs")]
    NoAnswer {
        /// MISSION_COUNTs sent.
        counts: u8,
    },
    /// The vehicle refused the plan.
    #[error("mission upload: the vehicle answered {0:?}")]
    Refused(MavMissionResult),
    /// The vehicle asked for an item the plan does not have.
    #[error("mission upload: the vehicle asked for item {seq} of a {count}-item plan")]
    NoSuchItem {
        /// The seq asked for.
        seq: u16,
        /// Items in the plan.
        count: u16,
    },
}

/// The end of an upload.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UploadOutcome {
    /// The vehicle accepted the plan; it has this many items (home included).
    Accepted(u16),
    /// The upload gave up.
    Failed(UploadError),
}

/// The result of one call: messages to send, and the end of the upload (once).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct UploadStep {
    /// Messages to send, in order.
    pub out: Vec<Outgoing>,
    /// Set once, when the upload ends.
    pub outcome: Option<UploadOutcome>,
}

/// An upload in flight.
#[derive(Debug, Clone)]
struct Running {
    mission: Mission,
    /// Vehicle time of the last thing sent or heard, ms.
    last_ms: u64,
    /// MISSION_COUNTs sent.
    counts: u8,
}

/// Writes a flight plan to the vehicle `target` (its autopilot component).
#[derive(Debug, Clone)]
pub struct MissionUploader {
    target: Address,
    own: Address,
    running: Option<Running>,
}

impl MissionUploader {
    /// An uploader sending as `own` to the vehicle `target`.
    pub fn new(own: Address, target: Address) -> Self {
        MissionUploader {
            target,
            own,
            running: None,
        }
    }

    /// Whether an upload is in flight.
    pub fn is_running(&self) -> bool {
        self.running.is_some()
    }

    /// Starts uploading `mission` (item 0 is home); a running upload starts over.
    pub fn start(&mut self, mission: Mission, now_ms: u64) -> Vec<Outgoing> {
        let running = Running {
            mission,
            last_ms: now_ms,
            counts: 1,
        };
        let count = self.count_message(&running.mission);
        self.running = Some(running);
        vec![count]
    }

    fn count_message(&self, mission: &Mission) -> Outgoing {
        Outgoing::to(
            self.target,
            MavMessage::MISSION_COUNT(mavlink::dialects::ardupilotmega::MISSION_COUNT_DATA {
                count: mission.items.len() as u16,
                target_system: self.target.0,
                target_component: self.target.1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                opaque_id: 0,
            }),
        )
    }

    /// Sends MISSION_COUNT again when the vehicle has been silent for [`ACK_TIMEOUT_MS`];
    /// fails after [`MAX_RETRIES`] repeats.
    pub fn poll(&mut self, now_ms: u64) -> UploadStep {
        let Some(r) = self.running.as_mut() else {
            return UploadStep::default();
        };
        if now_ms < r.last_ms + ACK_TIMEOUT_MS {
            return UploadStep::default();
        }
        if r.counts > MAX_RETRIES {
            let counts = r.counts;
            self.running = None;
            return UploadStep {
                out: Vec::new(),
                outcome: Some(UploadOutcome::Failed(UploadError::NoAnswer { counts })),
            };
        }
        r.counts += 1;
        r.last_ms = now_ms;
        let mission = r.mission.clone();
        UploadStep {
            out: vec![self.count_message(&mission)],
            outcome: None,
        }
    }

    /// Answers one message from `from`: item requests and the final ACK of the vehicle's
    /// autopilot, for the flight plan, addressed to us.
    pub fn handle(&mut self, from: Address, msg: &MavMessage, now_ms: u64) -> UploadStep {
        if from != self.target || self.running.is_none() {
            return UploadStep::default();
        }
        let own = self.own;
        let ours = |sys, comp, kind| {
            addressed_to(own, sys, comp) && kind == MavMissionType::MAV_MISSION_TYPE_MISSION
        };
        let seq = match msg {
            MavMessage::MISSION_REQUEST_INT(m)
                if ours(m.target_system, m.target_component, m.mission_type) =>
            {
                m.seq
            }
            MavMessage::MISSION_REQUEST(m)
                if ours(m.target_system, m.target_component, m.mission_type) =>
            {
                m.seq
            }
            MavMessage::MISSION_ACK(m)
                if ours(m.target_system, m.target_component, m.mission_type) =>
            {
                let count = self
                    .running
                    .take()
                    .map_or(0, |r| r.mission.items.len() as u16);
                let outcome = if m.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED {
                    UploadOutcome::Accepted(count)
                } else {
                    UploadOutcome::Failed(UploadError::Refused(m.mavtype))
                };
                return UploadStep {
                    out: Vec::new(),
                    outcome: Some(outcome),
                };
            }
            _ => return UploadStep::default(),
        };
        let Some(r) = self.running.as_mut() else {
            return UploadStep::default();
        };
        r.last_ms = now_ms;
        let count = r.mission.items.len() as u16;
        match r.mission.items.get(usize::from(seq)) {
            Some(item) => {
                let wire = item.to_mavlink(self.target);
                UploadStep {
                    out: vec![Outgoing::to(
                        self.target,
                        MavMessage::MISSION_ITEM_INT(wire),
                    )],
                    outcome: None,
                }
            }
            None => {
                self.running = None;
                UploadStep {
                    out: Vec::new(),
                    outcome: Some(UploadOutcome::Failed(UploadError::NoSuchItem {
                        seq,
                        count,
                    })),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::mission::MissionServer;

    const GCS: Address = (255, 190);
    const FC: Address = (1, 1);

    fn plan() -> Mission {
        Mission::from_wpl(include_str!("../../scenarios/four_point.waypoints")).expect("plan")
    }

    /// Runs the uploader against the vehicle side's own server, message for message, with
    /// `lose` dropping the vehicle's n-th message; returns the outcome and the stored plan.
    fn exchange(lose: Option<usize>) -> (Option<UploadOutcome>, Mission) {
        let mut server = MissionServer::new(FC);
        let mut up = MissionUploader::new(GCS, FC);
        let mut to_vehicle = up.start(plan(), 0);
        let mut sent_by_vehicle = 0usize;
        for now in (0..20_000u64).step_by(10) {
            let mut to_gcs = Vec::new();
            for o in to_vehicle.drain(..) {
                to_gcs.extend(server.handle(now, GCS, &o.msg));
            }
            to_gcs.extend(server.poll(now));
            for o in to_gcs {
                sent_by_vehicle += 1;
                if Some(sent_by_vehicle) == lose {
                    continue;
                }
                let step = up.handle(FC, &o.msg, now);
                to_vehicle.extend(step.out);
                if step.outcome.is_some() {
                    return (step.outcome, server.mission().clone());
                }
            }
            let step = up.poll(now);
            to_vehicle.extend(step.out);
            if step.outcome.is_some() {
                return (step.outcome, server.mission().clone());
            }
        }
        (None, server.mission().clone())
    }

    #[test]
    fn a_plan_is_written_item_for_item_and_accepted() {
        let (outcome, stored) = exchange(None);
        assert_eq!(
            outcome,
            Some(UploadOutcome::Accepted(plan().items.len() as u16))
        );
        assert_eq!(stored, plan());
    }

    #[test]
    fn a_lost_request_or_item_is_asked_again_and_the_upload_completes() {
        for lose in 1..=4 {
            let (outcome, stored) = exchange(Some(lose));
            assert_eq!(
                outcome,
                Some(UploadOutcome::Accepted(plan().items.len() as u16)),
                "losing the vehicle's message {lose}"
            );
            assert_eq!(stored, plan());
        }
    }

    #[test]
    fn a_silent_vehicle_gets_the_count_again_then_the_upload_fails() {
        let mut up = MissionUploader::new(GCS, FC);
        let first = up.start(plan(), 0);
        assert!(matches!(first[0].msg, MavMessage::MISSION_COUNT(_)));
        let mut counts = 1;
        let mut outcome = None;
        for now in (0..20_000u64).step_by(100) {
            let step = up.poll(now);
            counts += step.out.len();
            if step.outcome.is_some() {
                outcome = step.outcome;
                break;
            }
        }
        assert_eq!(counts, 1 + usize::from(MAX_RETRIES));
        assert_eq!(
            outcome,
            Some(UploadOutcome::Failed(UploadError::NoAnswer {
                counts: MAX_RETRIES + 1
            }))
        );
        assert!(!up.is_running());
    }

    #[test]
    fn a_refusal_ends_the_upload_with_the_vehicles_result() {
        let mut up = MissionUploader::new(GCS, FC);
        up.start(plan(), 0);
        let nack = MavMessage::MISSION_ACK(mavlink::dialects::ardupilotmega::MISSION_ACK_DATA {
            target_system: GCS.0,
            target_component: GCS.1,
            mavtype: MavMissionResult::MAV_MISSION_NO_SPACE,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        });
        // Another component's word is not the vehicle's.
        assert_eq!(up.handle((1, 191), &nack, 10).outcome, None);
        assert_eq!(
            up.handle(FC, &nack, 10).outcome,
            Some(UploadOutcome::Failed(UploadError::Refused(
                MavMissionResult::MAV_MISSION_NO_SPACE
            )))
        );
    }

    #[test]
    fn a_request_beyond_the_plan_fails_the_upload_naming_it() {
        let mut up = MissionUploader::new(GCS, FC);
        up.start(plan(), 0);
        let req = MavMessage::MISSION_REQUEST_INT(
            mavlink::dialects::ardupilotmega::MISSION_REQUEST_INT_DATA {
                seq: 99,
                target_system: GCS.0,
                target_component: GCS.1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            },
        );
        let step = up.handle(FC, &req, 10);
        let Some(UploadOutcome::Failed(e)) = step.outcome else {
            panic!("{step:?}");
        };
        assert!(e.to_string().contains("item 99"), "{e}");
    }
}
