//! The mission protocol's replies built in one place: MISSION_ACK, MISSION_COUNT and
//! MISSION_REQUEST_INT, shared by the server and the client.

use mavlink::dialects::ardupilotmega::{
    MavMessage, MavMissionResult, MavMissionType, MISSION_ACK_DATA, MISSION_COUNT_DATA,
    MISSION_REQUEST_INT_DATA,
};

use super::super::{Address, Outgoing};

/// MISSION_ACK to `to` for a plan of `mission_type`.
pub(super) fn ack(
    to: Address,
    result: MavMissionResult,
    mission_type: MavMissionType,
    opaque_id: u32,
) -> Outgoing {
    Outgoing::to(
        to,
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: to.0,
            target_component: to.1,
            mavtype: result,
            mission_type,
            opaque_id,
        }),
    )
}

/// Fence and rally plans: this vehicle holds none and keeps none. As ArduPilot with empty
/// ones (GCS_Common.cpp, MissionItemProtocol): a download is MISSION_COUNT 0, and clearing or
/// an upload of 0 items is ACCEPTED. An upload with items is MAV_MISSION_UNSUPPORTED, the
/// answer ArduPilot gives for a plan type it has no store for: a fence that is not enforced
/// must not look accepted.
pub(super) fn is_fence_or_rally(mission_type: MavMissionType) -> bool {
    matches!(
        mission_type,
        MavMissionType::MAV_MISSION_TYPE_FENCE | MavMissionType::MAV_MISSION_TYPE_RALLY
    )
}

pub(super) fn count_message(
    to: Address,
    count: u16,
    mission_type: MavMissionType,
    opaque_id: u32,
) -> Outgoing {
    Outgoing::to(
        to,
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count,
            target_system: to.0,
            target_component: to.1,
            mission_type,
            opaque_id,
        }),
    )
}

/// An ACK for the flight plan that carries no plan id (errors and denials).
pub(in crate::protocol) fn ack_mission(to: Address, result: MavMissionResult) -> Outgoing {
    ack(to, result, MavMissionType::MAV_MISSION_TYPE_MISSION, 0)
}

/// MISSION_REQUEST_INT for item `seq` of the flight plan.
pub(in crate::protocol) fn request(to: Address, seq: u16) -> Outgoing {
    Outgoing::to(
        to,
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: to.0,
            target_component: to.1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }),
    )
}
