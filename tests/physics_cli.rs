//! `sailmpc physics` end to end: the binary on a free port prints where it listens, serves a
//! lockstep client, takes SIM_* parameters from a .parm file, and refuses bad flags.

mod common;

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};

use mavlink::dialects::ardupilotmega::{MavMessage, MavResult};

use common::*;

/// The emulator process, killed when the test ends however it ends.
struct Sitl(Child);

impl Drop for Sitl {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn sailmpc() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sailmpc"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn start(extra: &[&str]) -> (Sitl, SocketAddr) {
    let child = sailmpc()
        .args(["physics", "--endpoint", "tcpin:127.0.0.1:0", "--lockstep"])
        .args(extra)
        .stdout(Stdio::piped())
        .spawn()
        .expect("start sailmpc physics");
    let mut sitl = Sitl(child);
    let stdout = sitl.0.stdout.take().expect("stdout");
    let mut line = String::new();
    BufReader::new(stdout)
        .read_line(&mut line)
        .expect("first line");
    // "sailmpc physics: NAME on ADDR (MODE), home LAT,LON"
    let addr = line
        .split(" on ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|a| a.parse().ok())
        .unwrap_or_else(|| panic!("no address in {line:?}"));
    (sitl, addr)
}

#[tokio::test]
async fn the_binary_serves_lockstep_with_a_parameter_file() {
    let dir = std::env::temp_dir().join(format!("sailmpc-sitl-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let parm = dir.join("slow_rudder.parm");
    // DO_SET_SERVO drives SERVO1 only once its function is 0, as on ArduPilot.
    std::fs::write(
        &parm,
        "# a slow rudder\nSIM_RUD_SLEW 10\nSERVO1_FUNCTION 0\n",
    )
    .expect("write parm");
    let parm = parm.to_string_lossy().into_owned();
    let (_sitl, addr) = start(&["--no-noise", "--param-file", &parm, "--home", "-35.5,149.0"]);

    let mut c = Client::connect(addr).await;
    let (hello, mut marker) = c.until_marker().await;
    let home_lat = hello.iter().find_map(|(_, m)| match m {
        MavMessage::GLOBAL_POSITION_INT(g) => Some(g.lat),
        _ => None,
    });
    assert_eq!(home_lat, Some(-355_000_000), "--home, no noise");
    assert_eq!(
        c.command(&set_servo(1, 2000)).await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    let mut servo1 = None;
    for _ in 0..2 {
        let (batch, next) = c.step(&marker).await;
        marker = next;
        servo1 = batch.iter().rev().find_map(|(_, m)| match m {
            MavMessage::SERVO_OUTPUT_RAW(s) => Some(s.servo1_raw),
            _ => None,
        });
    }
    assert_eq!(marker.time_boot_ms, 1_000);
    // 10 deg/s for 1 s out of 35 deg: 1500 + 500 * 10 / 35.
    assert_eq!(servo1, Some(1643));
}

#[test]
fn bad_flags_are_refused_by_name() {
    for (args, expect) in [
        (vec!["--home", "100,0"], "--home"),
        (vec!["--endpoint", "serial:/dev/ttyS0"], "endpoint"),
        (vec!["--speedup", "0"], "--speedup"),
        (
            vec!["--scenario", "scenarios/nonexistent.toml"],
            "nonexistent",
        ),
    ] {
        let out = sailmpc()
            .arg("physics")
            .args(&args)
            .output()
            .expect("run sailmpc");
        assert!(!out.status.success(), "{args:?} accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expect), "{args:?}: {err}");
    }
}
