//! Unit tests of the emulated vehicle: messages in, messages out, no sockets.

// The legacy stream and interval requests are tested because GCSs still send them.
#![allow(deprecated)]

use std::path::Path;

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavDataStream, MavMessage, MavResult, MavType, COMMAND_LONG_DATA,
    PARAM_SET_DATA, RC_CHANNELS_OVERRIDE_DATA, REQUEST_DATA_STREAM_DATA,
};

use super::*;
use crate::protocol::params::param_id;
use crate::scenario::run_fixed_input;
use crate::sitl::telemetry::float_name;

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
    let mut v = beam_reach();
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
fn bad_servo_commands_are_denied_and_change_nothing() {
    let mut v = beam_reach();
    let before = v.input();
    for (ch, pwm) in [
        (2.0, 1500.0),
        (3.0, 1500.0),
        (17.0, 1500.0),
        (1.0, 2500.0),
        (4.0, 999.0),
        (1.0, f32::NAN),
    ] {
        let out = v.handle(GCS, &command(MavCmd::MAV_CMD_DO_SET_SERVO, ch, pwm));
        assert_eq!(
            ack_of(&out).1,
            MavResult::MAV_RESULT_DENIED,
            "channel {ch} pwm {pwm}"
        );
    }
    v.advance(0.1);
    assert_eq!(v.input(), before);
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
    let mut v = beam_reach();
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
    assert!(matches!(&out[1].msg, MavMessage::MESSAGE_INTERVAL(m) if m.interval_us == 100_000));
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
