//! What a vehicle link says and sends: its [`Notice`]s with their STATUSTEXT texts, and the
//! servo, RC override and HEARTBEAT messages it builds.

use super::*;

/// Something the link itself noticed, with a text fit for a STATUSTEXT.
#[derive(Debug, Clone, PartialEq)]
pub enum Notice {
    /// The vehicle refused a servo command.
    ServoRefused {
        /// The channel, when the ACK could be matched to a command.
        channel: Option<u8>,
        /// The result.
        result: MavResult,
        /// What to do about it.
        text: String,
    },
    /// The vehicle refused a stream request.
    StreamRefused {
        /// The message id asked for, when known.
        message_id: Option<u32>,
        /// The result.
        result: MavResult,
        /// What it means.
        text: String,
    },
    /// SET_MESSAGE_INTERVAL is not supported: REQUEST_DATA_STREAM was sent instead.
    DataStreamFallback,
    /// The flight controller's answer to the servo contract changed.
    ServoPath(ServoPath),
    /// The flight controller rebooted (its clock went back): streams asked for again.
    Rebooted,
}

impl Notice {
    /// The text to show an operator.
    pub fn text(&self) -> String {
        match self {
            Notice::ServoRefused { text, .. } | Notice::StreamRefused { text, .. } => text.clone(),
            Notice::DataStreamFallback => {
                "vehicle has no SET_MESSAGE_INTERVAL; using REQUEST_DATA_STREAM".to_string()
            }
            Notice::ServoPath(path) => servo_path_text(*path).to_string(),
            Notice::Rebooted => "Flight controller rebooted: streams asked again".to_string(),
        }
    }

    /// The severity a STATUSTEXT of it should have.
    pub fn severity(&self) -> MavSeverity {
        match self {
            Notice::ServoRefused { .. } => MavSeverity::MAV_SEVERITY_ERROR,
            Notice::StreamRefused { .. } => MavSeverity::MAV_SEVERITY_WARNING,
            Notice::DataStreamFallback | Notice::Rebooted => MavSeverity::MAV_SEVERITY_NOTICE,
            Notice::ServoPath(ServoPath::Refused(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)) => {
                MavSeverity::MAV_SEVERITY_INFO
            }
            Notice::ServoPath(ServoPath::Refused(_)) => MavSeverity::MAV_SEVERITY_ERROR,
            Notice::ServoPath(_) => MavSeverity::MAV_SEVERITY_INFO,
        }
    }
}

/// What to tell the operator when the flight controller's answer to the servo contract changes
/// (at most 50 bytes: one STATUSTEXT).
pub fn servo_path_text(path: ServoPath) -> &'static str {
    match path {
        ServoPath::Unknown => "Companion steering: no answer yet",
        ServoPath::Accepted => "Companion steering: accepted by the FC",
        ServoPath::Refused(MavResult::MAV_RESULT_TEMPORARILY_REJECTED) => {
            "Companion steering paused: FC mode or disarmed"
        }
        ServoPath::Refused(MavResult::MAV_RESULT_UNSUPPORTED) => {
            "Companion steering refused: no sailmpc_servo.lua"
        }
        ServoPath::Refused(MavResult::MAV_RESULT_DENIED) => {
            "Companion steering refused: pulse out of range"
        }
        ServoPath::Refused(_) => "Companion steering failed: FC servo functions?",
    }
}

/// What to tell the operator when the vehicle refuses DO_SET_SERVO on `channel`.
pub fn servo_refusal_text(channel: u8, result: MavResult) -> String {
    let why = match result {
        MavResult::MAV_RESULT_DENIED => "DENIED",
        MavResult::MAV_RESULT_FAILED => "FAILED",
        MavResult::MAV_RESULT_UNSUPPORTED => "UNSUPPORTED",
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED => "REJECTED",
        _ => "refused",
    };
    // ArduPilot only lets DO_SET_SERVO drive outputs with no function (0) or RC passthrough (1).
    // (The other way out, SERVO_MODE=1, is in the documentation: a STATUSTEXT holds 50 bytes.)
    format!("SERVO{channel} {why}: needs SERVO{channel}_FUNCTION 0 or 1")
}

/// SERVO_OUTPUT_RAW with `channels` (1-based channel, pulse us) set and the others 0, stamped
/// `time_boot_ms`: the emulated flight controller's outputs to its physics.
pub fn fc_outputs(time_boot_ms: u32, channels: &[(u8, u16)]) -> MavMessage {
    let mut raw = [0u16; 8];
    for &(ch, pwm) in channels {
        if let Some(slot) = raw.get_mut(usize::from(ch).wrapping_sub(1)) {
            *slot = pwm;
        }
    }
    MavMessage::SERVO_OUTPUT_RAW(mavlink::dialects::ardupilotmega::SERVO_OUTPUT_RAW_DATA {
        time_usec: time_boot_ms.wrapping_mul(1000),
        servo1_raw: raw[0],
        servo2_raw: raw[1],
        servo3_raw: raw[2],
        servo4_raw: raw[3],
        servo5_raw: raw[4],
        servo6_raw: raw[5],
        servo7_raw: raw[6],
        servo8_raw: raw[7],
        ..Default::default()
    })
}

/// RC_CHANNELS_OVERRIDE setting `channels` = [(channel 1..18, pwm)], leaving the others alone.
pub fn rc_override(target: (u8, u8), channels: &[(u8, u16)]) -> MavMessage {
    // Channels 1-8: UINT16_MAX leaves a channel alone (0 would release it); 9-18: 0 does.
    let mut chan = [u16::MAX; 8]
        .into_iter()
        .chain([0u16; 10])
        .collect::<Vec<_>>();
    for &(ch, pwm) in channels {
        if (1..=18).contains(&ch) {
            chan[usize::from(ch) - 1] = pwm;
        }
    }
    MavMessage::RC_CHANNELS_OVERRIDE(RC_CHANNELS_OVERRIDE_DATA {
        chan1_raw: chan[0],
        chan2_raw: chan[1],
        chan3_raw: chan[2],
        chan4_raw: chan[3],
        chan5_raw: chan[4],
        chan6_raw: chan[5],
        chan7_raw: chan[6],
        chan8_raw: chan[7],
        target_system: target.0,
        target_component: target.1,
        chan9_raw: chan[8],
        chan10_raw: chan[9],
        chan11_raw: chan[10],
        chan12_raw: chan[11],
        chan13_raw: chan[12],
        chan14_raw: chan[13],
        chan15_raw: chan[14],
        chan16_raw: chan[15],
        chan17_raw: chan[16],
        chan18_raw: chan[17],
    })
}

/// The companion's HEARTBEAT on the vehicle link.
pub fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}
