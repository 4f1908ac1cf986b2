//! The ground-station session against scripted ground stations: commands, modes, missions,
//! parameters, streams, the companion's pulses and ArduPilot's rules.

use super::*;
use crate::guidance::geo::GeoOrigin;
use crate::model::{Boat, State};
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavFrame, MavMissionResult, MavMissionType, GPS_RAW_INT_DATA, MISSION_COUNT_DATA,
    MISSION_ITEM_INT_DATA, PARAM_SET_DATA, SYS_STATUS_DATA,
};

const GCS: Address = (255, 190);
const OWN: Address = (1, 1);

fn setup() -> (GcsSession, Autopilot, Snapshot) {
    let ap = Autopilot::new(Boat::fujin(), crate::default_params());
    let gcs = GcsSession::new(OWN, crate::default_params(), Mission::default());
    (gcs, ap, Snapshot::default())
}

use crate::protocol::commands::command_long as command;

fn ack_of(fx: &Effects) -> Option<MavResult> {
    fx.out.iter().find_map(|o| match &o.msg {
        MavMessage::COMMAND_ACK(a) => Some(a.result),
        _ => None,
    })
}

fn upload(gcs: &mut GcsSession, ap: &mut Autopilot, snap: &Snapshot, n: u16) -> Effects {
    let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: n,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    });
    gcs.handle(0, GCS, &count, ap, snap);
    let mut last = Effects::default();
    for seq in 0..n {
        let item = MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            seq,
            x: 360_664_000 + i32::from(seq) * 9_000,
            y: 1_203_700_000,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            target_system: 1,
            target_component: 1,
            autocontinue: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..Default::default()
        });
        last = gcs.handle(10 + u64::from(seq), GCS, &item, ap, snap);
    }
    last
}

#[test]
fn every_command_is_acked_and_unknown_ones_are_unsupported() {
    let (mut gcs, mut ap, snap) = setup();
    let fx = gcs.handle(
        0,
        GCS,
        &command(MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION, [0.0; 7]),
        &mut ap,
        &snap,
    );
    assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_UNSUPPORTED));
    assert_eq!(fx.out[0].target, GCS, "the ACK goes to the asker");
    let fx = gcs.handle(
        0,
        GCS,
        &command(MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, [1.0; 7]),
        &mut ap,
        &snap,
    );
    assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert!(fx
        .out
        .iter()
        .any(|o| matches!(o.msg, MavMessage::AUTOPILOT_VERSION(_))));
}

#[test]
fn arming_and_modes_follow_the_autopilot() {
    let (mut gcs, mut ap, snap) = setup();
    let arm = command(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    let fx = gcs.handle(0, GCS, &arm, &mut ap, &snap);
    assert_eq!(
        ack_of(&fx),
        Some(MavResult::MAV_RESULT_DENIED),
        "no fix yet"
    );
    assert!(fx.out.iter().any(|o| matches!(&o.msg, MavMessage::STATUSTEXT(t) if t.text.to_str().unwrap_or("").contains("fix"))));
    ap.set_home(GeoOrigin::from_degrees(36.0664, 120.37));
    assert_eq!(
        ack_of(&gcs.handle(0, GCS, &arm, &mut ap, &snap)),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert!(ap.armed());
    let auto = command(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(
        ack_of(&gcs.handle(0, GCS, &auto, &mut ap, &snap)),
        Some(MavResult::MAV_RESULT_DENIED),
        "no mission"
    );
    let fx = upload(&mut gcs, &mut ap, &snap, 3);
    assert!(fx.mission_changed);
    assert!(fx.out.iter().any(|o| matches!(&o.msg, MavMessage::MISSION_ACK(a) if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED)));
    assert_eq!(
        ack_of(&gcs.handle(0, GCS, &auto, &mut ap, &snap)),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert_eq!(ap.mode(), Mode::Auto);
    let bogus = command(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 99.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(
        ack_of(&gcs.handle(0, GCS, &bogus, &mut ap, &snap)),
        Some(MavResult::MAV_RESULT_DENIED)
    );
    assert_eq!(ap.mode(), Mode::Auto, "a refused mode changes nothing");
}

fn setpoint(type_mask: u16, lat_int: i32, lon_int: i32) -> MavMessage {
    use mavlink::dialects::ardupilotmega::{
        PositionTargetTypemask, SET_POSITION_TARGET_GLOBAL_INT_DATA,
    };
    MavMessage::SET_POSITION_TARGET_GLOBAL_INT(SET_POSITION_TARGET_GLOBAL_INT_DATA {
        type_mask: PositionTargetTypemask::from_bits_retain(type_mask),
        lat_int,
        lon_int,
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_INT,
        ..Default::default()
    })
}

#[test]
fn setpoints_and_reposition_follow_ardupilot_rover() {
    let (mut gcs, mut ap, snap) = setup();
    ap.set_home(GeoOrigin::from_degrees(36.0664, 120.37));
    let position = 0b1101_1111_1000;
    let yaw_only = 0b1001_1111_1111;
    // Outside GUIDED a setpoint is ignored, with no mode change.
    gcs.handle(
        0,
        GCS,
        &setpoint(position, 360_700_000, 1_203_700_000),
        &mut ap,
        &snap,
    );
    assert_eq!((ap.mode(), ap.checkpoint().guided), (Mode::Hold, None));
    // DO_REPOSITION outside GUIDED needs MAV_DO_REPOSITION_FLAGS_CHANGE_MODE; 0,0 is refused.
    let repo = |flags: f32, lat: f32, lon: f32| {
        command(
            MavCmd::MAV_CMD_DO_REPOSITION,
            [-1.0, flags, 0.0, 0.0, lat, lon, 0.0],
        )
    };
    let fx = gcs.handle(0, GCS, &repo(0.0, 36.07, 120.37), &mut ap, &snap);
    assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_DENIED));
    assert_eq!(ap.mode(), Mode::Hold);
    let fx = gcs.handle(0, GCS, &repo(1.0, 0.0, 0.0), &mut ap, &snap);
    assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_DENIED));
    let fx = gcs.handle(0, GCS, &repo(1.0, 36.07, 120.37), &mut ap, &snap);
    assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(ap.mode(), Mode::Guided);
    let target = ap.checkpoint().guided.expect("a GUIDED target");
    assert!((target.north - 400.3).abs() < 1.0, "{target:?}");
    // In GUIDED: a yaw-only setpoint with lat/lon 0 leaves the target; a position one moves it.
    let fx = gcs.handle(0, GCS, &setpoint(yaw_only, 0, 0), &mut ap, &snap);
    assert!(fx.out.is_empty(), "no ACK, no text: {:?}", fx.out);
    assert_eq!(ap.checkpoint().guided, Some(target));
    gcs.handle(
        0,
        GCS,
        &setpoint(position, 360_664_000, 1_203_700_000),
        &mut ap,
        &snap,
    );
    let moved = ap.checkpoint().guided.expect("a GUIDED target");
    assert!(moved.north.hypot(moved.east) < 1.0, "{moved:?}");
    // Acceleration not ignored: ArduPilot's text, target unchanged.
    let fx = gcs.handle(
        0,
        GCS,
        &setpoint(0b1100_0011_1000, 360_700_000, 1_203_700_000),
        &mut ap,
        &snap,
    );
    assert!(fx.out.iter().any(|o| matches!(&o.msg, MavMessage::STATUSTEXT(t) if t.text.to_str().unwrap_or("").contains("ACC_IGNORE"))));
    assert_eq!(ap.checkpoint().guided, Some(moved));
}

#[test]
fn set_mode_without_the_custom_mode_flag_is_denied() {
    let (mut gcs, mut ap, snap) = setup();
    for base in [0.0, 128.0, 64.0 + 16.0] {
        let fx = gcs.handle(
            0,
            GCS,
            &command(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [base, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            &mut ap,
            &snap,
        );
        assert_eq!(
            ack_of(&fx),
            Some(MavResult::MAV_RESULT_DENIED),
            "base {base}"
        );
        assert_eq!(ap.mode(), Mode::Hold, "LOITER (5) not entered");
    }
    let legacy = |base: u8| {
        MavMessage::SET_MODE(mavlink::dialects::ardupilotmega::SET_MODE_DATA {
            custom_mode: 0,
            target_system: 1,
            base_mode: mavlink::dialects::ardupilotmega::MavModeFlag::from_bits_retain(base),
        })
    };
    let fx = gcs.handle(0, GCS, &legacy(0), &mut ap, &snap);
    assert!(ack_of(&fx).is_none() && ap.mode() == Mode::Hold);
    let fx = gcs.handle(0, GCS, &legacy(1), &mut ap, &snap);
    assert!(ack_of(&fx).is_none(), "ArduPilot acks no SET_MODE");
    assert_eq!(ap.mode(), Mode::Manual);
}

#[test]
fn do_set_mission_current_goes_through_the_mission_server() {
    let (mut gcs, mut ap, snap) = setup();
    upload(&mut gcs, &mut ap, &snap, 4);
    let set = |seq: f32, reset: f32| {
        command(
            MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
            [seq, reset, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    };
    let current = |fx: &Effects| {
        fx.out.iter().find_map(|o| match &o.msg {
            MavMessage::MISSION_CURRENT(c) => Some(c.seq),
            _ => None,
        })
    };
    let fx = gcs.handle(0, GCS, &set(2.0, 0.0), &mut ap, &snap);
    assert_eq!(
        (ack_of(&fx), current(&fx)),
        (Some(MavResult::MAV_RESULT_ACCEPTED), Some(2))
    );
    assert_eq!(ap.current_item(), 2);
    // -1: keep the item (with the reset flag: reset the mission's progress there).
    let fx = gcs.handle(0, GCS, &set(-1.0, 1.0), &mut ap, &snap);
    assert_eq!(
        (ack_of(&fx), current(&fx)),
        (Some(MavResult::MAV_RESULT_ACCEPTED), Some(2))
    );
    assert_eq!(ap.current_item(), 2);
    // Out of range: FAILED, as the server's rule says; a reset flag of 2: DENIED.
    let fx = gcs.handle(0, GCS, &set(9.0, 0.0), &mut ap, &snap);
    assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_FAILED));
    let fx = gcs.handle(0, GCS, &set(1.0, 2.0), &mut ap, &snap);
    assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_DENIED));
    assert_eq!(ap.current_item(), 2);
}

#[test]
fn parameter_changes_reach_the_controller_and_are_flagged_for_saving() {
    let (mut gcs, mut ap, snap) = setup();
    let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: 3.0,
        target_system: 1,
        target_component: 1,
        param_id: crate::protocol::params::param_id("CTRL_TYPE"),
        param_type: mavlink::dialects::ardupilotmega::MavParamType::MAV_PARAM_TYPE_INT32,
    });
    let fx = gcs.handle(0, GCS, &set, &mut ap, &snap);
    assert!(fx.params_changed);
    assert_eq!(
        ap.controller_kind(),
        crate::control::ControllerKind::ArduPilot
    );
}

#[test]
fn streams_go_at_their_interval_on_the_vehicle_clock() {
    let (mut gcs, mut ap, mut snap) = setup();
    snap.state = Some(State {
        surge: 2.0,
        ..Default::default()
    });
    let interval = command(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [30.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(
        ack_of(&gcs.handle(0, GCS, &interval, &mut ap, &snap)),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let mut attitudes = 0;
    // (0, 5 s]: the first goes out one interval after it was set, as ArduPilot's.
    for ms in (50..=5000).step_by(50) {
        snap.time_ms = ms;
        attitudes += gcs
            .telemetry(&snap, &ap, &[])
            .iter()
            .filter(|o| matches!(o.msg, MavMessage::ATTITUDE(_)))
            .count();
    }
    assert_eq!(attitudes, 50, "10 Hz for 5 s of vehicle time");
}

#[test]
fn a_sailing_text_repeated_within_ten_seconds_goes_out_once() {
    use crate::guidance::{SailEvent, Tack};
    let (mut gcs, ap, mut snap) = setup();
    let beat = Event::Sail(SailEvent::StartedBeat {
        tack: Tack::Starboard,
        upwind: true,
    });
    let mut sent = Vec::new();
    for ms in [0, 4_000, 8_000, 12_000, 16_000] {
        snap.time_ms = ms;
        let texts = gcs
            .telemetry(&snap, &ap, std::slice::from_ref(&beat))
            .iter()
            .filter(|o| matches!(&o.msg, MavMessage::STATUSTEXT(t) if t.text.to_str().is_ok_and(|x| x.starts_with("Beating"))))
            .count();
        sent.push(texts);
    }
    assert_eq!(sent, vec![1, 0, 0, 1, 0]);
}

#[test]
fn a_go_to_here_item_is_obeyed_in_guided_only() {
    let (mut gcs, mut ap, snap) = setup();
    ap.set_home(GeoOrigin::from_degrees(36.0664, 120.37));
    let go_to = |lat: i32| {
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            x: lat,
            y: 1_203_700_000,
            current: 2,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    };
    let result = |fx: &Effects| {
        fx.out.iter().find_map(|o| match &o.msg {
            MavMessage::MISSION_ACK(a) => Some(a.mavtype),
            _ => None,
        })
    };
    // In HOLD: MAV_MISSION_ERROR and nothing changes, as ArduPilot Rover.
    let fx = gcs.handle(0, GCS, &go_to(360_674_000), &mut ap, &snap);
    assert_eq!(result(&fx), Some(MavMissionResult::MAV_MISSION_ERROR));
    assert_eq!((ap.mode(), ap.checkpoint().guided), (Mode::Hold, None));
    ap.set_mode(Mode::Guided).expect("guided");
    let fx = gcs.handle(0, GCS, &go_to(360_674_000), &mut ap, &snap);
    assert_eq!(result(&fx), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
    let target = ap.checkpoint().guided.expect("a target");
    assert!((target.north - 111.2).abs() < 0.5, "{target:?}");
    assert!(gcs.missions.mission().is_empty(), "not stored as a mission");
}

#[test]
fn reached_items_become_mission_item_reached_and_mission_current() {
    let (mut gcs, mut ap, snap) = setup();
    upload(&mut gcs, &mut ap, &snap, 3);
    let out = gcs.telemetry(&snap, &ap, &[Event::ItemReached(1), Event::CurrentItem(2)]);
    assert!(out
        .iter()
        .any(|o| matches!(&o.msg, MavMessage::MISSION_ITEM_REACHED(r) if r.seq == 1)));
    assert!(out
        .iter()
        .any(|o| matches!(&o.msg, MavMessage::MISSION_CURRENT(c) if c.seq == 2)));
}

/// A session with the emulated flight controller's parameters (SERVOn_FUNCTION, SYSID_MYGCS).
fn fc_setup() -> (GcsSession, Autopilot, Snapshot) {
    let ap = Autopilot::new(Boat::fujin(), crate::default_params());
    let gcs = GcsSession::new(OWN, crate::flight_controller_params(), Mission::default());
    (gcs, ap, Snapshot::default())
}

const COMPANION: Address = (1, 191);

#[test]
fn the_companions_pulses_are_taken_only_armed_in_auto() {
    let (mut gcs, mut ap, mut snap) = fc_setup();
    let user_1 = command(
        MavCmd::MAV_CMD_USER_1,
        [1600.0, 1800.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    let fx = gcs.handle(0, COMPANION, &user_1, &mut ap, &snap);
    assert_eq!(
        ack_of(&fx),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    assert_eq!(fx.out[0].target, COMPANION, "the ACK goes to the companion");
    at_sea(&mut snap);
    upload(&mut gcs, &mut ap, &snap, 3);
    ap.arm(true, true).expect("armed");
    ap.set_mode(Mode::Auto).expect("auto");
    let fx = gcs.handle(0, COMPANION, &user_1, &mut ap, &snap);
    assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_ACCEPTED));
    let texts: Vec<_> = fx
        .out
        .iter()
        .filter(|o| matches!(o.msg, MavMessage::STATUSTEXT(_)))
        .collect();
    assert_eq!(texts.len(), 1, "'sailmpc: companion steering' once");
    let (p, _) = gcs.servos.pulses(snap.time_ms * 1000);
    assert_eq!((p.rudder, p.sail), (Some(1600), Some(1800)));
}

#[test]
fn do_set_servo_on_an_assigned_output_is_refused_with_ardupilots_text() {
    let (mut gcs, mut ap, snap) = fc_setup();
    for (channel, want) in [
        (1.0, MavResult::MAV_RESULT_FAILED),
        (4.0, MavResult::MAV_RESULT_FAILED),
        (2.0, MavResult::MAV_RESULT_ACCEPTED),
    ] {
        let msg = command(
            MavCmd::MAV_CMD_DO_SET_SERVO,
            [channel, 1500.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        let fx = gcs.handle(0, GCS, &msg, &mut ap, &snap);
        assert_eq!(ack_of(&fx), Some(want), "SERVO{channel}");
        let text = fx.out.iter().find_map(|o| match &o.msg {
            MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap_or("").to_string()),
            _ => None,
        });
        let expect = (want == MavResult::MAV_RESULT_FAILED)
            .then(|| format!("ServoRelayEvent: Channel {channel} is already in use"));
        assert_eq!(text, expect);
    }
    let named = command(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [251.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(
        ack_of(&gcs.handle(0, GCS, &named, &mut ap, &snap)),
        Some(MavResult::MAV_RESULT_DENIED)
    );
}

#[test]
fn rc_override_is_taken_from_the_ground_station_alone() {
    let (mut gcs, mut ap, snap) = fc_setup();
    let rc = |chan1_raw, chan4_raw| {
        MavMessage::RC_CHANNELS_OVERRIDE(
            mavlink::dialects::ardupilotmega::RC_CHANNELS_OVERRIDE_DATA {
                chan1_raw,
                chan4_raw,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            },
        )
    };
    gcs.handle(0, COMPANION, &rc(1900, 1100), &mut ap, &snap);
    assert_eq!(
        gcs.rc_override,
        RcOverride::default(),
        "from system 1: dropped"
    );
    gcs.handle(0, GCS, &rc(1900, u16::MAX), &mut ap, &snap);
    assert_eq!(
        gcs.rc_override,
        RcOverride {
            rudder: Some(1900),
            sail: None
        }
    );
    gcs.handle(0, GCS, &rc(0, 1200), &mut ap, &snap);
    assert_eq!(
        gcs.rc_override,
        RcOverride {
            rudder: None,
            sail: Some(1200)
        }
    );
}

#[test]
fn each_link_has_its_own_stream_rates() {
    let (mut gcs, mut ap, mut snap) = fc_setup();
    at_sea(&mut snap);
    let interval = command(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [30.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    gcs.handle(0, COMPANION, &interval, &mut ap, &snap);
    let off = command(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [30.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    gcs.handle(0, GCS, &off, &mut ap, &snap);
    let (mut to_gcs, mut to_companion) = (0, 0);
    // (0, 1 s]: the first goes out one interval after it was set, as ArduPilot's.
    for t in (50..=1000).step_by(50) {
        snap.time_ms = t;
        to_gcs += count(&gcs.streams(Link::Gcs, &snap, &ap), 30);
        to_companion += count(&gcs.streams(Link::Companion, &snap, &ap), 30);
    }
    assert_eq!((to_gcs, to_companion), (0, 10), "ATTITUDE in 1 s");
}

fn count(out: &[Outgoing], id: u32) -> usize {
    use mavlink::Message;
    out.iter().filter(|o| o.msg.message_id() == id).count()
}

/// Telemetry from 0 to `ms` (exclusive) of vehicle time in 50 ms steps: messages of `id`.
/// Messages `id` sent over the next `ms` of vehicle time, (now, now + ms] in 50 ms ticks: a
/// stream's first message goes out one interval after it is set (ArduPilot's phase).
fn sent(gcs: &mut GcsSession, ap: &Autopilot, snap: &mut Snapshot, ms: u64, id: u32) -> usize {
    let start = snap.time_ms;
    let mut n = 0;
    for t in (start + 50..=start + ms).step_by(50) {
        snap.time_ms = t;
        n += count(&gcs.telemetry(snap, ap, &[]), id);
    }
    snap.time_ms = start + ms;
    n
}

fn interval(id: f32, us: f32) -> MavMessage {
    command(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [id, us, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

fn at_sea(snap: &mut Snapshot) {
    snap.state = Some(State {
        surge: 2.0,
        ..Default::default()
    });
    snap.lat_lon = Some((36.0664_f64.to_radians(), 120.37_f64.to_radians()));
}

#[test]
fn gps_raw_int_streams_with_the_receivers_fix_and_follows_its_interval() {
    use mavlink::dialects::ardupilotmega::GpsFixType;
    let (mut gcs, mut ap, mut snap) = setup();
    at_sea(&mut snap);
    snap.gps = Some(crate::vehicle_link::view::GpsReceiver {
        fix_type: 3,
        satellites: 12,
        eph: 100,
        epv: 150,
    });
    assert_eq!(
        sent(&mut gcs, &ap, &mut snap, 5000, 24),
        5,
        "1 Hz by default"
    );
    snap.time_ms = 0;
    let out = gcs.telemetry(&snap, &ap, &[]);
    let fx = gcs.handle(0, GCS, &interval(24.0, 200_000.0), &mut ap, &snap);
    assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(
        sent(&mut gcs, &ap, &mut snap, 2000, 24),
        10,
        "5 Hz once asked"
    );
    // The window above ended on one (its first was an interval after the request): the next.
    snap.time_ms += 200;
    let next = gcs.telemetry(&snap, &ap, &[]);
    let gps = out
        .iter()
        .chain(next.iter())
        .find_map(|o| match &o.msg {
            MavMessage::GPS_RAW_INT(g) => Some(g.clone()),
            _ => None,
        })
        .expect("a GPS_RAW_INT");
    assert_eq!(gps.fix_type, GpsFixType::GPS_FIX_TYPE_3D_FIX);
    assert_eq!((gps.satellites_visible, gps.eph, gps.epv), (12, 100, 150));
    assert_eq!((gps.lat, gps.lon), (360_664_000, 1_203_700_000));
    assert_eq!((gps.vel, gps.cog), (200, 0), "2 m/s heading north");
    // No receiver report yet: a position is a 3D fix, the rest unknown.
    snap.gps = None;
    let MavMessage::GPS_RAW_INT(g) = telemetry::stream(GPS_RAW_INT_DATA::ID, &snap, &ap).remove(0)
    else {
        panic!("not GPS_RAW_INT")
    };
    assert_eq!(g.fix_type, GpsFixType::GPS_FIX_TYPE_3D_FIX);
    assert_eq!((g.satellites_visible, g.eph), (u8::MAX, u16::MAX));
    snap.lat_lon = None;
    let MavMessage::GPS_RAW_INT(g) = telemetry::stream(GPS_RAW_INT_DATA::ID, &snap, &ap).remove(0)
    else {
        panic!("not GPS_RAW_INT")
    };
    assert_eq!(
        (g.fix_type, g.lat, g.lon),
        (GpsFixType::GPS_FIX_TYPE_NO_FIX, 0, 0)
    );
}

#[test]
fn sys_status_says_what_the_boat_has_and_mavsdks_checks_pass_at_sea() {
    use mavlink::dialects::ardupilotmega::MavSysStatusSensor as S;
    let (_, mut ap, mut snap) = setup();
    let status =
        |snap: &Snapshot, ap: &Autopilot| match telemetry::stream(SYS_STATUS_DATA::ID, snap, ap)
            .remove(0)
        {
            MavMessage::SYS_STATUS(s) => s,
            _ => panic!("not SYS_STATUS"),
        };
    // What MAVSDK's health_all_ok and is_armable read.
    let needed = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | S::MAV_SYS_STATUS_SENSOR_3D_MAG
        | S::MAV_SYS_STATUS_SENSOR_GPS
        | S::MAV_SYS_STATUS_PREARM_CHECK;
    let s = status(&snap, &ap);
    assert!(s
        .onboard_control_sensors_present
        .contains(needed | S::MAV_SYS_STATUS_AHRS));
    assert_eq!(
        s.onboard_control_sensors_enabled,
        s.onboard_control_sensors_present
    );
    assert!(s.onboard_control_sensors_health.is_empty(), "nothing yet");
    assert!(!s
        .onboard_control_sensors_present
        .intersects(S::MAV_SYS_STATUS_SENSOR_RC_RECEIVER | S::MAV_SYS_STATUS_SENSOR_BATTERY));
    at_sea(&mut snap);
    let s = status(&snap, &ap);
    assert!(!s
        .onboard_control_sensors_health
        .contains(S::MAV_SYS_STATUS_PREARM_CHECK));
    ap.set_home(GeoOrigin::from_degrees(36.0664, 120.37));
    let s = status(&snap, &ap);
    assert!(s.onboard_control_sensors_health.contains(needed), "{s:?}");
    snap.gps = Some(crate::vehicle_link::view::GpsReceiver {
        fix_type: 1,
        ..Default::default()
    });
    let s = status(&snap, &ap);
    assert!(
        !s.onboard_control_sensors_health
            .contains(S::MAV_SYS_STATUS_SENSOR_GPS),
        "no fix"
    );
}

#[test]
fn home_position_streams_once_asked_for() {
    let (mut gcs, mut ap, mut snap) = setup();
    ap.set_home(GeoOrigin::from_degrees(36.0664, 120.37));
    assert_eq!(
        sent(&mut gcs, &ap, &mut snap, 5000, 242),
        1,
        "once when home is set"
    );
    let fx = gcs.handle(0, GCS, &interval(242.0, 1_000_000.0), &mut ap, &snap);
    assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(sent(&mut gcs, &ap, &mut snap, 5000, 242), 5, "then at 1 Hz");
    let fx = gcs.handle(0, GCS, &interval(242.0, -1.0), &mut ap, &snap);
    assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(sent(&mut gcs, &ap, &mut snap, 5000, 242), 0, "and stops");
}

#[test]
fn request_data_stream_sets_one_groups_rates() {
    use mavlink::dialects::ardupilotmega::{MavDataStream, REQUEST_DATA_STREAM_DATA};
    let (mut gcs, mut ap, mut snap) = setup();
    at_sea(&mut snap);
    let request = |stream, rate| {
        MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
            req_message_rate: rate,
            target_system: 1,
            target_component: 1,
            req_stream_id: stream,
            start_stop: 1,
        })
    };
    gcs.handle(
        0,
        GCS,
        &request(MavDataStream::MAV_DATA_STREAM_EXTRA1, 10),
        &mut ap,
        &snap,
    );
    gcs.handle(
        0,
        GCS,
        &request(MavDataStream::MAV_DATA_STREAM_EXTRA3, 1),
        &mut ap,
        &snap,
    );
    assert_eq!(
        sent(&mut gcs, &ap, &mut snap, 2000, 30),
        20,
        "ATTITUDE at EXTRA1's 10 Hz"
    );
    assert_eq!(
        sent(&mut gcs, &ap, &mut snap, 2000, 33),
        4,
        "GLOBAL_POSITION_INT untouched"
    );
}

#[test]
fn get_message_interval_answers_before_its_ack_per_link() {
    let (mut gcs, mut ap, snap) = fc_setup();
    let get = |id: f32| {
        command(
            MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
            [id, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    };
    gcs.handle(0, COMPANION, &interval(30.0, 100_000.0), &mut ap, &snap);
    let answer = |fx: &Effects| match fx.out.as_slice() {
        [Outgoing {
            msg: MavMessage::MESSAGE_INTERVAL(m),
            ..
        }, Outgoing {
            msg: MavMessage::COMMAND_ACK(a),
            ..
        }] => (m.message_id, m.interval_us, a.result),
        other => panic!("{other:?}"),
    };
    use MavResult::*;
    // Before: the FC had no GET_MESSAGE_INTERVAL (UNSUPPORTED). ArduPilot's SITL sends
    // MESSAGE_INTERVAL, then the ACK; each link its own rate.
    let fx = gcs.handle(0, GCS, &get(30.0), &mut ap, &snap);
    assert_eq!(answer(&fx), (30, 250_000, MAV_RESULT_ACCEPTED));
    let fx = gcs.handle(0, COMPANION, &get(30.0), &mut ap, &snap);
    assert_eq!(answer(&fx), (30, 100_000, MAV_RESULT_ACCEPTED));
    let fx = gcs.handle(0, GCS, &get(242.0), &mut ap, &snap);
    assert_eq!(answer(&fx), (242, -1, MAV_RESULT_ACCEPTED), "not streaming");
    let fx = gcs.handle(0, GCS, &get(251.0), &mut ap, &snap);
    assert_eq!(answer(&fx), (251, 0, MAV_RESULT_FAILED), "no stream");
}

#[test]
fn an_interval_faster_than_the_main_loop_is_denied_with_ardupilots_text() {
    let (mut gcs, mut ap, snap) = fc_setup();
    // Before: accepted and raised to 10 ms. ArduPilot Rover (50 Hz loop): below 25 ms DENIED.
    let fx = gcs.handle(0, GCS, &interval(30.0, 20_000.0), &mut ap, &snap);
    assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_DENIED));
    let text = fx.out.iter().find_map(|o| match &o.msg {
        MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap_or("").to_string()),
        _ => None,
    });
    assert_eq!(
        text.as_deref(),
        Some("Requested rate for message ID 30 too fast. Increas"),
        "ArduPilot's first chunk"
    );
    let fx = gcs.handle(0, GCS, &interval(30.0, 25_000.0), &mut ap, &snap);
    assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_ACCEPTED));
    // A reboot is still not this flight controller's to do.
    let reboot = command(
        MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
        [1.0, 0.0, 0.0, 0.0, 0.0, 20_190_226.0, 0.0],
    );
    let fx = gcs.handle(0, GCS, &reboot, &mut ap, &snap);
    assert_eq!(ack_of(&fx), Some(MavResult::MAV_RESULT_UNSUPPORTED));
}
