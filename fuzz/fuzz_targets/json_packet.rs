//! Fuzz target: whatever arrives on the JSON physics' UDP port (src/physics/json). The input is
//! a run of datagrams through the packet parser into the state machine of the four-point
//! scenario's boat, with the physics' default sensor noise:
//! - first byte bit 0 clear: the rest is datagrams as received, each `[length] bytes...`
//!   (short, long, garbage, and 40-byte packets with any magic);
//! - bit 0 set: the rest is records `[op] [38 bytes]`, each the servo packet with the right
//!   magic and those bytes after it (frame rate, frame count, 16 pulses: repeats, restarts,
//!   any rate), op bit 0 releasing the boat before it, bit 1 spoiling its magic, bit 2 cutting
//!   it short.
//!
//! After every datagram: no panic; a bad one is counted and changes nothing; a repeat gives the
//! same reply at the same time; a new frame advances the time by its step (a restart starts
//! again at one step), and its reply is one line of JSON between "\n"s with no space, every
//! field ArduPilot requires, every number finite, on the water and upright in pitch; no model
//! step was refused and no sensor was not finite.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;

use sailmpc::physics::json::packet::{LEN, MAGIC};
use sailmpc::physics::json::{FrameKind, JsonConfig, JsonPhysics};
use sailmpc::physics::params;
use sailmpc::scenario::Scenario;

fn fresh() -> JsonPhysics {
    static PHYSICS: OnceLock<JsonPhysics> = OnceLock::new();
    PHYSICS
        .get_or_init(|| {
            let scenario = Scenario::load(std::path::Path::new("scenarios/four_point.toml"))
                .unwrap_or_else(|e| panic!("the built-in scenario: {e}"));
            JsonPhysics::new(&scenario, JsonConfig::from_params(&params::store(), 7))
        })
        .clone()
}

/// The datagrams the input stands for, and where a release comes before one.
fn datagrams(data: &[u8]) -> Vec<(bool, Vec<u8>)> {
    let Some((&mode, mut rest)) = data.split_first() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    if mode & 1 == 0 {
        while let [len, tail @ ..] = rest {
            let n = usize::from(*len).min(tail.len());
            out.push((false, tail[..n].to_vec()));
            rest = &tail[n..];
        }
        return out;
    }
    while let [op, tail @ ..] = rest {
        let n = (LEN - 2).min(tail.len());
        let mut p = MAGIC.to_le_bytes().to_vec();
        p.extend_from_slice(&tail[..n]);
        if op & 2 != 0 {
            p[0] ^= 0x55;
        }
        if op & 4 != 0 {
            p.truncate(usize::from(*op >> 3) % LEN);
        }
        out.push((op & 1 != 0, p));
        rest = &tail[n..];
    }
    out
}

fn numbers(v: &serde_json::Value, path: &str) -> Vec<f64> {
    let a = v
        .pointer(path)
        .and_then(|x| x.as_array())
        .unwrap_or_else(|| panic!("no array {path} in {v}"));
    assert_eq!(a.len(), 3, "{path} in {v}");
    a.iter()
        .map(|x| x.as_f64().unwrap_or_else(|| panic!("{path}: {x}")))
        .collect()
}

fn check_reply(reply: &[u8], t_s: f64) {
    let text = std::str::from_utf8(reply).expect("the reply is UTF-8");
    assert!(
        text.len() > 2 && text.starts_with('\n') && text.ends_with('\n'),
        "{text:?}"
    );
    let body = &text[1..text.len() - 1];
    assert!(!body.contains('\n') && !body.contains(' '), "{body}");
    let v: serde_json::Value = serde_json::from_str(body).unwrap_or_else(|e| panic!("{e}: {body}"));
    let t = v["timestamp"]
        .as_f64()
        .unwrap_or_else(|| panic!("timestamp in {body}"));
    assert_eq!(t, t_s, "{body}");
    for path in [
        "/imu/gyro",
        "/imu/accel_body",
        "/position",
        "/velocity",
        "/attitude",
    ] {
        for x in numbers(&v, path) {
            assert!(x.is_finite(), "{path} in {body}");
        }
    }
    assert_eq!(numbers(&v, "/position")[2], 0.0, "{body}");
    assert_eq!(numbers(&v, "/velocity")[2], 0.0, "{body}");
    let att = numbers(&v, "/attitude");
    assert_eq!(att[1], 0.0, "{body}");
    assert!(att[0].abs() < std::f64::consts::FRAC_PI_2, "{body}");
    assert!(att[2].abs() <= std::f64::consts::PI, "{body}");
    let dir = v["windvane"]["direction"]
        .as_f64()
        .expect("windvane.direction");
    let speed = v["windvane"]["speed"].as_f64().expect("windvane.speed");
    assert!(
        dir.abs() <= std::f64::consts::PI && speed >= 0.0 && speed.is_finite(),
        "{body}"
    );
}

fuzz_target!(|data: &[u8]| {
    let mut p = fresh();
    for (release, bytes) in datagrams(data) {
        if release {
            let l = p.release();
            assert!(l.mission_start_s >= l.released_at_s);
        }
        let before = (p.reply().to_vec(), p.time_us(), p.counters());
        match p.handle(&bytes) {
            Err(_) => {
                assert_eq!(p.counters().bad_packets, before.2.bad_packets + 1);
                assert_eq!((p.reply(), p.time_us()), (&before.0[..], before.1));
            }
            Ok(FrameKind::Repeated) => {
                assert_eq!((p.reply(), p.time_us()), (&before.0[..], before.1));
            }
            Ok(kind) => {
                let rate = u16::from_le_bytes([bytes[2], bytes[3]]);
                let step_us = ((1e9 / f64::from(rate)).round() as u64) / 1000;
                let from = if kind == FrameKind::Restarted {
                    0
                } else {
                    before.1
                };
                // Whole nanoseconds per step: the microseconds may round either way.
                assert!(p.time_us().abs_diff(from + step_us) <= 1, "{kind:?}");
                check_reply(p.reply(), p.time_s());
            }
        }
        let c = p.counters();
        assert_eq!(
            (c.refused_steps, c.sensor_faults),
            (0, 0),
            "{:?}",
            p.state()
        );
    }
});
