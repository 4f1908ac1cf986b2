//! The emulator over real MAVLink on loopback sockets: who it says it is, what its servos do
//! to the boat, that lockstep runs repeat exactly, the lockstep marker rules, UDP peers,
//! (loosely) that --speedup runs faster than the wall clock, and the rules it keeps as
//! ArduPilot does: DO_SET_SERVO only on free outputs, the companion's MAV_CMD_USER_1, RC
//! overrides from SYSID_MYGCS only, no interval for NAMED_VALUE_FLOAT, WIND without a speed
//! sensor, and a reboot.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, MavType, COMMAND_LONG_DATA, HEARTBEAT_DATA, PARAM_SET_DATA,
    RC_CHANNELS_OVERRIDE_DATA,
};
use mavlink::MavHeader;
use tokio::net::UdpSocket;

use common::*;
use sailmpc::link::{Decoder, Endpoint, Framer};
use sailmpc::physics::{Marker, Server, TimeMode};
use sailmpc::protocol::params::param_id;
use sailmpc::scenario::Scenario;

const LOCKSTEP: TimeMode = TimeMode::Lockstep { period_s: 0.5 };

/// Rudder +5 deg (bow to starboard) on SERVO1 and boom 45 deg on SERVO4.
const RUDDER_5: u16 = 1571;
const SAIL_45: u16 = 1500;

/// Heading north at 2 m/s, 8 m/s of wind from the west: a beam reach, wind from port.
fn beam_reach() -> Scenario {
    let text =
        "name = \"beam\"\nduration_s = 60.0\n[initial]\nheading_deg = 0.0\nsurge_m_s = 2.0\n\
                [wind]\nsegments = [{ start_s = 0.0, speed = 8.0, from_deg = 270.0 }]\n\
                [course]\nheading_deg = 0.0\n";
    Scenario::from_toml(text, Path::new("beam.toml")).expect("beam reach scenario")
}

#[tokio::test]
async fn a_client_meets_an_ardupilot_boat_on_component_1() {
    let addr = start_tcp(vehicle(&four_point(), None), LOCKSTEP).await;
    let mut c = Client::connect(addr).await;
    let (batch, marker) = c.until_marker().await;
    let (h, first) = &batch[0];
    assert_eq!((h.system_id, h.component_id), (1, 1));
    match first {
        MavMessage::HEARTBEAT(hb) => assert_eq!(hb.mavtype, MavType::MAV_TYPE_SURFACE_BOAT),
        other => panic!("first message {other:?}"),
    }
    assert_eq!(
        marker.time_boot_ms, 0,
        "lockstep holds time until the companion speaks"
    );
    let has = |f: fn(&MavMessage) -> bool| batch.iter().any(|(_, m)| f(m));
    assert!(has(|m| matches!(m, MavMessage::ATTITUDE(_))));
    assert!(has(|m| matches!(m, MavMessage::GLOBAL_POSITION_INT(_))));
    assert!(has(
        |m| matches!(m, MavMessage::WIND(w) if (w.direction - 270.0).abs() < 1e-3)
    ));
}

#[tokio::test]
async fn rudder_to_starboard_turns_the_boat_and_it_heels_as_the_model_says() {
    let scenario = beam_reach();
    let addr = start_tcp(vehicle_with_free_outputs(&scenario, None), LOCKSTEP).await;
    let mut c = Client::connect(addr).await;
    let (hello, mut marker) = c.until_marker().await;
    let lat0 = hello.iter().find_map(|(_, m)| match m {
        MavMessage::GLOBAL_POSITION_INT(g) => Some(g.lat),
        _ => None,
    });
    for (ch, pwm) in [(4, SAIL_45), (1, RUDDER_5)] {
        assert_eq!(
            c.command(&set_servo(ch, pwm)).await,
            MavResult::MAV_RESULT_ACCEPTED
        );
    }
    // SERVO3 is the Rover's throttle: a function drives it.
    assert_eq!(
        c.command(&set_servo(3, 1500)).await,
        MavResult::MAV_RESULT_FAILED
    );
    let mut wire = Vec::new();
    let mut last = Vec::new();
    for _ in 0..6 {
        let (batch, next) = c.step(&marker).await;
        assert_eq!(next.time_boot_ms, marker.time_boot_ms + 500);
        wire.extend(attitudes(&batch));
        last = batch;
        marker = next;
    }
    assert_eq!(wire.len(), 30, "10 Hz for 3 simulated seconds");
    assert_eq!(wire[29].0, 3_000);
    // The bow swings to starboard: yaw goes up from 0.
    let yaw = wire[29].2.to_degrees();
    assert!(yaw > 10.0, "yaw {yaw}");
    // Wind from port: the boat heels to starboard (positive roll).
    let roll = wire[29].1.to_degrees();
    assert!(roll > 3.0, "roll {roll}");
    let lat1 = last.iter().find_map(|(_, m)| match m {
        MavMessage::GLOBAL_POSITION_INT(g) => Some(g.lat),
        _ => None,
    });
    assert!(lat1 > lat0, "sails north: {lat0:?} -> {lat1:?}");

    // The same commands given to the model in-process give the very same attitudes.
    let mut v = vehicle_with_free_outputs(&scenario, None);
    v.snapshot();
    for (ch, pwm) in [(4, SAIL_45), (1, RUDDER_5)] {
        v.handle(COMPANION, &set_servo(ch, pwm));
    }
    let mut local = Vec::new();
    for k in 1..=6u64 {
        let out = v.advance_to(k * 500_000);
        local.extend(out.into_iter().filter_map(|o| match o.msg {
            MavMessage::ATTITUDE(a) => Some((a.time_boot_ms, a.roll, a.yaw)),
            _ => None,
        }));
    }
    assert_eq!(wire, local);
}

/// A scripted lockstep run with noise on; every message after the connection snapshot.
async fn scripted_run(seed: u64, periods: u32) -> (Vec<MavMessage>, Duration) {
    let addr = start_tcp(
        vehicle_with_free_outputs(&four_point(), Some(seed)),
        LOCKSTEP,
    )
    .await;
    let mut c = Client::connect(addr).await;
    let (_, mut marker) = c.until_marker().await;
    let started = Instant::now();
    let mut all = Vec::new();
    for k in 0..periods {
        // A zig-zag on the rudder, the sail eased after a while.
        let rudder = if (k / 10) % 2 == 0 { 1600 } else { 1400 };
        c.send(&set_servo(1, rudder)).await;
        c.send(&set_servo(4, if k < 20 { 1333 } else { 1500 }))
            .await;
        let (batch, next) = c.step(&marker).await;
        all.extend(batch.into_iter().map(|(_, m)| m));
        marker = next;
    }
    (all, started.elapsed())
}

#[tokio::test]
async fn two_lockstep_runs_with_the_same_inputs_are_identical() {
    let periods = 200;
    let (a, wall) = scripted_run(11, periods).await;
    let (b, _) = scripted_run(11, periods).await;
    let att = |v: &[MavMessage]| {
        v.iter()
            .filter(|m| matches!(m, MavMessage::ATTITUDE(_)))
            .count()
    };
    assert_eq!(att(&a), 1000);
    assert_eq!(a, b, "same scenario, seed and commands: same telemetry");
    let acks = a
        .iter()
        .filter(|m| matches!(m, MavMessage::COMMAND_ACK(k) if k.result == MavResult::MAV_RESULT_ACCEPTED))
        .count();
    assert_eq!(acks, 2 * periods as usize);
    let (c, _) = scripted_run(12, periods).await;
    assert_ne!(a, c, "another noise seed gives other measurements");
    let simulated = periods as f64 * 0.5;
    eprintln!(
        "lockstep over loopback TCP: {simulated} s simulated in {:.3} s wall ({:.0}x real time)",
        wall.as_secs_f64(),
        simulated / wall.as_secs_f64()
    );
}

#[tokio::test]
async fn stale_markers_are_ignored_and_early_ones_refused() {
    let addr = start_tcp(vehicle(&four_point(), None), LOCKSTEP).await;
    let mut c = Client::connect(addr).await;
    let (_, m0) = c.until_marker().await;
    let (_, m1) = c.step(&m0).await;
    assert_eq!(m1.time_boot_ms, 500);
    // A repeat of the answered marker does nothing; the next proper one advances one period.
    c.send(
        &Marker {
            time_boot_ms: 0,
            value: 0.0,
        }
        .message(),
    )
    .await;
    let ahead = Marker {
        time_boot_ms: 9_000,
        value: 0.0,
    };
    c.send(&ahead.message()).await;
    loop {
        if let (_, MavMessage::STATUSTEXT(_)) = c.recv().await {
            break;
        }
    }
    // With the refusal, the time now, so the handshake can go on (after a reboot, say).
    let (_, now) = c.until_marker().await;
    assert_eq!(now.time_boot_ms, 500);
    let custom = Marker {
        time_boot_ms: 500,
        value: 2.0,
    };
    c.send(&custom.message()).await;
    let (batch, m2) = c.until_marker().await;
    assert_eq!(m2.time_boot_ms, 2_500, "a marker may ask for its own span");
    assert_eq!(attitudes(&batch).len(), 20);
}

#[tokio::test]
async fn message_intervals_over_the_wire_are_on_simulated_time() {
    let addr = start_tcp(vehicle(&four_point(), None), LOCKSTEP).await;
    let mut c = Client::connect(addr).await;
    let (_, mut marker) = c.until_marker().await;
    // 25 ms is the fastest ArduPilot Rover streams at (50 Hz main loop); 20 ms is DENIED.
    let fast = command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 25_000.0);
    assert_eq!(c.command(&fast).await, MavResult::MAV_RESULT_ACCEPTED);
    let off = command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 33.0, -1.0);
    assert_eq!(c.command(&off).await, MavResult::MAV_RESULT_ACCEPTED);
    let mut all = Vec::new();
    for _ in 0..4 {
        let (batch, next) = c.step(&marker).await;
        all.extend(batch);
        marker = next;
    }
    assert_eq!(attitudes(&all).len(), 80, "40 Hz for 2 s");
    assert!(!all
        .iter()
        .any(|(_, m)| matches!(m, MavMessage::GLOBAL_POSITION_INT(_))));
}

#[tokio::test]
async fn udp_peers_are_those_that_speak_mavlink() {
    let endpoint: Endpoint = "udpin:127.0.0.1:0".parse().expect("endpoint");
    let server = Server::bind(&endpoint).await.expect("bind");
    let addr = server.local_addr().expect("addr");
    tokio::spawn(server.run(vehicle(&four_point(), None), LOCKSTEP));

    let junk = UdpSocket::bind("127.0.0.1:0").await.expect("junk socket");
    junk.send_to(b"not mavlink at all", addr)
        .await
        .expect("send");
    let peer = UdpSocket::bind("127.0.0.1:0").await.expect("peer socket");
    let mut framer = Framer::new(COMPANION.0, COMPANION.1);
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
    peer.send_to(&framer.frame(&hb), addr).await.expect("send");

    let mut decoder = Decoder::new();
    let mut buf = vec![0u8; 2048];
    let mut recv = async |decoder: &mut Decoder| loop {
        if let Some(m) = decoder.next_message() {
            return m;
        }
        let (n, _) = tokio::time::timeout(WAIT, peer.recv_from(&mut buf))
            .await
            .expect("a datagram in time")
            .expect("recv");
        decoder.push(&buf[..n]);
    };
    let (h, first) = recv(&mut decoder).await;
    assert_eq!(h.component_id, 1);
    assert!(matches!(first, MavMessage::HEARTBEAT(_)));
    let marker = loop {
        if let Some(marker) = Marker::parse(&recv(&mut decoder).await.1) {
            break marker;
        }
    };
    let go = Marker {
        time_boot_ms: marker.time_boot_ms,
        value: 0.0,
    };
    peer.send_to(&framer.frame(&go.message()), addr)
        .await
        .expect("send");
    let next = loop {
        if let Some(m) = Marker::parse(&recv(&mut decoder).await.1) {
            break m;
        }
    };
    assert_eq!(next.time_boot_ms, 500);
    // The junk sender never became a peer.
    let mut jbuf = [0u8; 64];
    let heard = tokio::time::timeout(Duration::from_millis(300), junk.recv_from(&mut jbuf)).await;
    assert!(heard.is_err(), "junk sender got {heard:?}");
}

#[tokio::test]
async fn speedup_runs_simulated_time_faster_than_the_wall_clock() {
    let speedup = 20.0;
    let addr = start_tcp(vehicle(&four_point(), None), TimeMode::RealTime { speedup }).await;
    let mut c = Client::connect(addr).await;
    let mut first: Option<(Instant, u32)> = None;
    let mut last = None;
    let until = Instant::now() + Duration::from_millis(1500);
    while Instant::now() < until {
        if let (_, MavMessage::ATTITUDE(a)) = c.recv().await {
            let now = (Instant::now(), a.time_boot_ms);
            first.get_or_insert(now);
            last = Some(now);
        }
    }
    let ((w0, t0), (w1, t1)) = (first.expect("attitudes"), last.expect("attitudes"));
    let ratio = f64::from(t1 - t0) / 1000.0 / (w1 - w0).as_secs_f64();
    eprintln!("--speedup {speedup}: measured {ratio:.1}x");
    // Loose on purpose: shared machines stall; the point is "much faster, not unbounded".
    assert!(ratio > 5.0 && ratio < 40.0, "ratio {ratio}");
}

/// SERVO_OUTPUT_RAW of a batch: (SERVO1, SERVO4).
fn servo_outputs(batch: &[(MavHeader, MavMessage)]) -> Vec<(u16, u16)> {
    batch
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::SERVO_OUTPUT_RAW(s) => Some((s.servo1_raw, s.servo4_raw)),
            _ => None,
        })
        .collect()
}

fn command7(cmd: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command: cmd,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

#[tokio::test]
async fn do_set_servo_is_refused_on_the_rudder_output_until_its_function_is_0() {
    let addr = start_tcp(vehicle(&four_point(), None), LOCKSTEP).await;
    let mut c = Client::connect(addr).await;
    c.until_marker().await;
    let (result, text) = c.command_with_text(&set_servo(1, 1700)).await;
    assert_eq!(result, MavResult::MAV_RESULT_FAILED);
    assert_eq!(text, "ServoRelayEvent: Channel 1 is already in use");
    let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: 0.0,
        target_system: 1,
        target_component: 1,
        param_id: param_id("SERVO1_FUNCTION"),
        ..Default::default()
    });
    c.send(&set).await;
    loop {
        if let (_, MavMessage::PARAM_VALUE(p)) = c.recv().await {
            assert_eq!(p.param_value, 0.0);
            break;
        }
    }
    assert_eq!(
        c.command(&set_servo(1, 1700)).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
}

#[tokio::test]
async fn user_1_drives_the_outputs_and_they_return_when_the_commands_stop() {
    let addr = start_tcp(vehicle(&four_point(), None), LOCKSTEP).await;
    let mut c = Client::connect(addr).await;
    let (_, mut marker) = c.until_marker().await;
    // Every 0.5 s (the lockstep period) with the default 600 ms hold, as the companion does.
    let user_1 = command(MavCmd::MAV_CMD_USER_1, 1800.0, 1200.0);
    for _ in 0..4 {
        assert_eq!(c.command(&user_1).await, MavResult::MAV_RESULT_ACCEPTED);
        let (batch, next) = c.step(&marker).await;
        let outs = servo_outputs(&batch);
        assert!(
            !outs.is_empty() && outs.iter().all(|&o| o == (1800, 1200)),
            "{outs:?}"
        );
        marker = next;
    }
    // Stopped: within the hold the flight controller has them back, rudder at trim and the
    // sail fully eased.
    let (_, next) = c.step(&marker).await;
    let (batch, _) = c.step(&next).await;
    assert_eq!(servo_outputs(&batch).last(), Some(&(1500, 2000)));
}

#[tokio::test]
async fn rc_override_is_obeyed_from_the_ground_station_only() {
    let addr = start_tcp(vehicle(&four_point(), None), LOCKSTEP).await;
    let mut companion = Client::connect(addr).await;
    let (hello, mut marker) = companion.until_marker().await;
    let before = servo_outputs(&hello)
        .last()
        .copied()
        .expect("SERVO_OUTPUT_RAW");
    let rc = MavMessage::RC_CHANNELS_OVERRIDE(RC_CHANNELS_OVERRIDE_DATA {
        chan1_raw: 1900,
        chan4_raw: 1100,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    companion.send(&rc).await;
    let (batch, next) = companion.step(&marker).await;
    assert_eq!(
        servo_outputs(&batch).last(),
        Some(&before),
        "system 1 is ignored"
    );
    marker = next;
    let mut gcs = Client::connect_as(addr, (255, 190)).await;
    gcs.send(&rc).await;
    // Another connection: an answer to a command sent after the override shows the override
    // has been handled before the companion's next marker.
    let probe = command(MavCmd::MAV_CMD_REQUEST_MESSAGE, 242.0, 0.0);
    assert_eq!(gcs.command(&probe).await, MavResult::MAV_RESULT_ACCEPTED);
    let (batch, _) = companion.step(&marker).await;
    assert_eq!(servo_outputs(&batch).last(), Some(&(1900, 1100)));
}

#[tokio::test]
async fn no_interval_can_be_set_for_named_value_float() {
    let addr = start_tcp(vehicle(&four_point(), None), LOCKSTEP).await;
    let mut c = Client::connect(addr).await;
    c.until_marker().await;
    let off = command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 251.0, -1.0);
    let (result, text) = c.command_with_text(&off).await;
    assert_eq!(result, MavResult::MAV_RESULT_DENIED);
    assert_eq!(text, "No ap_message for mavlink id (251)");
}

#[tokio::test]
async fn wind_speed_is_0_without_a_wind_speed_sensor() {
    let text = "name = \"nospeed\"\nduration_s = 60.0\nwind_speed_sensor = false\n\
                [initial]\nheading_deg = 0.0\nsurge_m_s = 2.0\n[wind]\nsegments = \
                [{ start_s = 0.0, speed = 8.0, from_deg = 270.0 }]\n[course]\nheading_deg = 0.0\n";
    let scenario = Scenario::from_toml(text, Path::new("nospeed.toml")).expect("scenario");
    let addr = start_tcp(vehicle(&scenario, None), LOCKSTEP).await;
    let mut c = Client::connect(addr).await;
    let (_, marker) = c.until_marker().await;
    let (batch, _) = c.step(&marker).await;
    let winds: Vec<f32> = batch
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::WIND(w) => Some(w.speed),
            _ => None,
        })
        .collect();
    assert!(
        !winds.is_empty() && winds.iter().all(|&s| s == 0.0),
        "{winds:?}"
    );
}

#[tokio::test]
async fn a_reboot_restarts_time_boot_ms_and_the_default_intervals() {
    let addr = start_tcp(vehicle(&four_point(), None), LOCKSTEP).await;
    let mut c = Client::connect(addr).await;
    let (_, mut marker) = c.until_marker().await;
    let fast = command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 25_000.0);
    assert_eq!(c.command(&fast).await, MavResult::MAV_RESULT_ACCEPTED);
    for _ in 0..4 {
        marker = c.step(&marker).await.1;
    }
    // The emulated Rover is armed: ArduPilot reboots then only with param6 = 20190226.
    let plain = command7(
        MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(c.command(&plain).await, MavResult::MAV_RESULT_FAILED);
    let forced = [1.0, 0.0, 0.0, 0.0, 0.0, 20_190_226.0, 0.0];
    let reboot = command7(MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, forced);
    assert_eq!(c.command(&reboot).await, MavResult::MAV_RESULT_ACCEPTED);
    // The answer to the marker from before the reboot is ahead of the new clock: the emulator
    // says the time now, 0, since markers are on the time since boot like all telemetry.
    let (_, restarted) = c.step(&marker).await;
    assert_eq!(restarted.time_boot_ms, 0);
    let (batch, next) = c.step(&restarted).await;
    let att = attitudes(&batch);
    let times: Vec<u32> = att.iter().map(|a| a.0).collect();
    assert_eq!(times, vec![100, 200, 300, 400, 500], "10 Hz again, from 0");
    assert_eq!(next.time_boot_ms, 500);
}
