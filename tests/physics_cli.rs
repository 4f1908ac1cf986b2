//! `sailmpc physics` end to end: the binary on a free port prints where it listens, serves a
//! lockstep client, takes SIM_* parameters from a .parm file, and refuses bad flags; with
//! `--json`, a test standing in for ArduPilot's JSON backend (servo packets from an ephemeral
//! port, one reply each), the track CSV it writes, the release at a physics time, the counters
//! at --duration, and its flags.

mod common;

use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use mavlink::dialects::ardupilotmega::{MavMessage, MavResult};
use sailmpc::physics::json::ServoPacket;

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

fn packet(frame_count: u32, rudder: u16, sail: u16) -> [u8; 40] {
    ServoPacket::new(200, frame_count)
        .with_pwm(1, rudder)
        .with_pwm(4, sail)
        .to_bytes()
}

#[test]
fn json_answers_frames_writes_its_track_and_stops_at_the_duration() {
    let dir = std::env::temp_dir().join(format!("sailmpc-json-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    // In a folder that does not exist yet: the physics makes it.
    let track = dir.join("new").join("track.csv");
    let child = sailmpc()
        .args([
            "physics",
            "--json",
            "127.0.0.1:0",
            "--no-noise",
            "--duration",
            "3",
        ])
        .args(["--release-at", "1", "--track-every", "0.5", "--track"])
        .arg(&track)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .stdin(Stdio::null())
        .spawn()
        .expect("start sailmpc physics --json");
    let mut physics = Sitl(child);
    let mut stdout = BufReader::new(physics.0.stdout.take().expect("stdout"));
    let mut first = String::new();
    stdout.read_line(&mut first).expect("first line");
    // "sailmpc physics: NAME on ADDR (ArduPilot JSON backend), home LAT,LON"
    let addr: SocketAddr = first
        .split(" on ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|a| a.parse().ok())
        .unwrap_or_else(|| panic!("no address in {first:?}"));

    let sock = UdpSocket::bind("127.0.0.1:0").expect("ArduPilot's socket");
    sock.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    let mut buf = [0u8; 2048];
    let mut last = serde_json::Value::Null;
    // 3 s at 200 Hz; the rudder full to starboard and the sail eased halfway from 2 s on.
    for k in 0..600u32 {
        let (rudder, sail) = if k < 400 { (1500, 1000) } else { (2000, 1500) };
        sock.send_to(&packet(k, rudder, sail), addr).expect("send");
        let n = sock.recv(&mut buf).expect("a reply to every frame");
        let text = std::str::from_utf8(&buf[..n]).expect("utf-8");
        last = serde_json::from_str(text.trim()).expect("JSON");
    }
    assert_eq!(last["timestamp"].as_f64(), Some(3.0));
    // After --duration it answers no more and prints its counters.
    sock.send_to(&packet(600, 1500, 1000), addr).expect("send");
    sock.set_read_timeout(Some(Duration::from_millis(300)))
        .expect("timeout");
    assert!(sock.recv(&mut buf).is_err(), "a reply after --duration");
    let status = physics.0.wait().expect("exit");
    assert!(status.success(), "{status}");
    let rest: Vec<String> = stdout.lines().map_while(Result::ok).collect();
    let counters = rest
        .iter()
        .find(|l| l.contains(" frames, "))
        .unwrap_or_else(|| panic!("no counters in {rest:?}"));
    assert!(
        counters.contains("600 frames, 0 answered again")
            && counters.contains("0 bad packets, 0 ArduPilot restarts, 600 replies")
            && counters.contains("released at 1.000 s, mission start 11.000 s"),
        "{counters}"
    );

    let text = std::fs::read_to_string(&track).expect("track");
    let rows: Vec<Vec<&str>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    // t_s, ..., rudder_deg (9), sail_deg (10), ..., phase (15); a row every 0.5 s.
    let times: Vec<&str> = rows.iter().map(|r| r[0]).collect();
    assert_eq!(
        times,
        ["0.005", "0.505", "1.005", "1.505", "2.005", "2.505"]
    );
    let phases: Vec<&str> = rows.iter().map(|r| r[15]).collect();
    assert_eq!(
        phases,
        ["held", "held", "launch", "launch", "launch", "launch"]
    );
    assert_eq!((rows[3][9], rows[3][10]), ("0.00", "0.00"));
    assert_eq!(
        (rows[4][9], rows[4][10]),
        ("35.00", "45.00"),
        "the servo map"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn json_flags_are_checked() {
    for (args, expect) in [
        (vec!["--track", "x.csv"], "--json"),
        (vec!["--json", "127.0.0.1:0", "--lockstep"], "--lockstep"),
        (vec!["--json", "nonsense"], "--json"),
        (vec!["--json", "127.0.0.1:0", "--duration=-1"], "--duration"),
        (
            vec!["--json", "127.0.0.1:0", "--boat", "boats/nonexistent.toml"],
            "nonexistent",
        ),
    ] {
        let out = sailmpc()
            .arg("physics")
            .args(&args)
            .stdin(Stdio::null())
            .output()
            .expect("run sailmpc");
        assert!(!out.status.success(), "{args:?} accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expect), "{args:?}: {err}");
    }
}
