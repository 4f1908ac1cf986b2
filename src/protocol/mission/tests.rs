//! The mission protocol's tests: uploads, downloads, the current item, guided items and WPL
//! files, driven through [`MissionServer::handle`] as a GCS would.

use super::*;
use crate::protocol::{Address, Outgoing};
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType, MavResult, MissionState,
    MISSION_ACK_DATA, MISSION_CLEAR_ALL_DATA, MISSION_COUNT_DATA, MISSION_CURRENT_DATA,
    MISSION_ITEM_DATA, MISSION_REQUEST_DATA, MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
    MISSION_SET_CURRENT_DATA,
};

const OWN: Address = (1, 1);
const GCS: Address = (255, 190);
const OTHER: Address = (254, 1);
const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;

/// Home plus `n` waypoints, a few hundred metres apart.
fn plan(n: u16, offset: i32) -> Mission {
    let items = (0..=n)
        .map(|seq| {
            MissionItem::waypoint(
                seq,
                356_000_000 + offset + i32::from(seq) * 3000,
                1_397_000_000,
            )
        })
        .collect();
    Mission::new(items)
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

fn request_int(seq: u16) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: OWN.0,
        target_component: OWN.1,
        mission_type: MISSION,
    })
}

fn request_list() -> MavMessage {
    MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: OWN.0,
        target_component: OWN.1,
        mission_type: MISSION,
    })
}

fn gcs_ack() -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: OWN.0,
        target_component: OWN.1,
        mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
        mission_type: MISSION,
        opaque_id: 0,
    })
}

/// Seqs requested with MISSION_REQUEST_INT in `out`.
fn requested(out: &[Outgoing]) -> Vec<u16> {
    out.iter()
        .filter_map(|o| match &o.msg {
            MavMessage::MISSION_REQUEST_INT(m) => Some(m.seq),
            _ => None,
        })
        .collect()
}

/// The single MISSION_ACK in `out`.
fn ack_in(out: &[Outgoing]) -> Option<MISSION_ACK_DATA> {
    match out {
        [Outgoing {
            msg: MavMessage::MISSION_ACK(m),
            ..
        }] => Some(m.clone()),
        _ => None,
    }
}

fn result_of(out: &[Outgoing]) -> Option<MavMissionResult> {
    ack_in(out).map(|a| a.mavtype)
}

/// Uploads `mission` item by item, answering exactly what is requested.
fn upload(server: &mut MissionServer, now_ms: u64, mission: &Mission) -> Vec<Outgoing> {
    let mut out = server.handle(now_ms, GCS, &count(mission.len() as u16));
    while let [seq] = requested(&out)[..] {
        out = server.handle(now_ms, GCS, &item(&mission.items[usize::from(seq)]));
    }
    out
}

fn server_with(mission: Mission) -> MissionServer {
    let mut server = MissionServer::new(OWN);
    server.set_mission(mission).expect("test mission is valid");
    server
}

#[test]
fn in_order_upload_replaces_mission_and_acks_with_its_id() {
    let mut server = MissionServer::new(OWN);
    let mission = plan(3, 0);
    let out = server.handle(0, GCS, &count(4));
    assert_eq!(requested(&out), [0]);
    assert_eq!(out[0].target, GCS);
    let out = upload(&mut server, 0, &mission);
    let ack = ack_in(&out).expect("final ack");
    assert_eq!(ack.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
    assert_eq!(ack.opaque_id, mission.opaque_id());
    assert_ne!(ack.opaque_id, 0);
    assert_eq!(server.mission(), &mission);
    assert_eq!(server.take_events(), [MissionEvent::Changed]);
    assert!(!server.is_uploading());
}

#[test]
fn item_ahead_of_sequence_is_dropped_and_expected_one_requested() {
    let mut server = MissionServer::new(OWN);
    let mission = plan(3, 0);
    server.handle(0, GCS, &count(4));
    server.handle(0, GCS, &item(&mission.items[0]));
    let out = server.handle(0, GCS, &item(&mission.items[2]));
    assert_eq!(requested(&out), [1]);
    let out = server.handle(0, GCS, &item(&mission.items[1]));
    assert_eq!(requested(&out), [2]);
    server.handle(0, GCS, &item(&mission.items[2]));
    let out = server.handle(0, GCS, &item(&mission.items[3]));
    assert_eq!(
        result_of(&out),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    assert_eq!(server.mission(), &mission);
}

#[test]
fn duplicate_item_is_ignored() {
    let mut server = MissionServer::new(OWN);
    let mission = plan(2, 0);
    server.handle(0, GCS, &count(3));
    server.handle(0, GCS, &item(&mission.items[0]));
    assert!(server.handle(0, GCS, &item(&mission.items[0])).is_empty());
    server.handle(0, GCS, &item(&mission.items[1]));
    let out = server.handle(0, GCS, &item(&mission.items[2]));
    assert_eq!(
        result_of(&out),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
}

#[test]
fn missing_item_is_requested_again_after_its_timeout() {
    let mut server = MissionServer::new(OWN);
    let mission = plan(2, 0);
    server.handle(0, GCS, &count(3));
    // The first item gets the long timeout.
    assert!(server.poll(1499).is_empty());
    assert_eq!(requested(&server.poll(1500)), [0]);
    server.handle(1600, GCS, &item(&mission.items[0]));
    // Later items get the short one.
    assert!(server.poll(1849).is_empty());
    assert_eq!(requested(&server.poll(1850)), [1]);
    assert!(server.poll(1851).is_empty());
    server.handle(1900, GCS, &item(&mission.items[1]));
    let out = server.handle(1900, GCS, &item(&mission.items[2]));
    assert_eq!(
        result_of(&out),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    assert_eq!(server.mission(), &mission);
}

#[test]
fn exhausted_retries_cancel_the_upload_and_keep_the_old_mission() {
    let old = plan(1, 0);
    let mut server = server_with(old.clone());
    let new = plan(2, 50_000);
    server.handle(0, GCS, &count(3));
    server.handle(0, GCS, &item(&new.items[0]));
    let mut now = 0;
    for _ in 0..5 {
        now += 250;
        assert_eq!(requested(&server.poll(now)), [1]);
    }
    now += 250;
    let out = server.poll(now);
    assert_eq!(out[0].target, GCS);
    assert_eq!(
        result_of(&out),
        Some(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED)
    );
    assert!(!server.is_uploading());
    assert_eq!(server.mission(), &old);
    assert!(server.take_events().is_empty());
    // A late item after the cancel is not part of any transaction.
    assert!(server.handle(now, GCS, &item(&new.items[1])).is_empty());
}

fn refused_upload(bad: MissionItem) -> (MissionServer, Vec<Outgoing>) {
    let old = plan(1, 0);
    let mut server = server_with(old);
    let mut new = plan(2, 50_000);
    new.items[1] = bad;
    let out = upload(&mut server, 0, &new);
    (server, out)
}

#[test]
fn unsupported_command_is_refused_and_the_old_mission_kept() {
    // A local-frame take-off: not among the commands ArduPilot stores.
    let mut bad = MissionItem::waypoint(1, 356_000_000, 1_397_000_000);
    bad.command = MavCmd::MAV_CMD_NAV_TAKEOFF_LOCAL;
    let (server, out) = refused_upload(bad);
    assert_eq!(
        result_of(&out),
        Some(MavMissionResult::MAV_MISSION_UNSUPPORTED)
    );
    assert_eq!(server.mission(), &plan(1, 0));
    assert!(!server.is_uploading());
}

#[test]
fn unsupported_frame_is_refused_and_the_old_mission_kept() {
    let mut bad = MissionItem::waypoint(1, 356_000_000, 1_397_000_000);
    bad.frame = MavFrame::MAV_FRAME_LOCAL_NED;
    let (server, out) = refused_upload(bad);
    assert_eq!(
        result_of(&out),
        Some(MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME)
    );
    assert_eq!(server.mission(), &plan(1, 0));
}

#[test]
fn bad_positions_and_params_name_the_field() {
    use MavMissionResult::*;
    let wp = || MissionItem::waypoint(1, 356_000_000, 1_397_000_000);
    let cases = [
        (
            MissionItem {
                x: 900_000_001,
                ..wp()
            },
            MAV_MISSION_INVALID_PARAM5_X,
        ),
        (
            MissionItem {
                y: -1_800_000_001,
                ..wp()
            },
            MAV_MISSION_INVALID_PARAM6_Y,
        ),
        (
            MissionItem {
                param1: f32::INFINITY,
                ..wp()
            },
            MAV_MISSION_INVALID_PARAM1,
        ),
        (
            MissionItem {
                param2: f32::NAN,
                ..wp()
            },
            MAV_MISSION_INVALID_PARAM2,
        ),
        (
            MissionItem {
                param2: -1.0,
                ..wp()
            },
            MAV_MISSION_INVALID_PARAM2,
        ),
        (
            MissionItem {
                param4: f32::NEG_INFINITY,
                ..wp()
            },
            MAV_MISSION_INVALID_PARAM4,
        ),
        (
            MissionItem {
                z: f32::INFINITY,
                ..wp()
            },
            MAV_MISSION_INVALID_PARAM7,
        ),
    ];
    for (bad, expected) in cases {
        let (server, out) = refused_upload(bad);
        assert_eq!(result_of(&out), Some(expected));
        assert_eq!(server.mission(), &plan(1, 0));
    }
    // NaN yaw means "vehicle's choice"; RTL carries no position and may use frame MISSION.
    assert_eq!(
        MissionItem {
            param4: f32::NAN,
            ..wp()
        }
        .validate(),
        Ok(())
    );
    let rtl = MissionItem {
        command: MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
        frame: MavFrame::MAV_FRAME_MISSION,
        x: i32::MAX,
        ..wp()
    };
    assert_eq!(rtl.validate(), Ok(()));
    let loiter = MissionItem {
        command: MavCmd::MAV_CMD_NAV_LOITER_UNLIM,
        ..wp()
    };
    assert_eq!(loiter.validate(), Ok(()));
    let loiter_in_mission_frame = MissionItem {
        frame: MavFrame::MAV_FRAME_MISSION,
        ..loiter
    };
    assert_eq!(
        loiter_in_mission_frame.validate(),
        Err(MAV_MISSION_UNSUPPORTED_FRAME)
    );
}

#[test]
fn too_long_a_mission_is_refused_and_ends_the_partners_upload() {
    let config = MissionConfig {
        max_items: 3,
        ..MissionConfig::default()
    };
    let mut server = MissionServer::new(OWN).with_config(config);
    server.handle(0, GCS, &count(3));
    let out = server.handle(0, GCS, &count(4));
    assert_eq!(
        result_of(&out),
        Some(MavMissionResult::MAV_MISSION_NO_SPACE)
    );
    assert!(!server.is_uploading());
}

#[test]
fn count_zero_clears_the_mission() {
    let mut server = server_with(plan(2, 0));
    let out = server.handle(0, GCS, &count(0));
    let ack = ack_in(&out).expect("ack");
    assert_eq!(ack.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
    assert_eq!(ack.opaque_id, Mission::default().opaque_id());
    assert!(server.mission().is_empty());
    assert_eq!(server.current_seq(), 0);
    assert_eq!(server.take_events(), [MissionEvent::Changed]);
}

#[test]
fn clear_all_clears_the_mission() {
    let mut server = server_with(plan(2, 0));
    let clear = MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: OWN.0,
        target_component: OWN.1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_ALL,
    });
    let out = server.handle(0, GCS, &clear);
    assert_eq!(
        result_of(&out),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    assert!(server.mission().is_empty());
}

#[test]
fn download_answers_any_seq_in_any_order_repeatedly() {
    let mission = plan(3, 0);
    let mut server = server_with(mission.clone());
    let out = server.handle(0, GCS, &request_list());
    match &out[..] {
        [Outgoing {
            target: GCS,
            msg: MavMessage::MISSION_COUNT(m),
        }] => {
            assert_eq!(m.count, 4);
            assert_eq!(m.opaque_id, mission.opaque_id());
            assert_eq!((m.target_system, m.target_component), GCS);
        }
        other => panic!("expected MISSION_COUNT, got {other:?}"),
    }
    for seq in [0, 1, 2, 3, 2, 0, 3, 3] {
        match &server.handle(10, GCS, &request_int(seq))[..] {
            [Outgoing {
                target: GCS,
                msg: MavMessage::MISSION_ITEM_INT(m),
            }] => {
                let expected = MissionItem {
                    current: seq == 1,
                    ..mission.items[usize::from(seq)].clone()
                };
                assert_eq!(MissionItem::from(m), expected);
                assert_eq!((m.target_system, m.target_component), GCS);
            }
            other => panic!("expected MISSION_ITEM_INT, got {other:?}"),
        }
    }
    assert!(server.handle(20, GCS, &gcs_ack()).is_empty());
}

#[test]
fn request_beyond_the_mission_is_an_invalid_sequence() {
    let mut server = server_with(plan(1, 0));
    let out = server.handle(0, GCS, &request_int(2));
    assert_eq!(
        result_of(&out),
        Some(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE)
    );
}

#[test]
fn deprecated_mission_request_is_answered_with_a_float_mission_item_and_a_hint_once() {
    let mut server = server_with(plan(2, 0));
    // mission_type's default is MISSION.
    let request = |seq| {
        let (target_system, target_component) = OWN;
        let data = MISSION_REQUEST_DATA {
            seq,
            target_system,
            target_component,
            ..Default::default()
        };
        MavMessage::MISSION_REQUEST(data)
    };
    let out = server.handle(0, GCS, &request(1));
    let want = &server.mission().items[1];
    let Some(MavMessage::MISSION_ITEM(m)) = out.first().map(|o| &o.msg) else {
        panic!("expected MISSION_ITEM, got {out:?}");
    };
    assert_eq!(
        (m.seq, m.target_system, m.target_component),
        (1, GCS.0, GCS.1)
    );
    // Degrees in the float item, back to the same degE7 within f32's precision.
    assert!(
        (f64::from(m.x) * 1e7 - f64::from(want.x)).abs() < 10.0,
        "{}",
        m.x
    );
    assert!(
        (f64::from(m.y) * 1e7 - f64::from(want.y)).abs() < 100.0,
        "{}",
        m.y
    );
    assert_eq!(MissionItem::from(m).command, want.command);
    let hints = |out: &[Outgoing]| {
        out.iter()
            .filter(|o| matches!(&o.msg, MavMessage::STATUSTEXT(t) if t.text.to_str().is_ok_and(|x| x.contains("MISSION_REQUEST_INT"))))
            .count()
    };
    assert_eq!(hints(&out), 1);
    let again = server.handle(0, GCS, &request(2));
    assert!(
        matches!(&again[..], [Outgoing { msg: MavMessage::MISSION_ITEM(m), .. }] if m.seq == 2)
    );
    // The INT request still gets the INT item.
    let int = server.handle(0, GCS, &request_int(1));
    assert!(
        matches!(&int[..], [Outgoing { msg: MavMessage::MISSION_ITEM_INT(m), .. }] if m.seq == 1)
    );
}

#[test]
fn deprecated_mission_item_in_degrees_is_accepted() {
    let mut server = MissionServer::new(OWN);
    server.handle(0, GCS, &count(2));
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
            ..Default::default()
        });
        server.handle(0, GCS, &msg);
    }
    let item = &server.mission().items[1];
    // f32 degrees carry about 7 digits: a few decimetres.
    assert!((item.x - 356_003_000).abs() < 10, "x = {}", item.x);
    assert!((item.y - 1_397_000_000).abs() < 100, "y = {}", item.y);
    let nan = MissionItem::from(&MISSION_ITEM_DATA {
        x: f32::NAN,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        ..Default::default()
    });
    assert_eq!(
        nan.validate(),
        Err(MavMissionResult::MAV_MISSION_INVALID_PARAM5_X)
    );
}

#[test]
fn fence_and_rally_are_empty_plans_that_only_an_empty_upload_changes() {
    use MavMissionResult::*;
    let mut server = server_with(plan(1, 0));
    for kind in [
        MavMissionType::MAV_MISSION_TYPE_FENCE,
        MavMissionType::MAV_MISSION_TYPE_RALLY,
    ] {
        let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: OWN.0,
            target_component: OWN.1,
            mission_type: kind,
        });
        let out = server.handle(0, GCS, &list);
        assert!(
            matches!(&out[..], [Outgoing { msg: MavMessage::MISSION_COUNT(c), target }]
                if c.count == 0 && c.mission_type == kind && *target == GCS),
            "{out:?}"
        );
        let count_of = |count| {
            MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count,
                target_system: OWN.0,
                target_component: OWN.1,
                mission_type: kind,
                opaque_id: 0,
            })
        };
        for (count, want) in [(0, MAV_MISSION_ACCEPTED), (3, MAV_MISSION_UNSUPPORTED)] {
            let ack = ack_in(&server.handle(0, GCS, &count_of(count))).expect("ack");
            assert_eq!(
                (ack.mavtype, ack.mission_type),
                (want, kind),
                "count {count}"
            );
        }
        let clear = MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: OWN.0,
            target_component: OWN.1,
            mission_type: kind,
        });
        let ack = ack_in(&server.handle(0, GCS, &clear)).expect("ack");
        assert_eq!(
            (ack.mavtype, ack.mission_type),
            (MAV_MISSION_ACCEPTED, kind)
        );
    }
    // None of it touched the flight plan.
    assert_eq!(server.mission(), &plan(1, 0));
    assert!(!server.is_uploading());
    let all = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: OWN.0,
        target_component: OWN.1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_ALL,
    });
    assert_eq!(
        result_of(&server.handle(0, GCS, &all)),
        Some(MAV_MISSION_UNSUPPORTED)
    );
}

#[test]
fn plans_with_do_commands_jumps_and_timed_holds_are_accepted() {
    let mut mission = plan(3, 0);
    let extra = [
        (
            MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            MavFrame::MAV_FRAME_MISSION,
            1.0,
            2.0,
        ),
        (
            MavCmd::MAV_CMD_NAV_LOITER_TIME,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            30.0,
            0.0,
        ),
        (
            MavCmd::MAV_CMD_NAV_DELAY,
            MavFrame::MAV_FRAME_MISSION,
            10.0,
            -1.0,
        ),
        (
            MavCmd::MAV_CMD_DO_JUMP,
            MavFrame::MAV_FRAME_MISSION,
            1.0,
            2.0,
        ),
        (
            MavCmd::MAV_CMD_CONDITION_DELAY,
            MavFrame::MAV_FRAME_LOCAL_NED,
            5.0,
            0.0,
        ),
    ];
    for (command, frame, param1, param2) in extra {
        let seq = mission.items.len() as u16;
        let mut it = MissionItem::waypoint(seq, 356_010_000, 1_397_000_000);
        (it.command, it.frame, it.param1, it.param2) = (command, frame, param1, param2);
        if !crate::protocol::mission_commands::has_location(command) {
            (it.x, it.y) = (0, 0);
        }
        mission.items.push(it);
    }
    let mut server = MissionServer::new(OWN);
    let out = upload(&mut server, 0, &mission);
    assert_eq!(
        result_of(&out),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    assert_eq!(server.mission(), &mission);
    // A delay or jump needs its numbers.
    let mut jump = mission.items[7].clone();
    jump.param1 = f32::NAN;
    assert_eq!(
        jump.validate(),
        Err(MavMissionResult::MAV_MISSION_INVALID_PARAM1)
    );
    jump.param1 = 1.0;
    jump.param2 = f32::NAN;
    assert_eq!(
        jump.validate(),
        Err(MavMissionResult::MAV_MISSION_INVALID_PARAM2)
    );
    // A located item in a local frame is still refused.
    let mut loiter = mission.items[5].clone();
    loiter.frame = MavFrame::MAV_FRAME_LOCAL_NED;
    assert_eq!(
        loiter.validate(),
        Err(MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME)
    );
}

fn guided_item(current: u8, command: MavCmd) -> MavMessage {
    let mut data = MissionItem::waypoint(0, 356_010_000, 1_397_000_000).to_mavlink(OWN);
    data.current = current;
    data.command = command;
    MavMessage::MISSION_ITEM_INT(data)
}

#[test]
fn a_go_to_here_item_is_handed_to_the_vehicle_and_not_stored() {
    let mut server = server_with(plan(2, 0));
    let out = server.handle(0, GCS, &guided_item(2, MavCmd::MAV_CMD_NAV_WAYPOINT));
    assert!(out.is_empty(), "the vehicle answers: {out:?}");
    assert_eq!(
        server.take_events(),
        vec![MissionEvent::GoTo {
            partner: GCS,
            lat_e7: 356_010_000,
            lon_e7: 1_397_000_000
        }]
    );
    assert_eq!(server.mission(), &plan(2, 0));
    assert!(!server.is_uploading());
    let ack = |taken| match MissionServer::guided_ack(GCS, taken).msg {
        MavMessage::MISSION_ACK(a) => a.mavtype,
        other => panic!("{other:?}"),
    };
    assert_eq!(ack(true), MavMissionResult::MAV_MISSION_ACCEPTED);
    assert_eq!(ack(false), MavMissionResult::MAV_MISSION_ERROR);
    // An item ArduPilot would refuse gets that refusal; an altitude change is accepted.
    let bad = server.handle(0, GCS, &guided_item(2, MavCmd::MAV_CMD_NAV_TAKEOFF_LOCAL));
    assert_eq!(
        result_of(&bad),
        Some(MavMissionResult::MAV_MISSION_UNSUPPORTED)
    );
    let alt = server.handle(0, GCS, &guided_item(3, MavCmd::MAV_CMD_NAV_WAYPOINT));
    assert_eq!(
        result_of(&alt),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    assert!(server.take_events().is_empty());
}

#[test]
fn busy_with_one_partner_denies_another_and_same_partner_restarts() {
    let mut server = MissionServer::new(OWN);
    let mission = plan(2, 0);
    server.handle(0, GCS, &count(5));
    server.handle(0, GCS, &item(&mission.items[0]));
    let out = server.handle(0, OTHER, &count(2));
    assert_eq!(out[0].target, OTHER);
    assert_eq!(result_of(&out), Some(MavMissionResult::MAV_MISSION_DENIED));
    let out = server.handle(0, OTHER, &item(&mission.items[1]));
    assert_eq!(result_of(&out), Some(MavMissionResult::MAV_MISSION_DENIED));
    // A new COUNT from the uploader starts over, with the new count.
    let out = upload(&mut server, 0, &mission);
    assert_eq!(
        result_of(&out),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    assert_eq!(server.mission(), &mission);
}

#[test]
fn a_download_does_not_block_another_partners_upload() {
    // ArduPilot keeps no state for a download (MissionItemProtocol answers each request
    // as it comes): a companion reading the mission must not lock a ground station out.
    let mut server = server_with(plan(2, 0));
    server.handle(0, GCS, &request_list());
    server.handle(10, GCS, &request_int(0));
    assert_eq!(requested(&server.handle(20, OTHER, &count(2))), [0]);
}

#[test]
fn download_during_an_upload_is_denied() {
    let mut server = server_with(plan(1, 0));
    server.handle(0, GCS, &count(3));
    let out = server.handle(0, OTHER, &request_list());
    assert_eq!(result_of(&out), Some(MavMissionResult::MAV_MISSION_DENIED));
    let out = server.handle(0, OTHER, &request_int(0));
    assert_eq!(result_of(&out), Some(MavMissionResult::MAV_MISSION_DENIED));
}

#[test]
fn ack_from_the_uploader_cancels_its_upload() {
    let mut server = server_with(plan(1, 0));
    server.handle(0, GCS, &count(3));
    assert!(server.handle(0, GCS, &gcs_ack()).is_empty());
    assert!(!server.is_uploading());
    assert!(server.poll(10_000).is_empty());
    assert_eq!(server.mission(), &plan(1, 0));
}

#[test]
fn repeated_final_item_gets_the_ack_again() {
    let mut server = MissionServer::new(OWN);
    let mission = plan(1, 0);
    let first = upload(&mut server, 0, &mission);
    let again = server.handle(100, GCS, &item(&mission.items[1]));
    assert_eq!(again, first);
    assert!(server
        .handle(100, OTHER, &item(&mission.items[1]))
        .is_empty());
}

#[test]
fn opaque_id_follows_the_plan() {
    let a = plan(2, 0);
    let b = plan(2, 10);
    assert_ne!(a.opaque_id(), b.opaque_id());
    assert_eq!(a.opaque_id(), a.clone().opaque_id());
    let mut server = MissionServer::new(OWN);
    let empty_id = server.opaque_id();
    assert_ne!(empty_id, 0);
    upload(&mut server, 0, &a);
    let id_a = server.opaque_id();
    assert_ne!(id_a, empty_id);
    upload(&mut server, 0, &b);
    assert_ne!(server.opaque_id(), id_a);
    match &server.mission_current().msg {
        MavMessage::MISSION_CURRENT(m) => assert_eq!(m.mission_id, b.opaque_id()),
        other => panic!("expected MISSION_CURRENT, got {other:?}"),
    }
}

#[test]
fn messages_for_another_vehicle_are_ignored() {
    let mut server = server_with(plan(1, 0));
    let msg = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: 7,
        target_component: 1,
        mission_type: MISSION,
    });
    assert!(server.handle(0, GCS, &msg).is_empty());
}

fn current(out: &Outgoing) -> MISSION_CURRENT_DATA {
    match &out.msg {
        MavMessage::MISSION_CURRENT(m) => m.clone(),
        other => panic!("expected MISSION_CURRENT, got {other:?}"),
    }
}

#[test]
fn mission_current_counts_items_without_home() {
    let mut server = server_with(plan(3, 0));
    server.set_status(
        MissionState::MISSION_STATE_ACTIVE,
        MissionMode::InMissionMode,
    );
    let m = current(&server.mission_current());
    assert_eq!((m.seq, m.total), (1, 3));
    assert_eq!(m.mission_state, MissionState::MISSION_STATE_ACTIVE);
    assert_eq!(m.mission_mode, 1);
    let m = current(&MissionServer::new(OWN).mission_current());
    assert_eq!((m.seq, m.total), (0, u16::MAX));
    assert_eq!(m.mission_state, MissionState::MISSION_STATE_NO_MISSION);
    let reached = MissionServer::item_reached(2);
    assert_eq!(reached.target, crate::protocol::BROADCAST);
}

#[test]
fn set_current_broadcasts_mission_current_or_a_warning() {
    let mut server = server_with(plan(3, 0));
    let set = |seq| {
        MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
            seq,
            target_system: OWN.0,
            target_component: OWN.1,
        })
    };
    let out = server.handle(0, GCS, &set(2));
    assert_eq!(current(&out[0]).seq, 2);
    assert_eq!(out[0].target, crate::protocol::BROADCAST);
    assert_eq!(
        server.take_events(),
        [MissionEvent::CurrentSet {
            seq: 2,
            reset: false
        }]
    );
    let out = server.handle(0, GCS, &set(0));
    assert_eq!(current(&out[0]).seq, 1);
    assert_eq!(
        server.take_events(),
        [MissionEvent::CurrentSet {
            seq: 1,
            reset: true
        }]
    );
    let out = server.handle(0, GCS, &set(4));
    assert!(matches!(
        &out[..],
        [Outgoing {
            msg: MavMessage::STATUSTEXT(_),
            ..
        }]
    ));
    assert_eq!(server.current_seq(), 1);
    assert!(server.take_events().is_empty());

    assert_eq!(current(&server.set_current(3).expect("in range")).seq, 3);
    assert_eq!(server.set_current(4), Err(SeqOutOfRange { seq: 4, len: 4 }));
}

#[test]
fn do_set_mission_current_follows_the_command_spec() {
    let mut server = server_with(plan(3, 0));
    assert_eq!(
        current(&server.do_set_mission_current(3.0, 0.0).expect("ok")).seq,
        3
    );
    let out = server.do_set_mission_current(-1.0, 1.0).expect("ok");
    assert_eq!(current(&out).seq, 3);
    assert_eq!(
        server.take_events(),
        [
            MissionEvent::CurrentSet {
                seq: 3,
                reset: false
            },
            MissionEvent::CurrentSet {
                seq: 3,
                reset: true
            },
        ]
    );
    assert_eq!(
        server.do_set_mission_current(9.0, 0.0),
        Err(MavResult::MAV_RESULT_FAILED)
    );
    assert_eq!(
        server.do_set_mission_current(1.5, 0.0),
        Err(MavResult::MAV_RESULT_DENIED)
    );
    assert_eq!(
        server.do_set_mission_current(1.0, 2.0),
        Err(MavResult::MAV_RESULT_DENIED)
    );
    let mut empty = MissionServer::new(OWN);
    assert_eq!(
        empty.do_set_mission_current(-1.0, 0.0),
        Err(MavResult::MAV_RESULT_FAILED)
    );
}

#[test]
fn new_mission_keeps_the_current_item_when_it_still_exists() {
    let mut server = server_with(plan(3, 0));
    server.set_current(3).expect("in range");
    upload(&mut server, 0, &plan(4, 7));
    assert_eq!(server.current_seq(), 3);
    upload(&mut server, 0, &plan(2, 7));
    assert_eq!(server.current_seq(), 1);
}

#[test]
fn set_mission_refuses_an_invalid_plan() {
    let mut server = server_with(plan(1, 0));
    let mut bad = plan(2, 0);
    bad.items[2].seq = 5;
    let err = server.set_mission(bad).expect_err("bad seq");
    assert_eq!(err.result, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE);
    assert_eq!(server.mission(), &plan(1, 0));
}

#[test]
fn wpl_round_trip_is_exact() {
    let mut mission = plan(2, -123);
    mission.items[0].current = true;
    mission.items[1].param2 = 7.5;
    mission.items[1].param4 = f32::NAN;
    mission.items[1].z = 0.1;
    mission.items[2].x = -1;
    mission.items[2].y = -1_799_999_999;
    mission.items.push(MissionItem {
        seq: 3,
        command: MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
        frame: MavFrame::MAV_FRAME_MISSION,
        x: 0,
        y: 0,
        ..mission.items[1].clone()
    });
    let text = mission.to_wpl();
    assert!(text.starts_with("QGC WPL 110\n0\t1\t3\t16\t"));
    let back = Mission::from_wpl(&text).expect("round trip");
    // NaN != NaN, so compare through the text form.
    assert_eq!(back.to_wpl(), text);
    assert!(back.items[1].param4.is_nan());
    assert_eq!(back.items[2].x, -1);
    assert_eq!(back.opaque_id(), mission.opaque_id());
}

#[test]
fn wpl_reads_what_qgc_writes() {
    let text = "QGC WPL 110\r\n\
        0\t1\t0\t16\t0\t0\t0\t0\t-35.363262\t149.165237\t584.090027\t1\r\n\
        1\t0\t3\t16\t0.00000000\t0.00000000\t0.00000000\t0.00000000\t-35.36129145\t149.16151047\t100.000000\t1\r\n\
        2 0 2 20 0 0 0 0 0 0 0 1\n\n";
    let mission = Mission::from_wpl(text).expect("valid file");
    assert_eq!(mission.len(), 3);
    assert_eq!(mission.items[1].x, -353_612_915);
    assert_eq!(mission.items[1].y, 1_491_615_105);
    assert_eq!(
        mission.items[2].command,
        MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH
    );
}

#[test]
fn wpl_errors_name_line_and_field() {
    let header = "QGC WPL 110\n";
    let home = "0\t1\t0\t16\t0\t0\t0\t0\t35.6\t139.7\t0\t1\n";
    let parse = |body: &str| Mission::from_wpl(&format!("{header}{home}{body}"));
    let field_error = |body: &str| match parse(body) {
        Err(WplError::Field { line, field, .. }) => (line, field),
        other => panic!("expected a field error, got {other:?}"),
    };
    assert_eq!(
        field_error("1\t0\t3\t16\t0\t0\t0\t0\tabc\t139.7\t0\t1\n"),
        (3, "lat")
    );
    assert_eq!(
        field_error("1\t0\t3\t16\t0\t0\t0\t0\t95\t139.7\t0\t1\n"),
        (3, "lat")
    );
    assert_eq!(
        field_error("1\t0\t3\t16\t0\t0\t0\t0\t35\t190\t0\t1\n"),
        (3, "lon")
    );
    assert_eq!(
        field_error("1\t0\t3\t24\t0\t0\t0\t0\t35\t139\t0\t1\n"),
        (3, "command")
    );
    assert_eq!(
        field_error("1\t0\t1\t16\t0\t0\t0\t0\t35\t139\t0\t1\n"),
        (3, "frame")
    );
    assert_eq!(
        field_error("1\t0\t2\t16\t0\t0\t0\t0\t35\t139\t0\t1\n"),
        (3, "frame")
    );
    assert_eq!(
        field_error("1\t0\t3\t16\t0\t-5\t0\t0\t35\t139\t0\t1\n"),
        (3, "param2")
    );
    assert_eq!(
        field_error("1\t2\t3\t16\t0\t0\t0\t0\t35\t139\t0\t1\n"),
        (3, "current")
    );
    assert_eq!(
        field_error("2\t0\t3\t16\t0\t0\t0\t0\t35\t139\t0\t1\n"),
        (3, "seq")
    );
    assert_eq!(
        parse("1\t0\t3\t16\t0\t0\t0\n"),
        Err(WplError::FieldCount { line: 3, found: 7 })
    );
    assert!(matches!(
        Mission::from_wpl("QGC WPL 120\n"),
        Err(WplError::Header(_))
    ));
    assert!(matches!(Mission::from_wpl(""), Err(WplError::Header(_))));
    let err = parse("1\t0\t3\t16\t0\t0\t0\t0\tabc\t139.7\t0\t1\n").expect_err("bad lat");
    assert_eq!(err.to_string(), "line 3, field lat: `abc` is not a number");
}
