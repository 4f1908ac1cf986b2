//! The JSON physics without sockets: held start, frames, repeats, restarts, the launch, the
//! servo maps, the sensors it reports.

use std::path::Path;

use super::*;
use crate::model::wrap_2pi;
use crate::physics::json::imu::to_body;

const G: f64 = 9.81;

fn scenario(text: &str) -> Scenario {
    Scenario::from_toml(text, Path::new("scenarios/test.toml")).expect("scenario")
}

fn four_point() -> Scenario {
    scenario(include_str!("../../../../scenarios/four_point.toml"))
}

fn quiet() -> JsonConfig {
    JsonConfig {
        noise_seed: 1,
        noise: Noise::default(),
        slew: (0.0, 0.0),
        launch_distance_m: DEFAULT_LAUNCH_DISTANCE_M,
    }
}

fn packet(frame_count: u32, rudder: u16, sail: u16) -> ServoPacket {
    ServoPacket::new(200, frame_count)
        .with_pwm(1, rudder)
        .with_pwm(4, sail)
}

/// The reply as JSON (and checks its form: one line between "\n"s, no spaces).
fn json(p: &JsonPhysics) -> serde_json::Value {
    let text = std::str::from_utf8(p.reply()).expect("utf-8");
    assert!(text.starts_with('\n') && text.ends_with('\n'), "{text:?}");
    let body = text.trim_matches('\n');
    assert!(!body.contains(' ') && !body.contains('\n'), "{body}");
    serde_json::from_str(body).expect("JSON")
}

fn vec3(v: &serde_json::Value) -> [f64; 3] {
    let a = v.as_array().expect("array");
    assert_eq!(a.len(), 3);
    [0, 1, 2].map(|i| a[i].as_f64().expect("number"))
}

/// Steps frames `from..to` with the same pulses; returns the next frame number.
fn run(p: &mut JsonPhysics, from: u32, to: u32, rudder: u16, sail: u16) -> u32 {
    for k in from..to {
        assert_eq!(p.frame(&packet(k, rudder, sail)), FrameKind::Stepped);
    }
    to
}

#[test]
fn held_at_rest_level_short_of_the_start() {
    let s = four_point();
    let mut p = JsonPhysics::new(&s, quiet());
    let next = run(&mut p, 0, 2000, 1500, 1000);
    let v = json(&p);
    assert_eq!(v["timestamp"].as_f64(), Some(10.0), "2000 frames of 5 ms");
    assert_eq!(vec3(&v["imu"]["accel_body"]), [0.0, 0.0, -G]);
    assert_eq!(vec3(&v["imu"]["gyro"]), [0.0; 3]);
    assert_eq!(vec3(&v["velocity"]), [0.0; 3]);
    // 10 m short of the origin on the initial heading 315 deg: at (-7.07, +7.07).
    let pos = vec3(&v["position"]);
    let back = DEFAULT_LAUNCH_DISTANCE_M / 2f64.sqrt();
    assert!(
        (pos[0] + back).abs() < 1e-9 && (pos[1] - back).abs() < 1e-9,
        "{pos:?}"
    );
    assert_eq!(pos[2], 0.0);
    let att = vec3(&v["attitude"]);
    assert_eq!(att[..2], [0.0, 0.0]);
    assert!(
        (att[2] + 45f64.to_radians()).abs() < 1e-12,
        "yaw in (-pi, pi]: {att:?}"
    );
    assert_eq!(p.phase(), Phase::Held);
    assert_eq!(p.counters().frames, u64::from(next));
}

#[test]
fn the_same_frame_again_is_the_same_reply_without_a_step() {
    let mut p = JsonPhysics::new(&four_point(), quiet());
    run(&mut p, 0, 10, 1500, 1000);
    let reply = p.reply().to_vec();
    let t = p.time_us();
    assert_eq!(p.frame(&packet(9, 2000, 2000)), FrameKind::Repeated);
    assert_eq!(p.reply(), &reply[..]);
    assert_eq!(p.time_us(), t);
    assert_eq!(p.counters().repeats, 1);
    assert_eq!(p.counters().frames, 10);
    // The repeat's pulses were not taken either.
    assert_eq!(p.sample().map(|s| s.rudder), Some(0.0));
    assert_eq!(p.frame(&packet(10, 1500, 1000)), FrameKind::Stepped);
    assert_eq!(p.time_us(), t + 5000);
}

#[test]
fn a_smaller_frame_number_is_a_restarted_ardupilot_and_a_fresh_boat() {
    let s = four_point();
    let mut p = JsonPhysics::new(&s, quiet());
    run(&mut p, 0, 400, 1500, 1000);
    p.release();
    let next = run(&mut p, 400, 6000, 1500, 1000);
    assert_eq!(p.phase(), Phase::Sailing);
    let sailed = *p.state();
    assert_eq!(p.frame(&packet(0, 1500, 1000)), FrameKind::Restarted);
    let fresh = JsonPhysics::new(&s, quiet());
    let mut fresh = fresh;
    fresh.frame(&packet(0, 1500, 1000));
    assert_eq!(p.reply(), fresh.reply(), "the restarted boat is a new one");
    assert_eq!(p.time_us(), 5000);
    assert_eq!(p.phase(), Phase::Held);
    assert_eq!(p.launch(), None, "held again until released again");
    assert_ne!(*p.state(), sailed);
    let c = p.counters();
    assert_eq!((c.restarts, c.frames), (1, u64::from(next) + 1));
    assert_eq!(p.frame(&packet(1, 1500, 1000)), FrameKind::Stepped);
}

#[test]
fn bad_datagrams_are_counted_and_change_nothing() {
    let mut p = JsonPhysics::new(&four_point(), quiet());
    run(&mut p, 0, 3, 1500, 1000);
    let reply = p.reply().to_vec();
    let good = packet(3, 1500, 1000).to_bytes();
    let mut bad_magic = good;
    bad_magic[0] ^= 1;
    for bytes in [&good[..39], &bad_magic[..], b"garbage", &[][..]] {
        assert!(p.handle(bytes).is_err());
    }
    assert_eq!(p.counters().bad_packets, 4);
    assert_eq!(p.reply(), &reply[..]);
    assert_eq!(p.handle(&good), Ok(FrameKind::Stepped));
}

#[test]
fn the_launch_reaches_the_initial_surge_exactly_at_the_start() {
    let s = four_point();
    let initial = s.initial.state();
    let mut p = JsonPhysics::new(&s, quiet());
    let mut k = run(&mut p, 0, 1000, 1500, 1000);
    let launch = p.release();
    assert_eq!(launch.released_at_s, 5.0);
    // 10 m to 2 m/s: 10 s at 0.2 m/s^2.
    assert!((launch.mission_start_s - 15.0).abs() < 1e-9, "{launch:?}");
    assert_eq!(p.release(), launch, "a second release changes nothing");
    let (sin, cos) = initial.heading.sin_cos();
    let mut last_speed = 0.0;
    loop {
        k = run(&mut p, k, k + 1, 1500, 1000);
        if p.time_s() > launch.mission_start_s - 1e-9 {
            break;
        }
        let v = json(&p);
        assert_eq!(p.phase(), Phase::Launch);
        let a = vec3(&v["imu"]["accel_body"]);
        assert!((a[0] - 0.2).abs() < 1e-9 && a[1].abs() < 1e-12 && (a[2] + G).abs() < 1e-12);
        let vel = vec3(&v["velocity"]);
        let speed = vel[0] * cos + vel[1] * sin;
        assert!(speed > last_speed, "speeding up along the heading");
        assert!(
            (vel[0] * sin - vel[1] * cos).abs() < 1e-12,
            "straight along it"
        );
        last_speed = speed;
    }
    // The frame that ends the push: the scenario's initial state, exactly.
    assert!((p.time_s() - launch.mission_start_s).abs() < 1e-9);
    assert_eq!(p.phase(), Phase::Sailing);
    assert_eq!(*p.state(), initial);
    let v = json(&p);
    assert_eq!(vec3(&v["position"]), [0.0, 0.0, 0.0]);
    let vel = vec3(&v["velocity"]);
    assert!((vel[0] - 2.0 * cos).abs() < 1e-12 && (vel[1] - 2.0 * sin).abs() < 1e-12);
    // From there the model: it sails on from the initial state.
    run(&mut p, k, k + 200, 1500, 1000);
    let st = p.state();
    assert!(st.north.hypot(st.east) > 1.0 && st.surge > 0.5, "{st:?}");
}

#[test]
fn a_push_that_ends_between_frames_hands_over_inside_the_frame() {
    // 7 m at 1.3 m/s: 10.769... s, not a whole number of 5 ms frames.
    let text = include_str!("../../../../scenarios/four_point.toml")
        .replace("surge_m_s = 2.0", "surge_m_s = 1.3");
    let s = scenario(&text);
    let mut config = quiet();
    config.launch_distance_m = 7.0;
    let mut p = JsonPhysics::new(&s, config);
    let launch = p.release();
    let mut k = 0;
    while p.phase() != Phase::Sailing {
        k = run(&mut p, k, k + 1, 1500, 1000);
    }
    let overshoot = p.time_s() - launch.mission_start_s;
    assert!(overshoot > 0.0 && overshoot < 0.005, "{overshoot}");
    // Sailing from the start for the overshoot only: within a few mm of it at 1.3 m/s.
    let st = p.state();
    assert!(st.north.hypot(st.east) < 1.3 * 0.005 + 1e-3, "{st:?}");
    assert!((st.surge - 1.3).abs() < 0.01, "{st:?}");
}

#[test]
fn with_no_initial_surge_the_release_is_immediate() {
    let text = include_str!("../../../../scenarios/four_point.toml")
        .replace("surge_m_s = 2.0", "surge_m_s = 0.0");
    let s = scenario(&text);
    let mut p = JsonPhysics::new(&s, quiet());
    run(&mut p, 0, 10, 1500, 1000);
    assert_eq!(p.state().north, 0.0, "held at the start itself");
    let launch = p.release();
    assert_eq!(launch.mission_start_s, launch.released_at_s);
    assert_eq!(p.phase(), Phase::Sailing);
    assert_eq!(*p.state(), s.initial.state());
}

#[test]
fn pulses_move_the_servos_through_the_boats_map() {
    let s = four_point();
    let mut p = JsonPhysics::new(&s, quiet());
    run(&mut p, 0, 1, 2000, 1000);
    let t = *p.sample().expect("sample");
    assert!((t.rudder.to_degrees() - 35.0).abs() < 1e-9);
    assert!(t.sail.to_degrees().abs() < 1e-9);
    run(&mut p, 1, 2, 1250, 1500);
    let t = *p.sample().expect("sample");
    assert!((t.rudder.to_degrees() + 17.5).abs() < 1e-9);
    assert!((t.sail.to_degrees() - 45.0).abs() < 1e-9);
    // 0 on an output is no pulse: the servo stays.
    run(&mut p, 2, 3, 0, 0);
    let t = *p.sample().expect("sample");
    assert!((t.rudder.to_degrees() + 17.5).abs() < 1e-9);

    // A boat with its rudder on SERVO2, 1100..1900 us for +-30 deg.
    let mut other = s.clone();
    other.boat.servos.rudder.output = 2;
    other.boat.servos.rudder.map =
        crate::model::ServoMap::from_degrees([1100, 1500, 1900], [-30.0, 0.0, 30.0]);
    let mut p = JsonPhysics::new(&other, quiet());
    p.frame(&packet(0, 2000, 1000).with_pwm(2, 1700));
    let t = *p.sample().expect("sample");
    assert!(
        (t.rudder.to_degrees() - 15.0).abs() < 1e-9,
        "SERVO2, not SERVO1"
    );
}

#[test]
fn servos_slew_at_the_sim_limit() {
    let mut config = quiet();
    config.slew = (10f64.to_radians(), 0.0);
    let mut p = JsonPhysics::new(&four_point(), config);
    run(&mut p, 0, 200, 2000, 1000);
    let t = *p.sample().expect("sample");
    assert!(
        (t.rudder.to_degrees() - 10.0).abs() < 1e-6,
        "{}",
        t.rudder.to_degrees()
    );
}

#[test]
fn held_the_vane_sees_the_true_wind_relative_to_the_bow() {
    let s = four_point(); // 3 m/s from 270, heading 315: 45 deg on the port bow
    let mut p = JsonPhysics::new(&s, quiet());
    run(&mut p, 0, 5, 1500, 1000);
    let v = json(&p);
    assert!((v["windvane"]["speed"].as_f64().unwrap_or(0.0) - 3.0).abs() < 1e-12);
    let dir = v["windvane"]["direction"].as_f64().unwrap_or(0.0);
    assert!(
        (dir.to_degrees() + 45.0).abs() < 1e-9,
        "{}",
        dir.to_degrees()
    );
    let t = p.sample().expect("sample");
    assert_eq!(t.wind.speed, 3.0);
    assert!((wrap_2pi(t.wind.from).to_degrees() - 270.0).abs() < 1e-9);
}

#[test]
fn the_vanes_noise_is_the_sim_noise_and_repeats_with_the_seed() {
    let s = four_point();
    let mut config = quiet();
    config.noise = Noise {
        wind_speed: 0.1,
        wind_direction: 2f64.to_radians(),
        ..Noise::default()
    };
    let mut a = JsonPhysics::new(&s, config);
    let mut b = JsonPhysics::new(&s, config);
    let (mut sum, mut sq) = (0.0, 0.0);
    let n = 4000;
    for k in 0..n {
        a.frame(&packet(k, 1500, 1000));
        b.frame(&packet(k, 1500, 1000));
        assert_eq!(a.reply(), b.reply(), "same seed, same replies");
        let d = a.sample().map_or(0.0, |t| t.vane.angle).to_degrees() + 45.0;
        sum += d;
        sq += d * d;
    }
    let mean = sum / f64::from(n);
    let std = (sq / f64::from(n) - mean * mean).sqrt();
    assert!(
        mean.abs() < 0.15 && (std - 2.0).abs() < 0.15,
        "mean {mean} std {std}"
    );
    config.noise_seed = 2;
    let mut c = JsonPhysics::new(&s, config);
    c.frame(&packet(0, 1500, 1000));
    let mut a = JsonPhysics::new(
        &s,
        JsonConfig {
            noise_seed: 1,
            ..config
        },
    );
    a.frame(&packet(0, 1500, 1000));
    assert_ne!(a.reply(), c.reply(), "another seed, other noise");
}

#[test]
fn held_the_wind_schedule_waits_for_the_mission() {
    // The side wind: 3 m/s, 5 from 50 s, 8 from 100 s, on the scenario's clock.
    let s = scenario(include_str!("../../../../scenarios/sidewind.toml"));
    let mut p = JsonPhysics::new(&s, quiet());
    let mut k = run(&mut p, 0, 200 * 120, 1500, 1000);
    assert_eq!(p.sample().map(|t| t.wind.speed), Some(3.0), "held 120 s");
    let launch = p.release();
    while p.time_s() < launch.mission_start_s + 49.9 {
        k = run(&mut p, k, k + 1, 1500, 1000);
    }
    assert_eq!(p.sample().map(|t| t.wind.speed), Some(3.0));
    while p.time_s() < launch.mission_start_s + 50.1 {
        k = run(&mut p, k, k + 1, 1500, 1000);
    }
    assert_eq!(p.sample().map(|t| t.wind.speed), Some(5.0));
}

/// Sailing, heeling and turning: the reported gyro integrates (Euler kinematics, pitch 0) to
/// the reported attitude's change, and the accelerometer, less gravity, is the reported
/// velocity's rate, frame to frame.
#[test]
fn the_imu_agrees_with_the_reported_motion() {
    // Close-hauled in 8 m/s (heading 315, wind from 270), bearing away: heeled, turning, and
    // not through the wind (where the boom's flip is a discontinuity).
    let text =
        include_str!("../../../../scenarios/four_point.toml").replace("speed = 3.0", "speed = 8.0");
    let s = scenario(&text);
    let mut p = JsonPhysics::new(&s, quiet());
    p.release();
    let mut k = run(&mut p, 0, 4000, 1500, 1300);
    // The rudder put over before the first comparison: its step is a jump in the forces.
    k = run(&mut p, k, k + 1, 1700, 1300);
    let dt = 0.005;
    let mut prev = json(&p);
    let (mut worst_rate, mut worst_accel) = (0f64, 0f64);
    let (mut max_heel, mut max_turn) = (0f64, 0f64);
    for _ in 0..3000 {
        // Short of a run, where the boom gybes.
        let awa = crate::physics::json::imu::masthead_wind(
            p.state(),
            &p.boat().wind_vane,
            &s.wind.field().at(0.0),
        );
        if awa.angle.abs() > 150f64.to_radians() {
            break;
        }
        // Rudder to starboard: a turn while heeled.
        k = run(&mut p, k, k + 1, 1700, 1300);
        let v = json(&p);
        let (a0, a1) = (vec3(&prev["attitude"]), vec3(&v["attitude"]));
        let (g0, g1) = (vec3(&prev["imu"]["gyro"]), vec3(&v["imu"]["gyro"]));
        // Euler rates (roll, yaw, pitch) of body rates at pitch 0.
        let euler = |g: [f64; 3], phi: f64| {
            let (sf, cf) = phi.sin_cos();
            (g[0], g[1] * sf + g[2] * cf, g[1] * cf - g[2] * sf)
        };
        let (e0, e1) = (euler(g0, a0[0]), euler(g1, a1[0]));
        let heel_rate = (a1[0] - a0[0]) / dt;
        let yaw_rate = crate::model::wrap_pi(a1[2] - a0[2]) / dt;
        worst_rate = worst_rate
            .max((0.5 * (e0.0 + e1.0) - heel_rate).abs())
            .max((0.5 * (e0.1 + e1.1) - yaw_rate).abs())
            .max((0.5 * (e0.2 + e1.2) - (a1[1] - a0[1]) / dt).abs());
        let (v0, v1) = (vec3(&prev["velocity"]), vec3(&v["velocity"]));
        let accel_ned = [(v1[0] - v0[0]) / dt, (v1[1] - v0[1]) / dt, -G];
        let mid_att = |i: usize| 0.5 * (a0[i] + a1[i]);
        let expect = to_body(accel_ned, mid_att(2), mid_att(0));
        let (f0, f1) = (
            vec3(&prev["imu"]["accel_body"]),
            vec3(&v["imu"]["accel_body"]),
        );
        for i in 0..3 {
            worst_accel = worst_accel.max((0.5 * (f0[i] + f1[i]) - expect[i]).abs());
        }
        max_heel = max_heel.max(a1[0].abs());
        max_turn = max_turn.max(yaw_rate.abs());
        prev = v;
    }
    assert!(
        max_heel > 0.03 && max_turn > 0.02,
        "heel {max_heel} turn {max_turn}"
    );
    assert!(
        worst_rate < 1e-4,
        "gyro against attitude: {worst_rate} rad/s"
    );
    assert!(
        worst_accel < 2e-3,
        "accelerometer against velocity: {worst_accel} m/s^2"
    );
}

#[test]
fn heeled_at_rest_the_accelerometer_reads_gravitys_components() {
    // No wind: nothing but the hull's own roll moves it.
    let text = include_str!("../../../../scenarios/four_point.toml")
        .replace("surge_m_s = 2.0", "surge_m_s = 0.0\nheel_deg = 10.0")
        .replace("speed = 3.0", "speed = 0.0");
    let s = scenario(&text);
    let mut p = JsonPhysics::new(&s, quiet());
    p.release();
    p.frame(&packet(0, 1500, 2000));
    let v = json(&p);
    let f = vec3(&v["imu"]["accel_body"]);
    let phi = vec3(&v["attitude"])[0];
    assert!(
        (phi.to_degrees() - 10.0).abs() < 0.01,
        "{}",
        phi.to_degrees()
    );
    // At rest the CG hardly accelerates: the reading is gravity's.
    assert!(f[0].abs() < 0.02, "{f:?}");
    assert!((f[1] + G * phi.sin()).abs() < 0.02, "{f:?}");
    assert!((f[2] + G * phi.cos()).abs() < 0.02, "{f:?}");
}

#[test]
fn a_low_frame_rate_is_sub_stepped() {
    let mut p = JsonPhysics::new(&four_point(), quiet());
    p.release();
    let mut q = JsonPhysics::new(&four_point(), quiet());
    q.release();
    // One frame at 1 Hz against 200 frames at 200 Hz: the same second.
    let mut slow = packet(0, 1500, 1200);
    slow.frame_rate = 1;
    p.frame(&slow);
    for k in 0..200 {
        q.frame(&packet(k, 1500, 1200));
    }
    assert_eq!(p.time_us(), 1_000_000);
    let (a, b) = (p.state(), q.state());
    assert!(
        (a.north - b.north).abs() < 1e-6 && (a.east - b.east).abs() < 1e-6,
        "{a:?} {b:?}"
    );
    assert_eq!(p.counters().refused_steps, 0);
}

#[test]
fn an_astern_start_is_held_ahead_and_pushed_astern() {
    let text = include_str!("../../../../scenarios/four_point.toml")
        .replace("surge_m_s = 2.0", "surge_m_s = -1.0");
    let s = scenario(&text);
    let mut p = JsonPhysics::new(&s, quiet());
    run(&mut p, 0, 1, 1500, 1000);
    let held = *p.state();
    let (sin, cos) = s.initial.state().heading.sin_cos();
    assert!((held.north - 10.0 * cos).abs() < 1e-9 && (held.east - 10.0 * sin).abs() < 1e-9);
    let launch = p.release();
    assert!((launch.mission_start_s - launch.released_at_s - 20.0).abs() < 1e-9);
    let mut k = 1;
    while p.phase() == Phase::Launch {
        k = run(&mut p, k, k + 1, 1500, 1000);
        if p.phase() == Phase::Launch {
            assert!(p.state().surge < 0.0);
        }
    }
    assert_eq!(*p.state(), s.initial.state());
}
