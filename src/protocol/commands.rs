//! The command microservice, vehicle side: COMMAND_LONG, COMMAND_INT and the legacy SET_MODE,
//! REQUEST_DATA_STREAM and SET_POSITION_TARGET_GLOBAL_INT messages, decoded into requests, and
//! the COMMAND_ACK that answers each command. This is the one decoder of every MAVLink face
//! here: the flight controller's ground-station session and the boat physics' own face both
//! decode through [`decode`], and each acts on the requests it implements in its own way.
//! Every command gets an ACK; one a vehicle does not implement gets MAV_RESULT_UNSUPPORTED at
//! once (QGC sends several on connect and waits on each).

// SET_MODE and REQUEST_DATA_STREAM are deprecated in the spec but still what pymavlink's
// helpers and MAVProxy send.
#![allow(deprecated)]

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavDataStream, MavFrame, MavMessage, MavModeFlag, MavResult, COMMAND_ACK_DATA,
    COMMAND_INT_DATA, COMMAND_LONG_DATA, MESSAGE_INTERVAL_DATA,
    SET_POSITION_TARGET_GLOBAL_INT_DATA,
};
use mavlink::MessageData;

use super::{addressed_to, Address, Outgoing};

/// Param 2 of ARM_DISARM that forces arming or disarming past the checks (ArduPilot's magic).
pub const FORCE_MAGIC: f32 = 21196.0;

/// Param 6 (COMMAND_INT's y) of PREFLIGHT_REBOOT_SHUTDOWN that makes ArduPilot reboot while
/// armed (`magic_force_reboot_value` in `GCS_MAVLINK::handle_preflight_reboot`).
pub const FORCE_REBOOT_MAGIC: i32 = 20_190_226;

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
    /// DO_REPOSITION: sail to a point in GUIDED, degE7. Outside GUIDED only with
    /// `change_mode` (param 2 has MAV_DO_REPOSITION_FLAGS_CHANGE_MODE), as in ArduPilot Rover.
    Reposition {
        /// Latitude, degE7.
        lat_e7: i32,
        /// Longitude, degE7.
        lon_e7: i32,
        /// The command may switch to GUIDED.
        change_mode: bool,
    },
    /// SET_POSITION_TARGET_GLOBAL_INT with its position used: the new GUIDED target, degE7.
    /// ArduPilot Rover ignores the message outside GUIDED (and does not switch mode).
    GuidedTarget {
        /// Latitude, degE7.
        lat_e7: i32,
        /// Longitude, degE7.
        lon_e7: i32,
    },
    /// SET_POSITION_TARGET_GLOBAL_INT without ACC_IGNORE in its type_mask: ArduPilot Rover
    /// ignores it and, in GUIDED, says why.
    SetpointNeedsAccIgnore,
    /// SET_MESSAGE_INTERVAL: how often message `id` streams, microseconds, -1 off, 0 default
    /// (the rule is [`crate::protocol::streams::Schedule::set_message_interval`]). Both are
    /// the params as ArduPilot's C casts read them: truncated, a parameter out of range (NaN
    /// included) an id no message has or an interval of `i32::MIN`, which the rule refuses.
    MessageInterval {
        /// Message id (param 1).
        id: u32,
        /// Interval, us (param 2).
        interval_us: i32,
    },
    /// GET_MESSAGE_INTERVAL (or REQUEST_MESSAGE of MESSAGE_INTERVAL, whose param 2 is the id,
    /// as ArduPilot takes it): answer with MESSAGE_INTERVAL for message `id`, cast as above.
    GetMessageInterval(u32),
    /// Send message `id` once.
    RequestMessage(u32),
    /// Send AUTOPILOT_VERSION.
    Capabilities,
    /// Send HOME_POSITION.
    HomePosition,
    /// DO_SET_MISSION_CURRENT with its params 1 (seq, -1 = keep the item) and 2 (reset), for
    /// the mission server's `do_set_mission_current`, which owns the rule.
    SetMissionCurrent {
        /// Param 1.
        seq: f32,
        /// Param 2.
        reset: f32,
    },
    /// REQUEST_DATA_STREAM: a legacy stream group at `rate_hz` (0 or `start` false stops it).
    /// A start_stop other than 0 or 1 is no request (ArduPilot returns without a word).
    DataStream {
        /// The legacy stream group (MAV_DATA_STREAM_ALL = every group).
        stream: MavDataStream,
        /// Rate, Hz.
        rate_hz: u16,
        /// Start (true) or stop.
        start: bool,
    },
    /// MAV_CMD_DO_SET_SERVO: output `channel` (param 1) to `pwm` us (param 2), for
    /// [`crate::protocol::outputs::do_set_servo`], which owns the rule.
    SetServo {
        /// Param 1, the output number.
        channel: f32,
        /// Param 2, the pulse, us.
        pwm: f32,
    },
    /// MAV_CMD_USER_1, the companion's servo contract (params 1-3: rudder us, mainsail us, hold
    /// ms; [`crate::protocol::outputs::parse_request`] owns the rule). COMMAND_LONG only, as
    /// the script on a real ArduPilot takes it; as COMMAND_INT it is [`Request::Unsupported`].
    ServoContract([f32; 3]),
    /// MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: param 1 (1 reboot, 3 to the bootloader) and whether
    /// param 6 (COMMAND_INT's y) carries ArduPilot's force value for a reboot while armed.
    Reboot {
        /// Param 1.
        param1: f32,
        /// Param 6 was [`FORCE_REBOOT_MAGIC`].
        forced: bool,
    },
    /// A command this vehicle implements, with parameters ArduPilot refuses (MAV_RESULT_DENIED):
    /// a DO_SET_MODE without MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, a DO_REPOSITION to 0,0.
    Denied,
    /// A command this vehicle does not implement.
    Unsupported,
}

impl Request {
    /// Whether the reply goes out before the COMMAND_ACK: ArduPilot sends MESSAGE_INTERVAL from
    /// inside its GET_MESSAGE_INTERVAL handler, and the ACK after it returns (measured on its
    /// SITL); the messages other commands ask for are queued and follow their ACK.
    pub fn reply_precedes_ack(&self) -> bool {
        matches!(self, Request::GetMessageInterval(_))
    }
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
        // ArduPilot's handle_set_mode runs the same rule as DO_SET_MODE but sends no
        // COMMAND_ACK (the ArduRover 4.7 SITL answers none; 4.0-4.5 acked with command 11,
        // the message id, which is no MAV_CMD): the client watches HEARTBEAT.
        MavMessage::SET_MODE(m) if m.target_system == own.0 || m.target_system == 0 => {
            Some(Decoded {
                request: set_mode(m.base_mode.bits(), m.custom_mode),
                ack: None,
            })
        }
        // ArduPilot's handle_request_data_stream takes start_stop 0 and 1 and ignores the rest.
        MavMessage::REQUEST_DATA_STREAM(r)
            if addressed_to(own, r.target_system, r.target_component) && r.start_stop <= 1 =>
        {
            Some(Decoded {
                request: Request::DataStream {
                    stream: r.req_stream_id,
                    rate_hz: r.req_message_rate,
                    start: r.start_stop == 1,
                },
                ack: None,
            })
        }
        MavMessage::SET_POSITION_TARGET_GLOBAL_INT(p)
            if addressed_to(own, p.target_system, p.target_component) =>
        {
            setpoint(p).map(|request| Decoded { request, ack: None })
        }
        _ => None,
    }
}

fn long(c: &COMMAND_LONG_DATA) -> Request {
    let p = [
        c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
    ];
    common(c.command, &p).unwrap_or_else(|| match c.command {
        // COMMAND_LONG carries the position as float degrees in params 5 and 6. ArduPilot
        // turns a NaN there into 0 (convert_COMMAND_LONG_loc_param), which the 0,0 rule then
        // refuses; an infinite one is out of range. Either way: DENIED.
        MavCmd::MAV_CMD_DO_REPOSITION => {
            let deg_e7 = |v: f32| {
                let v = f64::from(v) * 1e7;
                // In range for i32 whenever |v| <= 180e7; the range check refuses the rest.
                if v.is_finite() {
                    v.round() as i32
                } else {
                    0
                }
            };
            reposition(p[1], deg_e7(p[4]), deg_e7(p[5]), p[6], true)
        }
        MavCmd::MAV_CMD_USER_1 => Request::ServoContract([p[0], p[1], p[2]]),
        // ArduPilot turns COMMAND_LONG into COMMAND_INT with y = (int32_t)param6.
        MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN => Request::Reboot {
            param1: p[0],
            forced: ap_i32(p[5]) == FORCE_REBOOT_MAGIC,
        },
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
        MavCmd::MAV_CMD_DO_REPOSITION => reposition(c.param2, c.x, c.y, c.z, global),
        MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN => Request::Reboot {
            param1: c.param1,
            forced: c.y == FORCE_REBOOT_MAGIC,
        },
        _ => Request::Unsupported,
    })
}

/// ArduPilot Rover's DO_REPOSITION (GCS_MAVLINK_Rover::handle_command_int_do_reposition and
/// GCS_MAVLINK::location_from_command_t): lat and lon both 0 is no target; the position must
/// be a valid latitude and longitude in a global frame, the altitude a finite number within
/// LOCATION_ALT_MAX_M; param 2's MAV_DO_REPOSITION_FLAGS_CHANGE_MODE lets the command switch
/// to GUIDED. Anything else is DENIED. Param 1 (ground speed) is not used: a sailboat's speed
/// is the wind's.
fn reposition(flags: f32, lat_e7: i32, lon_e7: i32, alt: f32, global: bool) -> Request {
    // Location's altitude limit, m (AP_Common/Location.h: LOCATION_ALT_MAX_M).
    const LOCATION_ALT_MAX_M: f32 = 83_000.0;
    let valid = global
        && !(lat_e7 == 0 && lon_e7 == 0)
        && lat_e7.unsigned_abs() <= 900_000_000
        && lon_e7.unsigned_abs() <= 1_800_000_000
        && alt.is_finite()
        && alt.abs() <= LOCATION_ALT_MAX_M;
    if !valid {
        return Request::Denied;
    }
    // ArduPilot casts param 2 to an integer and tests bit 0 (MAV_DO_REPOSITION_FLAGS_CHANGE_MODE).
    let change_mode = flags.is_finite() && (flags as i32) & 1 == 1;
    Request::Reposition {
        lat_e7,
        lon_e7,
        change_mode,
    }
}

/// ArduPilot's _set_mode_common, for DO_SET_MODE and SET_MODE: with
/// MAV_MODE_FLAG_CUSTOM_MODE_ENABLED in the base mode the custom mode is the Rover mode to
/// change to; a base mode of exactly MAV_MODE_FLAG_DECODE_POSITION_SAFETY with custom mode 0 or 1
/// works the safety switch, which this vehicle does not have (UNSUPPORTED); any other base mode
/// is DENIED: the base mode's other bits (armed, guided, auto, ...) are never acted on.
fn set_mode(base: u8, custom: u32) -> Request {
    // MAV_MODE_FLAG_DECODE_POSITION_SAFETY, the SAFETY_ARMED bit on its own.
    const DECODE_POSITION_SAFETY: u8 = 128;
    if base & MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() != 0 {
        Request::SetMode(custom)
    } else if base == DECODE_POSITION_SAFETY && custom <= 1 {
        Request::Unsupported
    } else {
        Request::Denied
    }
}

/// ArduPilot Rover's SET_POSITION_TARGET_GLOBAL_INT (GCS_MAVLINK_Rover::
/// handle_set_position_target_global_int), for a vehicle that steers to points: a frame that is
/// not global, or a used position that is not a valid latitude and longitude, is ignored (None);
/// any of the X/Y/Z IGNORE bits means the position is not used, so lat/lon are never read then
/// (a yaw-only or velocity-only setpoint does not send the boat to 0,0); a setpoint without every
/// ACC_IGNORE bit is refused. Rover turns a position-less setpoint into a heading or turn rate
/// at a speed; a sailboat cannot hold a heading or a speed of its own choosing against the wind,
/// so such a setpoint leaves the target as it is (None).
fn setpoint(p: &SET_POSITION_TARGET_GLOBAL_INT_DATA) -> Option<Request> {
    // POSITION_TARGET_TYPEMASK bits: X, Y, Z ignore are 1, 2, 4; AX, AY, AZ ignore 64, 128, 256.
    const POS_IGNORE: u16 = 0b111;
    const ACC_IGNORE: u16 = 0b111 << 6;
    let global = matches!(
        p.coordinate_frame,
        MavFrame::MAV_FRAME_GLOBAL
            | MavFrame::MAV_FRAME_GLOBAL_INT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT
            | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
    );
    if !global {
        return None;
    }
    let mask = p.type_mask.bits();
    let use_position = mask & POS_IGNORE == 0;
    if use_position
        && (p.lat_int.unsigned_abs() > 900_000_000 || p.lon_int.unsigned_abs() > 1_800_000_000)
    {
        return None;
    }
    if mask & ACC_IGNORE != ACC_IGNORE {
        return Some(Request::SetpointNeedsAccIgnore);
    }
    use_position.then_some(Request::GuidedTarget {
        lat_e7: p.lat_int,
        lon_e7: p.lon_int,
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
        MAV_CMD_DO_SET_MODE => {
            // ArduPilot casts param 1 to the uint8 base mode and param 2 to the custom mode;
            // here a base mode must be a whole number in 0..=255 (DENIED otherwise) and a
            // custom mode a whole number (UNSUPPORTED otherwise, as before).
            let Some(base) = whole(p[0]).and_then(|b| u8::try_from(b).ok()) else {
                return Some(Request::Denied);
            };
            set_mode(base, whole(p[1])?)
        }
        MAV_CMD_MISSION_START => Request::MissionStart,
        MAV_CMD_NAV_RETURN_TO_LAUNCH => Request::ReturnToLaunch,
        MAV_CMD_NAV_LOITER_UNLIM => Request::LoiterUnlimited,
        MAV_CMD_SET_MESSAGE_INTERVAL => Request::MessageInterval {
            id: ap_u32(p[0]),
            interval_us: ap_i32(p[1]),
        },
        MAV_CMD_GET_MESSAGE_INTERVAL => Request::GetMessageInterval(ap_u32(p[0])),
        // ArduPilot answers REQUEST_MESSAGE of MESSAGE_INTERVAL as GET_MESSAGE_INTERVAL of the
        // message in param 2 (handle_command_request_message).
        MAV_CMD_REQUEST_MESSAGE if whole(p[0]) == Some(MESSAGE_INTERVAL_DATA::ID) => {
            Request::GetMessageInterval(ap_u32(p[1]))
        }
        MAV_CMD_REQUEST_MESSAGE => Request::RequestMessage(whole(p[0])?),
        MAV_CMD_DO_SET_SERVO => Request::SetServo {
            channel: p[0],
            pwm: p[1],
        },
        MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => Request::Capabilities,
        MAV_CMD_GET_HOME_POSITION => Request::HomePosition,
        MAV_CMD_DO_SET_MISSION_CURRENT => Request::SetMissionCurrent {
            seq: p[0],
            reset: p[1],
        },
        _ => return None,
    })
}

/// A float parameter as C's `(uint32_t)` cast reads it (truncated); out of range, which is
/// undefined in C, `u32::MAX`, an id no message has.
fn ap_u32(v: f32) -> u32 {
    if v.is_finite() && v > -1.0 && v < 4_294_967_296.0 {
        // In range, so the truncating cast is C's.
        v as u32
    } else {
        u32::MAX
    }
}

/// A float parameter as C's `(int32_t)` cast reads it (truncated); out of range or NaN, which
/// is undefined in C, `i32::MIN`, what x86's conversion gives and every rule here refuses.
fn ap_i32(v: f32) -> i32 {
    // NaN and the infinities are outside the range too.
    if (-2_147_483_648.0..2_147_483_648.0).contains(&v) {
        v as i32
    } else {
        i32::MIN
    }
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

/// A COMMAND_LONG to `target` with `p` as its seven parameters.
pub fn command_long_to(target: Address, command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: target.0,
        target_component: target.1,
        confirmation: 0,
    })
}

/// A COMMAND_LONG to system 1, component 1 with `p` as its seven parameters (for tests).
#[cfg(test)]
pub(crate) fn command_long(command: MavCmd, p: [f32; 7]) -> MavMessage {
    command_long_to((1, 1), command, p)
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

    /// The request of a COMMAND_LONG with params 1 and 2, the rest 0.
    fn req2(command: MavCmd, p1: f32, p2: f32) -> Request {
        req(&long_cmd(command, [p1, p2, 0.0, 0.0, 0.0, 0.0, 0.0]))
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
            Request::Denied,
            "ArduPilot: an invalid location is DENIED"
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
                lon_e7: 1_202_500_000,
                change_mode: false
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
                lon_e7: 1_202_500_000,
                change_mode: false
            }
        );
    }

    fn reposition_int(param2: f32, x: i32, y: i32, z: f32, frame: MavFrame) -> MavMessage {
        MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            param1: -1.0,
            param2,
            param3: 0.0,
            param4: f32::NAN,
            x,
            y,
            z,
            command: MavCmd::MAV_CMD_DO_REPOSITION,
            target_system: 1,
            target_component: 1,
            frame,
            current: 0,
            autocontinue: 0,
        })
    }

    #[test]
    fn reposition_follows_ardupilot_rover() {
        use MavFrame::*;
        // QGC's "go to here": MAV_DO_REPOSITION_FLAGS_CHANGE_MODE in param 2, z the altitude.
        assert_eq!(
            req(&reposition_int(
                1.0,
                365_000_000,
                1_202_500_000,
                12.0,
                MAV_FRAME_GLOBAL
            )),
            Request::Reposition {
                lat_e7: 365_000_000,
                lon_e7: 1_202_500_000,
                change_mode: true
            }
        );
        // 0,0 is no target, in either encoding (a NaN lat/lon in COMMAND_LONG becomes 0).
        assert_eq!(
            req(&reposition_int(1.0, 0, 0, 0.0, MAV_FRAME_GLOBAL)),
            Request::Denied
        );
        for (lat, lon) in [(0.0, 0.0), (f32::NAN, f32::NAN)] {
            assert_eq!(
                req(&long_cmd(
                    MavCmd::MAV_CMD_DO_REPOSITION,
                    [-1.0, 1.0, 0.0, 0.0, lat, lon, 0.0]
                )),
                Request::Denied,
                "{lat},{lon}"
            );
        }
        // A NaN altitude, a local frame, a latitude past the pole: DENIED, as ArduPilot.
        assert_eq!(
            req(&reposition_int(
                1.0,
                365_000_000,
                1_202_500_000,
                f32::NAN,
                MAV_FRAME_GLOBAL
            )),
            Request::Denied
        );
        assert_eq!(
            req(&reposition_int(
                1.0,
                365_000_000,
                1_202_500_000,
                0.0,
                MAV_FRAME_LOCAL_NED
            )),
            Request::Denied
        );
        assert_eq!(
            req(&reposition_int(
                1.0,
                900_000_001,
                1_202_500_000,
                0.0,
                MAV_FRAME_GLOBAL
            )),
            Request::Denied
        );
    }

    fn setpoint_msg(type_mask: u16, lat: i32, lon: i32, frame: MavFrame) -> MavMessage {
        use mavlink::dialects::ardupilotmega::PositionTargetTypemask;
        MavMessage::SET_POSITION_TARGET_GLOBAL_INT(SET_POSITION_TARGET_GLOBAL_INT_DATA {
            type_mask: PositionTargetTypemask::from_bits_retain(type_mask),
            lat_int: lat,
            lon_int: lon,
            yaw: 1.0,
            target_system: 1,
            target_component: 1,
            coordinate_frame: frame,
            ..Default::default()
        })
    }

    #[test]
    fn setpoints_honour_the_type_mask() {
        use MavFrame::*;
        // Velocity, acceleration and yaw rate ignored: a position setpoint.
        let position = 0b1101_1111_1000;
        assert_eq!(
            decode(
                OWN,
                &setpoint_msg(position, 365_000_000, 1_202_500_000, MAV_FRAME_GLOBAL_INT)
            )
            .map(|d| (d.request, d.ack)),
            Some((
                Request::GuidedTarget {
                    lat_e7: 365_000_000,
                    lon_e7: 1_202_500_000
                },
                None
            ))
        );
        // Yaw only (position, velocity, acceleration and yaw rate ignored), lat/lon left 0: no
        // target at 0,0 - the setpoint changes nothing here.
        let yaw_only = 0b1001_1111_1111;
        assert_eq!(
            decode(OWN, &setpoint_msg(yaw_only, 0, 0, MAV_FRAME_GLOBAL_INT)),
            None
        );
        // ArduPilot reads the position as ignored when any of X, Y, Z is.
        assert_eq!(
            decode(
                OWN,
                &setpoint_msg(
                    position | 0b100,
                    365_000_000,
                    1_202_500_000,
                    MAV_FRAME_GLOBAL
                )
            ),
            None
        );
        // Without ACC_IGNORE: refused (in GUIDED with ArduPilot's text).
        assert_eq!(
            req(&setpoint_msg(
                0b1100_0011_1000,
                365_000_000,
                1_202_500_000,
                MAV_FRAME_GLOBAL
            )),
            Request::SetpointNeedsAccIgnore
        );
        // A local frame, or a used position off the globe: ignored.
        assert_eq!(
            decode(
                OWN,
                &setpoint_msg(position, 365_000_000, 1_202_500_000, MAV_FRAME_LOCAL_NED)
            ),
            None
        );
        assert_eq!(
            decode(
                OWN,
                &setpoint_msg(position, 950_000_000, 1_202_500_000, MAV_FRAME_GLOBAL)
            ),
            None
        );
    }

    #[test]
    fn set_mode_needs_the_custom_mode_flag() {
        let do_set_mode = |p1, p2| req2(MavCmd::MAV_CMD_DO_SET_MODE, p1, p2);
        // The custom-mode flag with others (armed, as MAVProxy and QGC may add): a mode change.
        assert_eq!(do_set_mode(129.0, 15.0), Request::SetMode(15));
        // A base mode without the flag is never a mode change, nor arming (ArduPilot: DENIED).
        assert_eq!(do_set_mode(0.0, 15.0), Request::Denied);
        assert_eq!(do_set_mode(128.0 + 64.0 + 16.0, 15.0), Request::Denied);
        assert_eq!(do_set_mode(f32::NAN, 15.0), Request::Denied);
        assert_eq!(do_set_mode(256.0, 15.0), Request::Denied);
        // The safety-switch form (base 128, custom 0 or 1): no safety switch here.
        assert_eq!(do_set_mode(128.0, 0.0), Request::Unsupported);
        // The legacy message: the same rule, and no COMMAND_ACK (ArduPilot sends none).
        let legacy = |base: u8| {
            decode(
                OWN,
                &MavMessage::SET_MODE(mavlink::dialects::ardupilotmega::SET_MODE_DATA {
                    custom_mode: 15,
                    target_system: 1,
                    base_mode: MavModeFlag::from_bits_retain(base),
                }),
            )
            .map(|d| (d.request, d.ack))
        };
        assert_eq!(legacy(1), Some((Request::SetMode(15), None)));
        assert_eq!(legacy(0), Some((Request::Denied, None)));
        assert_eq!(legacy(128 | 16), Some((Request::Denied, None)));
    }

    #[test]
    fn interval_commands_read_their_params_as_ardupilots_casts() {
        let set = |p1, p2| req2(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, p1, p2);
        let interval = |id, interval_us| Request::MessageInterval { id, interval_us };
        assert_eq!(set(30.0, 100_000.0), interval(30, 100_000));
        // (uint32_t)30.5 is 30, (int32_t)-1.5 is -1: truncated, as ArduPilot.
        assert_eq!(set(30.5, -1.5), interval(30, -1));
        // Out of range or NaN: an id no message has, an interval every rule refuses.
        assert_eq!(set(f32::NAN, 0.0), interval(u32::MAX, 0));
        assert_eq!(set(-3.0, 0.0), interval(u32::MAX, 0));
        assert_eq!(set(30.0, f32::NAN), interval(30, i32::MIN));
        assert_eq!(set(30.0, 3e9), interval(30, i32::MIN));
        assert_eq!(
            req(&long_cmd(MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL, [30.0; 7])),
            Request::GetMessageInterval(30)
        );
        // REQUEST_MESSAGE of MESSAGE_INTERVAL (244) asks for param 2's interval.
        let mut p = [0.0; 7];
        (p[0], p[1]) = (244.0, 33.0);
        let d = decode(OWN, &long_cmd(MavCmd::MAV_CMD_REQUEST_MESSAGE, p)).expect("for us");
        assert_eq!(d.request, Request::GetMessageInterval(33));
        assert!(d.request.reply_precedes_ack());
        assert!(!Request::RequestMessage(33).reply_precedes_ack());
        assert_eq!(d.ack, Some(MavCmd::MAV_CMD_REQUEST_MESSAGE));
    }

    #[test]
    fn the_physics_faces_commands_decode_here_too() {
        let mut p = [0.0; 7];
        (p[0], p[1], p[2]) = (1.0, 1750.0, 300.0);
        assert_eq!(
            req(&long_cmd(MavCmd::MAV_CMD_DO_SET_SERVO, p)),
            Request::SetServo {
                channel: 1.0,
                pwm: 1750.0
            }
        );
        assert_eq!(
            req(&long_cmd(MavCmd::MAV_CMD_USER_1, p)),
            Request::ServoContract([1.0, 1750.0, 300.0])
        );
        let int = |command, param1: f32, y: i32| {
            MavMessage::COMMAND_INT(COMMAND_INT_DATA {
                param1,
                param2: 1750.0,
                y,
                command,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            })
        };
        // DO_SET_SERVO in both encodings; the servo contract as COMMAND_LONG only (the script
        // on a real ArduPilot reads COMMAND_LONG; ArduPilot itself has no USER_1).
        assert_eq!(
            req(&int(MavCmd::MAV_CMD_DO_SET_SERVO, 4.0, 0)),
            Request::SetServo {
                channel: 4.0,
                pwm: 1750.0
            }
        );
        assert_eq!(
            req(&int(MavCmd::MAV_CMD_USER_1, 1.0, 0)),
            Request::Unsupported
        );
        // The reboot's force value: param 6 of COMMAND_LONG, y of COMMAND_INT.
        let mut p = [0.0; 7];
        (p[0], p[5]) = (1.0, 20_190_226.0);
        let forced = |param1, forced| Request::Reboot { param1, forced };
        assert_eq!(
            req(&long_cmd(MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, p)),
            forced(1.0, true)
        );
        p[5] = 20_190_227.0;
        assert_eq!(
            req(&long_cmd(MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, p)),
            forced(1.0, false)
        );
        let reboot = MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN;
        assert_eq!(
            req(&int(reboot, 3.0, FORCE_REBOOT_MAGIC)),
            forced(3.0, true)
        );
        assert_eq!(req(&int(reboot, 3.0, 0)), forced(3.0, false));
    }

    #[test]
    fn request_data_stream_ignores_a_start_stop_past_1() {
        use mavlink::dialects::ardupilotmega::REQUEST_DATA_STREAM_DATA;
        let rds = |start_stop| {
            decode(
                OWN,
                &MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
                    req_message_rate: 4,
                    target_system: 1,
                    target_component: 1,
                    req_stream_id: MavDataStream::MAV_DATA_STREAM_EXTRA1,
                    start_stop,
                }),
            )
            .map(|d| d.request)
        };
        let group = |start| Request::DataStream {
            stream: MavDataStream::MAV_DATA_STREAM_EXTRA1,
            rate_hz: 4,
            start,
        };
        assert_eq!(rds(1), Some(group(true)));
        assert_eq!(rds(0), Some(group(false)));
        // ArduPilot's SITL: start_stop 2 left EXTRA1 as it was.
        assert_eq!(rds(2), None);
    }

    #[test]
    fn set_mission_current_passes_its_params_to_the_mission_server() {
        assert_eq!(
            req(&long_cmd(
                MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
                [-1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            )),
            Request::SetMissionCurrent {
                seq: -1.0,
                reset: 1.0
            }
        );
    }
}
