//! `sailmpc sim --ardupilot`: the main job on ArduPilot Rover's real SITL firmware, on our boat
//! physics through its JSON backend, through the built binary: with the companion, with
//! ArduPilot sailing alone, and with an outside companion killed mid-run while ArduPilot sails
//! on. The firmware comes from `SAILMPC_ARDUPILOT` or `../shared/ardupilot`
//! ([`common::firmware::ardupilot`]); without one these tests say so and pass (CI requires it:
//! `SAILMPC_REQUIRE_ARDUPILOT=1`). Every child is bounded by a timeout and killed at the end.

mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::firmware::{ardupilot, Child};

fn sailmpc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sailmpc"))
}

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sailmpc-fw-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Runs `sim --ardupilot FW ARGS`, at most `limit`; (exit code, stdout, stderr).
fn sim(fw: &Path, args: &[&str], out: &Path, limit: Duration) -> (Option<i32>, String, String) {
    let child = sailmpc()
        .args(["sim", "--ardupilot"])
        .arg(fw)
        .args(["--no-noise", "--quiet", "--out"])
        .arg(out)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start sailmpc sim");
    let mut child = Child(child);
    let out = child.wait_output(limit);
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The share of control periods the summary line reports, %.
fn share(stdout: &str) -> Option<f64> {
    let i = stdout.find("companion sailed ")?;
    stdout[i + 17..].split(' ').next()?.parse().ok()
}

#[test]
fn the_main_job_sails_the_four_point_mission_on_the_real_firmware_with_the_companion() {
    let Some(fw) = ardupilot("the main job on ArduPilot's firmware") else {
        return;
    };
    let out = out_dir("main");
    let started = Instant::now();
    let (code, stdout, stderr) = sim(&fw, &[], &out, Duration::from_secs(120));
    assert_eq!(code, Some(0), "{stdout}\n{stderr}");
    assert!(stdout.contains("mission complete"), "{stdout}");
    for mark in ["#1 ", "#2 ", "#3 ", "#4 "] {
        assert!(stdout.contains(mark), "{mark} in {stdout}");
    }
    let s = share(&stdout).expect("the companion's share");
    assert!(
        s >= 95.0,
        "the companion sailed {s} % of the periods: {stdout}"
    );
    for f in [
        "summary.md",
        "track.csv",
        "track.svg",
        "heel.svg",
        "sim.tlog",
        "companion.tlog",
    ] {
        assert!(out.join(f).is_file(), "{f} missing in {}", out.display());
    }
    // The physics heels: a boat that heels, under the real firmware.
    let track = std::fs::read_to_string(out.join("track.csv")).expect("track");
    let heel_max = track
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(4)?.parse::<f64>().ok())
        .fold(0.0f64, |m, h| m.max(h.abs()));
    assert!(heel_max > 2.0, "heel up to {heel_max} deg");
    eprintln!(
        "four-point on the firmware with the companion: {:.1} s wall; {}",
        started.elapsed().as_secs_f64(),
        stdout.trim()
    );
}

#[test]
fn ardupilot_sails_alone_on_the_firmware_past_the_first_mark() {
    let Some(fw) = ardupilot("ArduPilot alone on its firmware") else {
        return;
    };
    let out = out_dir("alone");
    let (code, stdout, stderr) = sim(&fw, &["--no-companion"], &out, Duration::from_secs(120));
    assert!(stdout.contains("#1 "), "the first mark: {stdout}\n{stderr}");
    assert!(stdout.contains("ArduPilot alone"), "{stdout}");
    assert_eq!(code, Some(0), "{stdout}\n{stderr}");
}

#[test]
fn a_companion_killed_mid_run_leaves_ardupilot_sailing_on() {
    let Some(fw) = ardupilot("a killed companion on ArduPilot's firmware") else {
        return;
    };
    let out = out_dir("killed");
    // The firmware at ten times real time, so that a companion outside the run (not paced
    // by the physics) keeps up; the side wind's one leg.
    let child = sailmpc()
        .args(["sim", "--ardupilot"])
        .arg(&fw)
        .args(["--no-noise", "--quiet", "--no-companion", "--speedup", "10"])
        .args(["--scenario", "scenarios/side_wind_5.toml", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start sailmpc sim");
    let mut sim = Child(child);
    let stderr = sim.0.stderr.take().expect("stderr");
    let mut lines = BufReader::new(stderr).lines();
    let deadline = Instant::now() + Duration::from_secs(30);
    let port = loop {
        assert!(Instant::now() < deadline, "no SERIAL1 port said");
        let Some(Ok(line)) = lines.next() else {
            panic!("sim ended before saying its ports");
        };
        if let Some(i) = line.find("SERIAL1 tcp:127.0.0.1:") {
            let rest = &line[i + "SERIAL1 tcp:127.0.0.1:".len()..];
            let port: u16 = rest
                .split(|c: char| !c.is_ascii_digit())
                .next()
                .and_then(|p| p.parse().ok())
                .expect("a port");
            break port;
        }
    };
    // The rest of sim's stderr, read on so that it never blocks.
    let rest = std::thread::spawn(move || lines.map_while(Result::ok).collect::<Vec<_>>());
    let mut companion = Child(
        sailmpc()
            .args(["companion", "--behind-fc", "--vehicle"])
            .arg(format!("tcpout:127.0.0.1:{port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start the companion"),
    );
    let cstderr = companion.0.stderr.take().expect("stderr");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(cstderr).lines().map_while(Result::ok) {
            if line.contains("Companion steering: accepted by the FC") {
                let _ = tx.send(());
            }
        }
    });
    rx.recv_timeout(Duration::from_secs(60))
        .expect("the companion steers");
    // Let it steer a while (about 20 s of the firmware's clock), then kill it.
    std::thread::sleep(Duration::from_secs(2));
    companion.kill();
    let out_status = sim.wait_output(Duration::from_secs(120));
    let stdout = String::from_utf8_lossy(&out_status.stdout);
    let stderr = rest.join().unwrap_or_default().join("\n");
    assert_eq!(out_status.status.code(), Some(0), "{stdout}\n{stderr}");
    assert!(stdout.contains("mission complete"), "{stdout}");
    let summary = std::fs::read_to_string(out.join("summary.md")).expect("summary");
    let steering = summary.find("sailmpc: companion steering");
    let released = summary.find("sailmpc: companion released");
    assert!(
        matches!((steering, released), (Some(a), Some(b)) if a < b),
        "the script took the outputs and gave them back:\n{summary}"
    );
}
