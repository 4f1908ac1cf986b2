//! Unit tests of the emulated vehicle: messages in, messages out, no sockets.

// The legacy stream and interval requests are tested because GCSs still send them.
#![allow(deprecated)]

use std::path::Path;

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavDataStream, MavMessage, MavResult, MavType, COMMAND_LONG_DATA,
    PARAM_SET_DATA, RC_CHANNELS_OVERRIDE_DATA, REQUEST_DATA_STREAM_DATA,
};

use super::*;
use crate::protocol::named_value::float_name;
use crate::protocol::params::param_id;
use crate::scenario::run_fixed_input;

const GCS: Address = (255, 190);

fn scenario(heading_deg: f64, surge: f64, wind_from: f64) -> Scenario {
    let text = format!(
        "name = \"t\"\nduration_s = 60.0\n[initial]\nheading_deg = {heading_deg}\n\
         surge_m_s = {surge}\n[wind]\nsegments = [{{ start_s = 0.0, speed = 5.0, from_deg = {wind_from} }}]\n\
         [course]\nheading_deg = 0.0\n[fixed_input]\nsail_deg = 30.0\nrudder_deg = 0.0\n"
    );
    match Scenario::from_toml(&text, Path::new("t.toml")) {
        Ok(s) => s,
        Err(e) => panic!("test scenario: {e}"),
    }
}

fn quiet_vehicle(s: &Scenario) -> Vehicle {
    let mut store = params::store();
    params::silence(&mut store);
    Vehicle::new(s, VehicleConfig::default(), store)
}

fn beam_reach() -> Vehicle {
    // Heading north, wind from the east: a starboard beam reach.
    quiet_vehicle(&scenario(0.0, 2.0, 90.0))
}

/// The beam reach with SERVO1 and SERVO4 given function 0, free for DO_SET_SERVO.
fn free_outputs() -> Vehicle {
    let mut store = params::store();
    params::silence(&mut store);
    for name in [outputs::SERVO_FUNCTIONS[0], outputs::SERVO_FUNCTIONS[3]] {
        store.set(name, 0.0).expect("in range");
    }
    Vehicle::new(&scenario(0.0, 2.0, 90.0), VehicleConfig::default(), store)
}

fn param_set(name: &str, value: f32) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: param_id(name),
        ..Default::default()
    })
}

fn user_1(rudder: f32, sail: f32, hold_ms: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: rudder,
        param2: sail,
        param3: hold_ms,
        command: MavCmd::MAV_CMD_USER_1,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

fn texts(out: &[Outgoing]) -> Vec<String> {
    out.iter()
        .filter_map(|o| match &o.msg {
            MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap_or("").to_string()),
            _ => None,
        })
        .collect()
}

/// The last SERVO_OUTPUT_RAW of a batch: (SERVO1, SERVO4).
fn last_servo(out: &[Outgoing]) -> Option<(u16, u16)> {
    out.iter().rev().find_map(|o| match &o.msg {
        MavMessage::SERVO_OUTPUT_RAW(s) => Some((s.servo1_raw, s.servo4_raw)),
        _ => None,
    })
}

fn command(cmd: MavCmd, p1: f32, p2: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p1,
        param2: p2,
        command: cmd,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

fn ack_of(out: &[Outgoing]) -> (MavCmd, MavResult, Address) {
    match out.first().map(|o| (&o.msg, o.target)) {
        Some((MavMessage::COMMAND_ACK(a), target)) => {
            assert_eq!((a.target_system, a.target_component), GCS);
            (a.command, a.result, target)
        }
        other => panic!("expected a COMMAND_ACK first, got {other:?}"),
    }
}

fn count(out: &[Outgoing], pred: impl Fn(&MavMessage) -> bool) -> usize {
    out.iter().filter(|o| pred(&o.msg)).count()
}

fn attitudes(out: &[Outgoing]) -> Vec<(u32, f32, f32)> {
    out.iter()
        .filter_map(|o| match &o.msg {
            MavMessage::ATTITUDE(a) => Some((a.time_boot_ms, a.roll, a.yaw)),
            _ => None,
        })
        .collect()
}

#[test]
fn heartbeat_is_an_ardupilot_boat_on_component_1() {
    let mut v = beam_reach();
    assert_eq!(v.ids(), (1, 1));
    let out = v.advance(3.0);
    let beats: Vec<_> = out
        .iter()
        .filter_map(|o| match &o.msg {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(beats.len(), 3, "1 Hz");
    assert_eq!(beats[0].mavtype, MavType::MAV_TYPE_SURFACE_BOAT);
    assert_eq!(
        beats[0].autopilot,
        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
    );
    assert_eq!(beats[0].custom_mode, 0, "Rover MANUAL");
    assert!(matches!(v.snapshot()[0].msg, MavMessage::HEARTBEAT(_)));
}

#[test]
fn do_set_servo_is_acked_and_moves_both_servos() {
    let mut v = free_outputs();
    let out = v.handle(GCS, &command(MavCmd::MAV_CMD_DO_SET_SERVO, 1.0, 1750.0));
    assert_eq!(out.len(), 1);
    assert_eq!(
        ack_of(&out),
        (
            MavCmd::MAV_CMD_DO_SET_SERVO,
            MavResult::MAV_RESULT_ACCEPTED,
            GCS
        )
    );
    let out = v.handle(GCS, &command(MavCmd::MAV_CMD_DO_SET_SERVO, 4.0, 1100.0));
    assert_eq!(ack_of(&out).1, MavResult::MAV_RESULT_ACCEPTED);
    v.advance(0.02);
    assert!((v.input().rudder.to_degrees() - 17.5).abs() < 1e-9);
    assert!((v.input().sail.to_degrees() - 9.0).abs() < 1e-9);
    let out = v.advance(0.2);
    let servo = out.iter().find_map(|o| match &o.msg {
        MavMessage::SERVO_OUTPUT_RAW(s) => Some((s.servo1_raw, s.servo4_raw)),
        _ => None,
    });
    assert_eq!(servo, Some((1750, 1100)));
}

#[test]
fn do_set_servo_is_refused_on_outputs_a_function_drives() {
    let mut v = beam_reach();
    let before = v.input();
    use MavResult::*;
    // (channel, result, text): SERVO1 GroundSteering, SERVO3 Throttle and SERVO4 MainSail
    // are in use; SERVO2 and SERVO5..32 are free (and drive nothing); 0 and 33 do not exist.
    for (ch, result, text) in [
        (1.0, MAV_RESULT_FAILED, Some(1)),
        (3.0, MAV_RESULT_FAILED, Some(3)),
        (4.0, MAV_RESULT_FAILED, Some(4)),
        (2.0, MAV_RESULT_ACCEPTED, None),
        (17.0, MAV_RESULT_ACCEPTED, None),
        (0.0, MAV_RESULT_FAILED, None),
        (33.0, MAV_RESULT_FAILED, None),
    ] {
        let out = v.handle(GCS, &command(MavCmd::MAV_CMD_DO_SET_SERVO, ch, 1900.0));
        assert_eq!(ack_of(&out).1, result, "channel {ch}");
        let want: Vec<String> = text
            .map(|n| format!("ServoRelayEvent: Channel {n} is already in use"))
            .into_iter()
            .collect();
        assert_eq!(texts(&out), want, "channel {ch}");
    }
    v.advance(0.1);
    assert_eq!(v.input(), before, "nothing moved");
    // Freed, the rudder output takes DO_SET_SERVO and the servo moves.
    v.handle(GCS, &param_set(outputs::SERVO_FUNCTIONS[0], 0.0));
    let out = v.handle(GCS, &command(MavCmd::MAV_CMD_DO_SET_SERVO, 1.0, 1750.0));
    assert_eq!(ack_of(&out).1, MAV_RESULT_ACCEPTED);
    v.advance(0.1);
    assert!((v.input().rudder.to_degrees() - 17.5).abs() < 1e-9);
}

#[test]
fn do_set_servo_on_a_free_output_clamps_to_the_travel() {
    let mut v = free_outputs();
    for (ch, pwm, result) in [
        (1.0, 2500.0, MavResult::MAV_RESULT_ACCEPTED),
        (4.0, 999.0, MavResult::MAV_RESULT_ACCEPTED),
        (1.0, f32::NAN, MavResult::MAV_RESULT_DENIED),
        (1.0, -5.0, MavResult::MAV_RESULT_DENIED),
    ] {
        let out = v.handle(GCS, &command(MavCmd::MAV_CMD_DO_SET_SERVO, ch, pwm));
        assert_eq!(ack_of(&out).1, result, "channel {ch} pwm {pwm}");
    }
    v.advance(0.1);
    assert!((v.input().rudder.to_degrees() - 35.0).abs() < 1e-9);
    assert!(v.input().sail.abs() < 1e-9);
}

#[test]
fn user_1_holds_the_pulses_then_hands_back_trim_and_eased() {
    let mut v = beam_reach();
    let out = v.handle(GCS, &user_1(1800.0, 1200.0, 0.0));
    assert_eq!(
        ack_of(&out),
        (MavCmd::MAV_CMD_USER_1, MavResult::MAV_RESULT_ACCEPTED, GCS)
    );
    assert_eq!(last_servo(&v.advance(0.3)), Some((1800, 1200)));
    // Renewed every 0.3 s, it holds for as long as the commands come.
    for _ in 0..5 {
        assert_eq!(
            ack_of(&v.handle(GCS, &user_1(1800.0, 1200.0, 0.0))).1,
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(last_servo(&v.advance(0.3)), Some((1800, 1200)));
    }
    // Commands stop: within the 600 ms hold the flight controller has them back.
    assert_eq!(last_servo(&v.advance(0.4)), Some((1500, 2000)));
    assert!(v.input().rudder.abs() < 1e-9);
    assert!(
        (v.input().sail.to_degrees() - 90.0).abs() < 1e-9,
        "fully eased"
    );
}

#[test]
fn user_1_pulse_zero_gives_that_output_back_at_once() {
    let mut v = beam_reach();
    let before = v.input().sail;
    v.handle(GCS, &user_1(1700.0, 0.0, 1000.0));
    v.advance(0.5);
    assert!(v.input().rudder > 0.0);
    assert_eq!(
        v.input().sail,
        before,
        "the sail stays the flight controller's"
    );
    v.handle(GCS, &user_1(1700.0, 1100.0, 1000.0));
    v.handle(GCS, &user_1(1700.0, 0.0, 1000.0));
    v.advance(0.3);
    assert_eq!(
        v.servo_pwm(),
        (1700, 2000),
        "a 0 sail gives the sail back at once (as the script); the rudder's hold goes on"
    );
    v.advance(1.2);
    assert_eq!(v.servo_pwm(), (1500, 2000), "the rudder's hold ran out");
}

#[test]
fn user_1_refuses_bad_pulses_and_missing_functions() {
    let mut v = beam_reach();
    for (r, s, h) in [
        (799.0, 0.0, 0.0),
        (0.0, 2201.0, 0.0),
        (f32::NAN, 1500.0, 0.0),
        (1500.0, 1500.0, f32::INFINITY),
    ] {
        let out = v.handle(GCS, &user_1(r, s, h));
        assert_eq!(ack_of(&out).1, MavResult::MAV_RESULT_DENIED, "{r} {s} {h}");
    }
    v.handle(GCS, &param_set(outputs::SERVO_FUNCTIONS[0], 0.0));
    let out = v.handle(GCS, &user_1(1600.0, 1500.0, 0.0));
    assert_eq!(ack_of(&out).1, MavResult::MAV_RESULT_FAILED);
    assert_eq!(texts(&out), vec!["sailmpc: no SERVOn_FUNCTION 26 (rudder)"]);
    let out = v.handle(GCS, &user_1(0.0, 1500.0, 0.0));
    assert_eq!(
        ack_of(&out).1,
        MavResult::MAV_RESULT_ACCEPTED,
        "the sail alone is fine"
    );
    v.advance(0.1);
    assert_eq!(v.servo_pwm().1, 1500);
}

#[test]
fn user_1_pulses_are_slew_limited() {
    let mut v = beam_reach();
    v.handle(GCS, &param_set(params::RUD_SLEW, 10.0));
    v.handle(GCS, &user_1(2000.0, 0.0, 1000.0));
    v.advance(0.5);
    assert!((v.input().rudder.to_degrees() - 5.0).abs() < 1e-6);
}

#[test]
fn rc_override_is_taken_from_sysid_mygcs_only() {
    let mut v = beam_reach();
    let rc = MavMessage::RC_CHANNELS_OVERRIDE(RC_CHANNELS_OVERRIDE_DATA {
        chan1_raw: 2000,
        chan4_raw: 1000,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    let before = v.input();
    assert!(v.handle((1, 191), &rc).is_empty());
    v.advance(0.1);
    assert_eq!(v.input(), before, "system 1 is not the ground station");
    v.handle(GCS, &param_set(outputs::SYSID_MYGCS, 1.0));
    v.handle((1, 191), &rc);
    v.advance(0.1);
    assert_eq!(v.servo_pwm(), (2000, 1000));
    v.handle(GCS, &rc);
    assert_eq!(v.servo_pwm(), (2000, 1000));
}

#[test]
fn named_value_float_has_no_interval_and_rides_on_wind() {
    let mut v = beam_reach();
    // ArduPilot's SITL: DENIED and the text for any interval, "default" (0) included.
    for us in [-1.0, 0.0, 100_000.0] {
        let out = v.handle(
            GCS,
            &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 251.0, us),
        );
        assert_eq!(ack_of(&out).1, MavResult::MAV_RESULT_DENIED);
        assert_eq!(texts(&out), vec!["No ap_message for mavlink id (251)"]);
    }
    let out = v.handle(
        GCS,
        &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 168.0, 100_000.0),
    );
    assert_eq!(ack_of(&out).1, MavResult::MAV_RESULT_ACCEPTED);
    let out = v.advance(2.0);
    let wind = count(&out, |m| matches!(m, MavMessage::WIND(_)));
    let nvf = count(&out, |m| matches!(m, MavMessage::NAMED_VALUE_FLOAT(_)));
    assert_eq!(
        (wind, nvf),
        (20, 40),
        "AppWndSpd and AppWndDir with every WIND"
    );
}

#[test]
fn without_a_wind_speed_sensor_wind_says_speed_0_and_the_apparent_direction() {
    let text = "name = \"t\"\nduration_s = 60.0\nwind_speed_sensor = false\n[initial]\n\
                heading_deg = 0.0\nsurge_m_s = 2.0\n[wind]\nsegments = [{ start_s = 0.0, \
                speed = 5.0, from_deg = 90.0 }]\n[course]\nheading_deg = 0.0\n";
    let s = Scenario::from_toml(text, Path::new("t.toml")).expect("scenario");
    assert!(!s.wind_speed_sensor);
    let mut v = quiet_vehicle(&s);
    let out = v.advance(1.0);
    let winds: Vec<(f32, f32)> = out
        .iter()
        .filter_map(|o| match &o.msg {
            MavMessage::WIND(w) => Some((w.direction, w.speed)),
            _ => None,
        })
        .collect();
    let app = |name: &str| {
        out.iter().rev().find_map(|o| match &o.msg {
            MavMessage::NAMED_VALUE_FLOAT(n) if float_name(&n.name) == name => Some(n.value),
            _ => None,
        })
    };
    let app_dir = app("AppWndDir").expect("AppWndDir");
    assert_eq!(app("AppWndSpd"), Some(0.0));
    let (dir, speed) = winds[winds.len() - 1];
    assert_eq!(speed, 0.0);
    // Heading about north: WIND's direction is the vane's angle off the bow, and forward of
    // the true wind's 90 deg because the boat's own motion swings the apparent wind ahead.
    let heading = v.state().heading.to_degrees() as f32;
    let off = (dir - heading - app_dir).rem_euclid(360.0);
    assert!(off.min(360.0 - off) < 0.5, "{dir} vs {heading} + {app_dir}");
    assert!(dir > 10.0 && dir < 90.0, "{dir}");
    assert!(
        quiet_vehicle(&scenario(0.0, 2.0, 90.0)).wind_speed_sensor,
        "default on"
    );
}

#[test]
fn reboot_restarts_the_flight_controller_not_the_boat() {
    let mut v = beam_reach();
    v.handle(
        GCS,
        &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 50_000.0),
    );
    v.advance(5.0);
    v.handle(GCS, &user_1(1800.0, 1200.0, 1000.0));
    v.advance(0.2);
    let reboot = |p1: f32, p6: f32| {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p1,
            param6: p6,
            command: MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    };
    // Armed, ArduPilot refuses unless forced.
    assert_eq!(
        ack_of(&v.handle(GCS, &reboot(1.0, 0.0))).1,
        MavResult::MAV_RESULT_FAILED
    );
    let forced = 20_190_226.0;
    assert_eq!(
        ack_of(&v.handle(GCS, &reboot(2.0, forced))).1,
        MavResult::MAV_RESULT_UNSUPPORTED
    );
    let north = v.state().north;
    let out = v.handle(GCS, &reboot(1.0, forced));
    assert_eq!(ack_of(&out).1, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(v.since_boot_us(), 0);
    assert_eq!(v.streams().interval_us(Stream::Attitude), Some(100_000));
    let out = v.advance(1.0);
    let att = attitudes(&out);
    assert_eq!(att.len(), 10, "ATTITUDE at its default 10 Hz again");
    assert_eq!((att[0].0, att[9].0), (100, 1000), "time_boot_ms from 0");
    assert!(v.state().north > north + 1.0, "the boat sailed on");
    assert_eq!(
        v.servo_pwm(),
        (1500, 2000),
        "hold dropped, outputs handed back"
    );
    assert_eq!(
        v.time_us(),
        5_200_000 + 1_000_000,
        "the model's clock goes on"
    );
}

#[test]
fn unknown_commands_are_unsupported_and_others_targets_ignored() {
    let mut v = beam_reach();
    let out = v.handle(GCS, &command(MavCmd::MAV_CMD_NAV_TAKEOFF, 0.0, 0.0));
    assert_eq!(ack_of(&out).1, MavResult::MAV_RESULT_UNSUPPORTED);
    let mut other = command(MavCmd::MAV_CMD_DO_SET_SERVO, 1.0, 2000.0);
    if let MavMessage::COMMAND_LONG(c) = &mut other {
        c.target_system = 7;
    }
    assert!(v.handle(GCS, &other).is_empty());
}

#[test]
fn rc_override_drives_servo1_and_servo4() {
    let mut v = beam_reach();
    let rc = |c1, c4| {
        MavMessage::RC_CHANNELS_OVERRIDE(RC_CHANNELS_OVERRIDE_DATA {
            chan1_raw: c1,
            chan4_raw: c4,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    };
    assert!(v.handle(GCS, &rc(1000, 2000)).is_empty(), "no ack for RC");
    v.advance(0.02);
    assert!((v.input().rudder.to_degrees() + 35.0).abs() < 1e-9);
    assert!((v.input().sail.to_degrees() - 90.0).abs() < 1e-9);
    // 0 and UINT16_MAX leave the channel as it is; out-of-travel pulses are clamped.
    v.handle(GCS, &rc(0, u16::MAX));
    v.handle(GCS, &rc(2200, 0));
    v.advance(0.02);
    assert!((v.input().rudder.to_degrees() - 35.0).abs() < 1e-9);
    assert!((v.input().sail.to_degrees() - 90.0).abs() < 1e-9);
}

#[test]
fn slew_limit_is_a_parameter() {
    let mut v = free_outputs();
    let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: 10.0,
        target_system: 1,
        target_component: 1,
        param_id: param_id(params::RUD_SLEW),
        ..Default::default()
    });
    let out = v.handle(GCS, &set);
    assert!(matches!(&out[0].msg, MavMessage::PARAM_VALUE(p) if p.param_value == 10.0));
    v.handle(GCS, &command(MavCmd::MAV_CMD_DO_SET_SERVO, 1.0, 2000.0));
    v.advance(1.0);
    assert!((v.input().rudder.to_degrees() - 10.0).abs() < 1e-6);
    v.advance(3.0);
    assert!((v.input().rudder.to_degrees() - 35.0).abs() < 1e-6);
}

#[test]
fn set_message_interval_changes_the_rate_on_sim_time() {
    let mut v = beam_reach();
    let is_att = |m: &MavMessage| matches!(m, MavMessage::ATTITUDE(_));
    assert_eq!(count(&v.advance(10.0), is_att), 100, "10 Hz default");
    let out = v.handle(
        GCS,
        &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 40_000.0),
    );
    assert_eq!(ack_of(&out).1, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(count(&v.advance(10.0), is_att), 250);
    v.handle(
        GCS,
        &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, -1.0),
    );
    assert_eq!(count(&v.advance(10.0), is_att), 0);
    v.handle(
        GCS,
        &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 0.0),
    );
    assert_eq!(count(&v.advance(10.0), is_att), 100);
    for (id, us) in [(74.0, 1000.0), (30.0, -5.0), (30.5, 1000.0)] {
        let out = v.handle(GCS, &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, id, us));
        assert_eq!(ack_of(&out).1, MavResult::MAV_RESULT_DENIED, "{id} {us}");
    }
    let out = v.handle(
        GCS,
        &command(MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL, 30.0, 0.0),
    );
    // MESSAGE_INTERVAL before its ACK, as ArduPilot's SITL sends them.
    assert!(matches!(&out[0].msg, MavMessage::MESSAGE_INTERVAL(m) if m.interval_us == 100_000));
    assert!(matches!(&out[1].msg, MavMessage::COMMAND_ACK(a)
        if a.result == MavResult::MAV_RESULT_ACCEPTED));
}

#[test]
fn request_data_stream_sets_a_group() {
    let mut v = beam_reach();
    let req = MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
        req_message_rate: 1,
        target_system: 1,
        target_component: 1,
        req_stream_id: MavDataStream::MAV_DATA_STREAM_POSITION,
        start_stop: 1,
    });
    assert!(v.handle(GCS, &req).is_empty());
    let out = v.advance(10.0);
    let gpi = count(&out, |m| matches!(m, MavMessage::GLOBAL_POSITION_INT(_)));
    let lpn = count(&out, |m| matches!(m, MavMessage::LOCAL_POSITION_NED(_)));
    assert_eq!((gpi, lpn), (10, 10));
    assert_eq!(count(&out, |m| matches!(m, MavMessage::ATTITUDE(_))), 100);
}

#[test]
fn request_message_sends_one_now() {
    let mut v = beam_reach();
    let out = v.handle(GCS, &command(MavCmd::MAV_CMD_REQUEST_MESSAGE, 242.0, 0.0));
    assert_eq!(ack_of(&out).1, MavResult::MAV_RESULT_ACCEPTED);
    assert!(matches!(&out[1].msg, MavMessage::HOME_POSITION(h) if h.latitude == -353_632_610));
    let out = v.handle(GCS, &command(MavCmd::MAV_CMD_REQUEST_MESSAGE, 168.0, 0.0));
    assert!(matches!(&out[1].msg, MavMessage::WIND(_)));
    let out = v.handle(GCS, &command(MavCmd::MAV_CMD_REQUEST_MESSAGE, 74.0, 0.0));
    assert_eq!(ack_of(&out).1, MavResult::MAV_RESULT_DENIED);
}

#[test]
fn wind_says_where_it_comes_from() {
    let mut v = beam_reach();
    let out = v.advance(1.0);
    let dirs: Vec<f32> = out
        .iter()
        .filter_map(|o| match &o.msg {
            MavMessage::WIND(w) => Some(w.direction),
            _ => None,
        })
        .collect();
    assert_eq!(dirs.len(), 2);
    assert!(dirs.iter().all(|d| (d - 90.0).abs() < 1e-3), "{dirs:?}");
    // Heading north with the wind from the east: apparent wind from starboard, forward.
    let app: Vec<(String, f32)> = out
        .iter()
        .filter_map(|o| match &o.msg {
            MavMessage::NAMED_VALUE_FLOAT(n) => Some((float_name(&n.name).to_string(), n.value)),
            _ => None,
        })
        .collect();
    let dir = app.iter().find(|(n, _)| n == "AppWndDir").map(|x| x.1);
    assert!(matches!(dir, Some(d) if d > 0.0 && d < 90.0), "{app:?}");
}

#[test]
fn position_moves_north_when_sailing_north() {
    let mut v = beam_reach();
    let out = v.advance(20.0);
    let fixes: Vec<(i32, i32, i16)> = out
        .iter()
        .filter_map(|o| match &o.msg {
            MavMessage::GLOBAL_POSITION_INT(g) => Some((g.lat, g.lon, g.vx)),
            _ => None,
        })
        .collect();
    let (first, last) = (fixes[0], fixes[fixes.len() - 1]);
    let north_m = (last.0 - first.0) as f64 * 1e-7_f64.to_radians() * 6_378_137.0;
    assert!(north_m > 10.0, "moved {north_m} m north");
    assert!(last.2 > 50, "vx {} cm/s", last.2);
    let true_north = v.state().north;
    assert!(true_north > 10.0 && (north_m - true_north).abs() < 5.0);
}

#[test]
fn free_running_matches_the_in_process_model() {
    let s = scenario(45.0, 2.0, 90.0);
    let mut v = quiet_vehicle(&s);
    v.advance(10.0);
    let series = run_fixed_input(&s, s.fixed().unwrap_or_default(), &mut |_| {});
    let at_10 = series
        .samples
        .iter()
        .find(|x| (x.t - 10.0).abs() < 1e-9)
        .map(|x| x.state);
    assert_eq!(at_10, Some(*v.state()));
}

#[test]
fn noise_is_seeded() {
    let s = scenario(45.0, 2.0, 90.0);
    let run = |seed| {
        let config = VehicleConfig {
            noise_seed: seed,
            ..Default::default()
        };
        let mut v = Vehicle::new(&s, config, params::store());
        v.handle(GCS, &command(MavCmd::MAV_CMD_DO_SET_SERVO, 1.0, 1600.0));
        attitudes(&v.advance(5.0))
    };
    assert_eq!(run(3), run(3));
    assert_ne!(run(3), run(4));
    let clean = attitudes(&beam_reach().advance(5.0));
    assert_eq!(clean.len(), run(3).len());
}

#[test]
fn interval_rules_are_ardupilots() {
    let mut v = beam_reach();
    // Before: 10 ms was taken (the physics had no minimum). ArduPilot Rover: DENIED below
    // 25 ms, with its text.
    let out = v.handle(
        GCS,
        &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 10_000.0),
    );
    assert_eq!(ack_of(&out).1, MavResult::MAV_RESULT_DENIED);
    assert_eq!(
        texts(&out),
        vec!["Requested rate for message ID 30 too fast. Increas"]
    );
    // A message it does not stream: "not available", FAILED (was ACCEPTED).
    let out = v.handle(
        GCS,
        &command(MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL, 74.0, 0.0),
    );
    assert!(matches!(&out[0].msg, MavMessage::MESSAGE_INTERVAL(m)
        if m.interval_us == 0 && m.message_id == 74));
    assert!(matches!(&out[1].msg, MavMessage::COMMAND_ACK(a)
        if a.result == MavResult::MAV_RESULT_FAILED));
    // REQUEST_DATA_STREAM's default: once a group's rate is set, SET_MESSAGE_INTERVAL 0 restores
    // that rate (ArduPilot's default is the group's SRn_ rate).
    let req = MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
        req_message_rate: 4,
        target_system: 1,
        target_component: 1,
        req_stream_id: MavDataStream::MAV_DATA_STREAM_EXTRA1,
        start_stop: 1,
    });
    v.handle(GCS, &req);
    v.handle(
        GCS,
        &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 50_000.0),
    );
    v.handle(
        GCS,
        &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 0.0),
    );
    assert_eq!(v.streams().interval_us(Stream::Attitude), Some(250_000));
}

#[test]
fn the_servo_contract_is_a_command_long_only() {
    let mut v = beam_reach();
    // Before: taken as COMMAND_INT too. The script on ArduPilot reads COMMAND_LONG; ArduPilot
    // itself has no MAV_CMD_USER_1.
    let int = MavMessage::COMMAND_INT(mavlink::dialects::ardupilotmega::COMMAND_INT_DATA {
        param1: 1800.0,
        param2: 1200.0,
        command: MavCmd::MAV_CMD_USER_1,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    assert_eq!(
        ack_of(&v.handle(GCS, &int)).1,
        MavResult::MAV_RESULT_UNSUPPORTED
    );
    assert_eq!(
        ack_of(&v.handle(GCS, &user_1(1800.0, 1200.0, 0.0))).1,
        MavResult::MAV_RESULT_ACCEPTED
    );
}

#[test]
fn the_boat_files_servo_map_wires_the_outputs() {
    // A boat whose rudder is on SERVO2, 1100..1900 us for +-30 deg, and sail on SERVO5.
    let mut s = scenario(0.0, 2.0, 90.0);
    s.boat.servos.rudder.output = 2;
    s.boat.servos.rudder.map =
        crate::model::ServoMap::from_degrees([1100, 1500, 1900], [-30.0, 0.0, 30.0]);
    s.boat.servos.sail.output = 5;
    let mut store = params::store();
    params::silence(&mut store);
    let mut v = Vehicle::new(&s, VehicleConfig::default(), store);
    // SERVO2 and SERVO5 have no function: DO_SET_SERVO drives them.
    for (ch, pwm) in [(2.0, 1700.0), (5.0, 1250.0)] {
        let out = v.handle(GCS, &command(MavCmd::MAV_CMD_DO_SET_SERVO, ch, pwm));
        assert_eq!(ack_of(&out).1, MavResult::MAV_RESULT_ACCEPTED, "SERVO{ch}");
    }
    let out = v.advance(0.5);
    assert!(
        (v.input().rudder.to_degrees() - 15.0).abs() < 1e-9,
        "the boat's map"
    );
    assert!((v.input().sail.to_degrees() - 22.5).abs() < 1e-9);
    let raw = out
        .iter()
        .rev()
        .find_map(|o| match &o.msg {
            MavMessage::SERVO_OUTPUT_RAW(r) => Some(r.clone()),
            _ => None,
        })
        .expect("SERVO_OUTPUT_RAW");
    assert_eq!(
        (
            raw.servo1_raw,
            raw.servo2_raw,
            raw.servo4_raw,
            raw.servo5_raw
        ),
        (0, 1700, 0, 1250),
        "reported on the outputs that drive them"
    );
}
