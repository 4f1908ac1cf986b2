//! The command microservice, vehicle side: COMMAND_LONG, COMMAND_INT and the legacy SET_MODE,
//! REQUEST_DATA_STREAM and SET_POSITION_TARGET_GLOBAL_INT messages, decoded into requests the
//! companion acts on, and the COMMAND_ACK that answers each command. Every command gets an
//! ACK; one this vehicle does not implement gets MAV_RESULT_UNSUPPORTED at once (QGC sends
//! several on connect and waits on each).

// SET_MODE and REQUEST_DATA_STREAM are deprecated in the spec but still what pymavlink's
// helpers and MAVProxy send.
#![allow(deprecated)]

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavDataStream, MavFrame, MavMessage, MavResult, COMMAND_ACK_DATA, COMMAND_INT_DATA,
    COMMAND_LONG_DATA,
};

use super::{addressed_to, Address, Outgoing};

/// Param 2 of ARM_DISARM that forces arming or disarming past the checks (ArduPilot's magic).
pub const FORCE_MAGIC: f32 = 21196.0;

/// What a ground station asked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Request {
    /// Arm (true) or disarm; `force` skips the checks.
    Arm {
        /// Arm or disarm.
        arm: bool,
        /// Param 2 was the force magic.
        force: bool,
    },
    /// Change to Rover's custom mode number.
    SetMode(u32),
    /// Start the mission (MISSION_START): AUTO from the current item.
    MissionStart,
    /// Return to launch.
    ReturnToLaunch,
    /// Loiter at the present position.
    LoiterUnlimited,
    /// Sail to a point in GUIDED, degE7.
    Reposition {
        /// Latitude, degE7.
        lat_e7: i32,
        /// Longitude, degE7.
        lon_e7: i32,
    },
    /// Set how often message `id` streams: microseconds, -1 off, 0 default.
    MessageInterval {
        /// Message id.
        id: u32,
        /// Interval, us.
        interval_us: i64,
    },
    /// Send message `id` once.
    RequestMessage(u32),
    /// Send AUTOPILOT_VERSION.
    Capabilities,
    /// Send HOME_POSITION.
    HomePosition,
    /// Make mission item `seq` current.
    SetMissionCurrent(u16),
    /// REQUEST_DATA_STREAM: a legacy stream group at `rate_hz` (0 or `start` false stops it).
    DataStream {
        /// The legacy stream group (MAV_DATA_STREAM_ALL = every group).
        stream: MavDataStream,
        /// Rate, Hz.
        rate_hz: u16,
        /// Start (true) or stop.
        start: bool,
    },
    /// A command this vehicle does not implement.
    Unsupported,
}

/// A decoded request with what the ACK needs: the command and who asked (None for messages
/// that get no ACK: SET_MODE, REQUEST_DATA_STREAM, SET_POSITION_TARGET_GLOBAL_INT).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decoded {
    /// The request.
    pub request: Request,
    /// The command to acknowledge, when there is one.
    pub ack: Option<MavCmd>,
}

fn is_finite_all(p: &[f32]) -> bool {
    p.iter().all(|v| v.is_finite())
}

/// Decodes `msg` from `from` if it is a command or command-like message for `own`.
pub fn decode(own: Address, msg: &MavMessage) -> Option<Decoded> {
    match msg {
        MavMessage::COMMAND_LONG(c) if addressed_to(own, c.target_system, c.target_component) => {
            Some(Decoded {
                request: long(c),
                ack: Some(c.command),
            })
        }
        MavMessage::COMMAND_INT(c) if addressed_to(own, c.target_system, c.target_component) => {
            Some(Decoded {
                request: int(c),
                ack: Some(c.command),
            })
        }
        MavMessage::SET_MODE(m) if m.target_system == own.0 || m.target_system == 0 => {
            Some(Decoded {
                request: Request::SetMode(m.custom_mode),
                ack: None,
            })
        }
        MavMessage::REQUEST_DATA_STREAM(r)
            if addressed_to(own, r.target_system, r.target_component) =>
        {
            Some(Decoded {
                request: Request::DataStream {
                    stream: r.req_stream_id,
                    rate_hz: r.req_message_rate,
                    start: r.start_stop != 0,
                },
                ack: None,
            })
        }
        MavMessage::SET_POSITION_TARGET_GLOBAL_INT(p)
            if addressed_to(own, p.target_system, p.target_component) =>
        {
            Some(Decoded {
                request: Request::Reposition {
                    lat_e7: p.lat_int,
                    lon_e7: p.lon_int,
                },
                ack: None,
            })
        }
        _ => None,
    }
}

fn long(c: &COMMAND_LONG_DATA) -> Request {
    let p = [
        c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
    ];
    common(c.command, &p).unwrap_or_else(|| match c.command {
        // COMMAND_LONG carries the position as float degrees in params 5 and 6.
        MavCmd::MAV_CMD_DO_REPOSITION
            if is_finite_all(&p[4..6]) && p[4].abs() <= 90.0 && p[5].abs() <= 180.0 =>
        {
            Request::Reposition {
                lat_e7: (f64::from(p[4]) * 1e7).round() as i32,
                lon_e7: (f64::from(p[5]) * 1e7).round() as i32,
            }
        }
        _ => Request::Unsupported,
    })
}

fn int(c: &COMMAND_INT_DATA) -> Request {
    let p = [
        c.param1,
        c.param2,
        c.param3,
        c.param4,
        f32::NAN,
        f32::NAN,
        c.z,
    ];
    let global = matches!(
        c.frame,
        MavFrame::MAV_FRAME_GLOBAL
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_INT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
    );
    common(c.command, &p).unwrap_or_else(|| match c.command {
        MavCmd::MAV_CMD_DO_REPOSITION
            if global && c.x.abs() <= 900_000_000 && c.y.abs() <= 1_800_000_000 =>
        {
            Request::Reposition {
                lat_e7: c.x,
                lon_e7: c.y,
            }
        }
        _ => Request::Unsupported,
    })
}

/// The commands whose meaning is in params 1-4 alone, identical in both encodings.
fn common(command: MavCmd, p: &[f32; 7]) -> Option<Request> {
    use MavCmd::*;
    let whole = |v: f32| (v.is_finite() && v >= 0.0 && v.fract() == 0.0).then_some(v as u32);
    Some(match command {
        MAV_CMD_COMPONENT_ARM_DISARM if p[0] == 0.0 || p[0] == 1.0 => Request::Arm {
            arm: p[0] == 1.0,
            force: p[1] == FORCE_MAGIC,
        },
        MAV_CMD_DO_SET_MODE => Request::SetMode(whole(p[1])?),
        MAV_CMD_MISSION_START => Request::MissionStart,
        MAV_CMD_NAV_RETURN_TO_LAUNCH => Request::ReturnToLaunch,
        MAV_CMD_NAV_LOITER_UNLIM => Request::LoiterUnlimited,
        MAV_CMD_SET_MESSAGE_INTERVAL if p[1].is_finite() => Request::MessageInterval {
            id: whole(p[0])?,
            interval_us: p[1] as i64,
        },
        MAV_CMD_REQUEST_MESSAGE => Request::RequestMessage(whole(p[0])?),
        MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => Request::Capabilities,
        MAV_CMD_GET_HOME_POSITION => Request::HomePosition,
        MAV_CMD_DO_SET_MISSION_CURRENT => {
            Request::SetMissionCurrent(u16::try_from(whole(p[0])?).ok()?)
        }
        _ => return None,
    })
}

/// The COMMAND_ACK for `command` from `to` with `result`.
pub fn ack(to: Address, command: MavCmd, result: MavResult) -> Outgoing {
    Outgoing::to(
        to,
        MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: to.0,
            target_component: to.1,
        }),
    )
}

/// A COMMAND_LONG to system 1, component 1 with `p` as its seven parameters (for tests).
#[cfg(test)]
pub(crate) fn command_long(command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const OWN: Address = (1, 1);

    fn long_cmd(command: MavCmd, p: [f32; 7]) -> MavMessage {
        command_long(command, p)
    }

    fn req(msg: &MavMessage) -> Request {
        decode(OWN, msg).expect("for us").request
    }

    #[test]
    fn pymavlink_helpers_decode() {
        // set_mode: DO_SET_MODE with p1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, p2 = mode number.
        assert_eq!(
            req(&long_cmd(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [1.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            )),
            Request::SetMode(10)
        );
        // arducopter_arm / disarm, and the force magic.
        assert_eq!(
            req(&long_cmd(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            )),
            Request::Arm {
                arm: true,
                force: false
            }
        );
        let forced = long_cmd(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [0.0, FORCE_MAGIC, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(
            req(&forced),
            Request::Arm {
                arm: false,
                force: true
            }
        );
        assert_eq!(
            req(&long_cmd(MavCmd::MAV_CMD_MISSION_START, [0.0; 7])),
            Request::MissionStart
        );
        assert_eq!(
            req(&long_cmd(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7])),
            Request::ReturnToLaunch
        );
        assert_eq!(
            req(&long_cmd(MavCmd::MAV_CMD_NAV_LOITER_UNLIM, [0.0; 7])),
            Request::LoiterUnlimited
        );
        let legacy = MavMessage::SET_MODE(mavlink::dialects::ardupilotmega::SET_MODE_DATA {
            custom_mode: 4,
            target_system: 1,
            base_mode:
                mavlink::dialects::ardupilotmega::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        });
        assert_eq!(
            decode(OWN, &legacy).map(|d| (d.request, d.ack)),
            Some((Request::SetMode(4), None))
        );
    }

    #[test]
    fn bad_parameters_and_unknown_commands_are_unsupported() {
        assert_eq!(
            req(&long_cmd(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [1.0, f32::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]
            )),
            Request::Unsupported
        );
        assert_eq!(
            req(&long_cmd(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            )),
            Request::Unsupported
        );
        assert_eq!(
            req(&long_cmd(MavCmd::MAV_CMD_DO_FLIGHTTERMINATION, [1.0; 7])),
            Request::Unsupported
        );
        assert_eq!(
            req(&long_cmd(
                MavCmd::MAV_CMD_DO_REPOSITION,
                [0.0, 0.0, 0.0, 0.0, 95.0, 10.0, 0.0]
            )),
            Request::Unsupported
        );
        let d = decode(
            OWN,
            &long_cmd(MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION, [0.0; 7]),
        )
        .expect("for us");
        assert_eq!(
            d.ack,
            Some(MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION),
            "unsupported commands are still acked"
        );
    }

    #[test]
    fn commands_for_others_are_not_ours() {
        let mut m = long_cmd(MavCmd::MAV_CMD_MISSION_START, [0.0; 7]);
        if let MavMessage::COMMAND_LONG(c) = &mut m {
            c.target_system = 7;
        }
        assert_eq!(decode(OWN, &m), None);
    }

    #[test]
    fn reposition_in_both_encodings() {
        let l = long_cmd(
            MavCmd::MAV_CMD_DO_REPOSITION,
            [-1.0, 0.0, 0.0, 0.0, 36.5, 120.25, 0.0],
        );
        assert_eq!(
            req(&l),
            Request::Reposition {
                lat_e7: 365_000_000,
                lon_e7: 1_202_500_000
            }
        );
        let i = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            param1: -1.0,
            param2: 0.0,
            param3: 0.0,
            param4: 0.0,
            x: 365_000_000,
            y: 1_202_500_000,
            z: 0.0,
            command: MavCmd::MAV_CMD_DO_REPOSITION,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            current: 0,
            autocontinue: 0,
        });
        assert_eq!(
            req(&i),
            Request::Reposition {
                lat_e7: 365_000_000,
                lon_e7: 1_202_500_000
            }
        );
    }
}
