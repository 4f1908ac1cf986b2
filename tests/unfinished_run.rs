//! A run that cannot finish ends, through the real `sailmpc sim` binary: an unattended run of a
//! mission it cannot complete in its time (a mark dead upwind, the boat stopped head to wind in
//! a breath of air, 120 s) stops at the scenario's `duration_s`, says "mission not complete" with the item, the
//! time and why (stdout, stderr, summary.md), exits 3, and no output file passes
//! LOG_FILE_MAX_MB (set small here); a run its user drives and stops with Ctrl-C says the same
//! and exits 0. Every wait is bounded: a sim that does not end is killed and the test fails.

use std::io::Read;
use std::net::UdpSocket;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::MavMessage;
use sailmpc::link::Decoder;

/// The test's LOG_FILE_MAX_MB, and the bytes it allows (the parameter is an f32).
const BOUND_MB: &str = "0.01";
const BOUND_BYTES: u64 = (0.01f32 as f64 * 1024.0 * 1024.0) as u64;

/// The mission: one mark 300 m dead upwind of a boat stopped head to wind at 1 m/s, 120 s.
const SCENARIO: &str = r#"
name = "cannot_finish"
description = "A mark dead upwind, the boat stopped head to wind in a breath of air"
duration_s = 120.0

[initial]
heading_deg = 0.0
surge_m_s = 0.0

[wind]
segments = [{ start_s = 0.0, speed = 1.0, from_deg = 0.0 }]

[course]
waypoints = [{ north = 300.0, east = 0.0 }]
acceptance_radius_m = 10.0
"#;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sailmpc-unfinished-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// The child's stdout and stderr, read on threads so that it never blocks on a full pipe.
struct Output {
    stdout: Arc<Mutex<String>>,
    stderr: Arc<Mutex<String>>,
}

fn collect(child: &mut Child) -> Output {
    let read = |mut r: Box<dyn Read + Send>| {
        let buf = Arc::new(Mutex::new(String::new()));
        let b = buf.clone();
        std::thread::spawn(move || {
            let mut chunk = [0u8; 4096];
            while let Ok(n) = r.read(&mut chunk) {
                if n == 0 {
                    break;
                }
                b.lock()
                    .expect("buffer")
                    .push_str(&String::from_utf8_lossy(&chunk[..n]));
            }
        });
        buf
    };
    Output {
        stdout: read(Box::new(child.stdout.take().expect("piped stdout"))),
        stderr: read(Box::new(child.stderr.take().expect("piped stderr"))),
    }
}

/// Waits for the child to exit within `limit`; kills it and fails the test otherwise.
fn wait_bounded(child: &mut Child, limit: Duration, what: &str) -> std::process::ExitStatus {
    let until = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait().expect("child status") {
            return status;
        }
        if Instant::now() > until {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not end within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The STATUSTEXTs a ground station on `socket` hears, collected on a thread until `stop`.
fn listen(socket: UdpSocket, stop: Arc<Mutex<bool>>) -> std::thread::JoinHandle<Vec<String>> {
    socket
        .set_read_timeout(Some(Duration::from_millis(100)))
        .expect("timeout");
    std::thread::spawn(move || {
        let (mut buf, mut d, mut texts) = (vec![0u8; 65536], Decoder::new(), Vec::new());
        while !*stop.lock().expect("flag") {
            if let Ok(n) = socket.recv(&mut buf) {
                d.push(&buf[..n]);
                while let Some((_, m)) = d.next_message() {
                    if let MavMessage::STATUSTEXT(t) = m {
                        texts.push(t.text.to_str().unwrap_or("?").to_string());
                    }
                }
            }
        }
        texts
    })
}

/// The records of a `.tlog`: true when the file is whole records (8-byte time, one MAVLink
/// frame) from its first byte to its last.
fn whole_records(bytes: &[u8]) -> bool {
    let mut at = 0;
    while at < bytes.len() {
        let Some(f) = bytes.get(at + 8..) else {
            return false;
        };
        let len = match f.first() {
            Some(0xFD) if f.len() > 2 => {
                10 + usize::from(f[1]) + 2 + if f[2] & 1 == 1 { 13 } else { 0 }
            }
            Some(0xFE) if f.len() > 1 => 6 + usize::from(f[1]) + 2,
            _ => return false,
        };
        at += 8 + len;
    }
    at == bytes.len()
}

#[test]
fn a_mission_that_cannot_complete_ends_at_duration_s_says_why_and_keeps_its_logs_bounded() {
    let dir = temp_dir("auto");
    let scenario = dir.join("cannot_finish.toml");
    std::fs::write(&scenario, SCENARIO).expect("scenario");
    let out = dir.join("out");
    let gcs = UdpSocket::bind("127.0.0.1:0").expect("a udp port");
    let port = gcs.local_addr().expect("its address").port();
    let stop = Arc::new(Mutex::new(false));
    let heard = listen(gcs, stop.clone());
    // Paced at 30x rather than lockstep's full speed, so that the ground station's socket
    // keeps up and its STATUSTEXTs can be counted on.
    let mut child = Command::new(env!("CARGO_BIN_EXE_sailmpc"))
        .args(["sim", "--auto", "--speedup", "30", "--no-noise", "--quiet"])
        .arg("--scenario")
        .arg(&scenario)
        .args(["--gcs", &format!("udpout:127.0.0.1:{port}")])
        .args(["--set", &format!("LOG_FILE_MAX_MB={BOUND_MB}")])
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start sim");
    let output = collect(&mut child);
    let status = wait_bounded(&mut child, Duration::from_secs(90), "sim --auto");
    std::thread::sleep(Duration::from_millis(300));
    *stop.lock().expect("flag") = true;
    let texts = heard.join().expect("listener");
    let stdout = output.stdout.lock().expect("stdout").clone();
    let stderr = output.stderr.lock().expect("stderr").clone();

    assert_eq!(status.code(), Some(3), "exit status: {stderr}");
    // Where, when (the scenario's duration_s of simulated time) and why.
    let said = "mission not complete: on item 1 of 1 at 120.0 s;";
    let line = stderr
        .lines()
        .find(|l| l.starts_with(&format!("sailmpc: {said}")))
        .unwrap_or_else(|| panic!("no '{said}' on stderr: {stderr}"));
    assert!(
        line.contains("in irons") && line.ends_with("time limit reached"),
        "{line}"
    );
    let summary_line = stdout
        .lines()
        .find(|l| l.starts_with("sim: "))
        .unwrap_or_else(|| panic!("no summary line: {stdout}"));
    assert!(
        summary_line.starts_with("sim: mission not complete (on item 1 of 1 at 120.0 s;")
            && summary_line.contains("in irons")
            && summary_line.contains("; 120.0 s simulated in "),
        "{summary_line}"
    );
    let md = std::fs::read_to_string(out.join("summary.md")).expect("summary.md");
    assert!(
        md.contains("- mission: not complete: on item 1 of 1 at 120.0 s;")
            && md.contains("in irons"),
        "{md}"
    );
    let track = std::fs::read_to_string(out.join("track.csv")).expect("track.csv");

    // The bound: both files at most LOG_FILE_MAX_MB, whole records, said once each.
    let tlog = std::fs::read(out.join("sim.tlog")).expect("sim.tlog");
    assert!(
        tlog.len() as u64 <= BOUND_BYTES && tlog.len() as u64 > BOUND_BYTES / 2,
        "tlog {} bytes, bound {BOUND_BYTES}",
        tlog.len()
    );
    assert!(whole_records(&tlog), "the tlog ends on a whole record");
    assert!(
        track.len() as u64 <= BOUND_BYTES && track.ends_with('\n'),
        "track.csv {} bytes, bound {BOUND_BYTES}",
        track.len()
    );
    for file in ["sim.tlog", "track.csv"] {
        assert_eq!(
            stderr
                .matches(&format!("{file} reached LOG_FILE_MAX_MB (0.01 MB)"))
                .count(),
            1,
            "{file}: {stderr}"
        );
        assert!(
            summary_line.contains(&format!("{file} at 0.01 MB")),
            "{summary_line}"
        );
        assert!(md.contains(&format!("**log truncated**: {file}")), "{md}");
    }
    assert!(
        texts
            .iter()
            .any(|t| t == "Log full at 0.01 MB: sim.tlog stopped"),
        "the ground station is told: {texts:?}"
    );
    // Truncated, the track still starts at the start; the run went on past it to 120 s.
    let first_t: f64 = track
        .lines()
        .nth(1)
        .and_then(|l| l.split(',').next())
        .and_then(|t| t.parse().ok())
        .expect("a first row");
    assert!(first_t < 5.0, "{track}");
}

#[test]
fn a_run_its_user_stops_says_where_it_was_and_exits_zero() {
    let dir = temp_dir("attended");
    let gcs = UdpSocket::bind("127.0.0.1:0").expect("a udp port");
    let port = gcs.local_addr().expect("its address").port();
    // Without --auto nothing ends the run but its user (the scenario's duration_s does not).
    let mut child = Command::new(env!("CARGO_BIN_EXE_sailmpc"))
        .args(["sim", "--speedup", "50", "--no-noise", "--quiet"])
        .args(["--gcs", &format!("udpout:127.0.0.1:{port}")])
        .args(["--set", &format!("LOG_FILE_MAX_MB={BOUND_MB}")])
        .arg("--out")
        .arg(dir.join("out"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start sim");
    let output = collect(&mut child);
    // Past the four-point scenario's duration_s (600 s) of simulated time at 50x, and past the
    // tlog's bound: still running.
    let until = Instant::now() + Duration::from_secs(60);
    loop {
        let err = output.stderr.lock().expect("stderr").clone();
        if err.contains("sim.tlog reached LOG_FILE_MAX_MB") {
            break;
        }
        assert!(Instant::now() < until, "the tlog never filled: {err}");
        assert!(
            child.try_wait().expect("status").is_none(),
            "the sim ended by itself: {err}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_secs(13));
    assert!(
        child.try_wait().expect("status").is_none(),
        "an attended run goes on past duration_s: {}",
        output.stderr.lock().expect("stderr")
    );
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let status = wait_bounded(&mut child, Duration::from_secs(20), "sim after Ctrl-C");
    std::thread::sleep(Duration::from_millis(200));
    let stderr = output.stderr.lock().expect("stderr").clone();
    let stdout = output.stdout.lock().expect("stdout").clone();
    assert!(status.success(), "exit {status:?} after Ctrl-C: {stderr}");
    let line = stderr
        .lines()
        .find(|l| l.starts_with("sailmpc: mission not complete: on item 1 of 4 at "))
        .unwrap_or_else(|| panic!("no 'mission not complete' on stderr: {stderr}"));
    assert!(
        line.contains("mission not started (disarmed, HOLD)")
            && line.ends_with("interrupted (Ctrl-C)"),
        "{line}"
    );
    assert!(
        stdout.contains("sim: mission not complete (on item 1 of 4 at "),
        "{stdout}"
    );
    let tlog = std::fs::metadata(dir.join("out/sim.tlog")).expect("sim.tlog");
    assert!(tlog.len() <= BOUND_BYTES, "{} bytes", tlog.len());
}
