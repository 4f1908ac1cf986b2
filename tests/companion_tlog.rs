//! `sailmpc companion --behind-fc --tlog`: the companion logs its link to the flight controller,
//! both ways, as a `.tlog` pymavlink and `sailmpc identify` read (issue 15: a log "as the
//! companion records it"). Here the flight controller is `sim --no-companion`'s, at a speed-up,
//! and the companion joins it over real UDP for a bounded run. The log holds at most
//! LOG_FILE_MAX_MB: past it the companion says so once and sails on.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage};
use sailmpc::identify::parse_tlog;
use sailmpc::link::Decoder;

/// Kills the child when the test ends, however it ends.
struct Running(Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `sim --no-companion --auto` at `speedup` and returns it with its companion port.
fn flight_controller(dir: &Path, speedup: u32) -> (Running, u16) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sailmpc"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["sim", "--quiet", "--no-companion", "--auto"])
        .args(["--gcs", "udpin:127.0.0.1:0"])
        .args(["--companion-port", "udpin:127.0.0.1:0"])
        .args(["--speedup", &speedup.to_string()])
        .arg("--out")
        .arg(dir.join("sim"))
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start sim");
    let out = child.stdout.take().expect("sim's stdout");
    let running = Running(child);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if let Some(port) = line
                .split("companion port on 127.0.0.1:")
                .nth(1)
                .and_then(|p| p.trim().parse::<u16>().ok())
            {
                let _ = tx.send(port);
            }
        }
    });
    let port = rx
        .recv_timeout(Duration::from_secs(20))
        .expect("sim says its companion port");
    (running, port)
}

/// Runs `companion --behind-fc --duration 150 --tlog dir/companion.tlog` with `extra`
/// arguments against the flight controller on `port`, within a minute; its exit status, stdout
/// and stderr.
fn companion(dir: &Path, port: u16, extra: &[&str]) -> std::process::Output {
    // 150 s of vehicle time at 20x: the companion takes over on the first leg and sails past
    // the first mark.
    let mut companion = Command::new(env!("CARGO_BIN_EXE_sailmpc"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["companion", "--behind-fc", "--duration", "150"])
        .arg("--vehicle")
        .arg(format!("udpout:127.0.0.1:{port}"))
        .arg("--tlog")
        .arg(dir.join("companion.tlog"))
        .arg("--state-dir")
        .arg(dir.join("state"))
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the companion");
    // Its pipes hold what 150 s of it print: it exits before they could fill.
    let start = Instant::now();
    loop {
        if companion.try_wait().expect("companion status").is_some() {
            return companion.wait_with_output().expect("its output");
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = companion.kill();
            panic!("the companion did not stop after its 150 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Counts per kind of the tlog's records (ATTITUDE from the flight controller, the
/// companion's servo commands and NAMED_VALUE_FLOATs), checking that each record is 8 bytes
/// of time then one whole frame, in time order, to the file's last byte.
fn records(bytes: &[u8]) -> (u32, u32, u32) {
    let (mut from_fc, mut servo_commands, mut named_floats, mut last_us) = (0, 0, 0, 0u64);
    let mut at = 0;
    while at < bytes.len() {
        let us = u64::from_be_bytes(bytes[at..at + 8].try_into().expect("8 bytes"));
        assert!(us >= last_us, "record times go back at byte {at}");
        last_us = us;
        let mut d = Decoder::new();
        d.push(&bytes[at + 8..]);
        let (header, msg, frame) = d
            .next_message_with_bytes()
            .expect("a frame follows each time stamp");
        assert_eq!(
            &bytes[at + 8..at + 8 + frame.len()],
            &frame[..],
            "record at {at}"
        );
        at += 8 + frame.len();
        match (header.component_id, &msg) {
            (1, MavMessage::ATTITUDE(_)) => from_fc += 1,
            (191, MavMessage::COMMAND_LONG(c)) if c.command == MavCmd::MAV_CMD_USER_1 => {
                servo_commands += 1
            }
            (191, MavMessage::NAMED_VALUE_FLOAT(_)) => named_floats += 1,
            _ => {}
        }
    }
    (from_fc, servo_commands, named_floats)
}

#[test]
fn the_companion_logs_its_link_to_the_flight_controller() {
    let dir = std::env::temp_dir().join(format!("sailmpc-companion-tlog-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (_fc, port) = flight_controller(&dir, 20);
    let o = companion(&dir, port, &[]);
    assert!(o.status.success(), "companion: {}", o.status);
    let bytes = std::fs::read(dir.join("companion.tlog")).expect("the tlog was written");
    // Both directions are there.
    let (from_fc, servo_commands, named_floats) = records(&bytes);
    assert!(
        from_fc > 500,
        "{from_fc} ATTITUDE from the flight controller"
    );
    assert!(servo_commands > 100, "{servo_commands} servo commands");
    assert!(named_floats > 100, "{named_floats} SmpcRud / SmpcSail");
    // identify reads it as a log of the boat (the fit itself is tests/identify_sim.rs').
    let log = parse_tlog(&bytes).expect("identify reads the companion's tlog");
    assert!(log.samples.len() > 100, "{} samples", log.samples.len());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_companions_tlog_stops_at_log_file_max_mb_and_the_companion_sails_on() {
    let dir =
        std::env::temp_dir().join(format!("sailmpc-companion-tlog-cap-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (fc, port) = flight_controller(&dir, 20);
    let o = companion(&dir, port, &["--set", "LOG_FILE_MAX_MB=0.01"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "companion: {} {stderr}", o.status);
    let bytes = std::fs::read(dir.join("companion.tlog")).expect("the tlog was written");
    let bound = (0.01f32 as f64 * 1024.0 * 1024.0) as usize;
    assert!(
        bytes.len() <= bound && bytes.len() > bound / 2,
        "{} bytes, bound {bound}",
        bytes.len()
    );
    // Whole records to the last byte: the walk ends exactly at the end.
    let _ = records(&bytes);
    assert_eq!(
        stderr
            .matches("companion.tlog reached LOG_FILE_MAX_MB (0.01 MB)")
            .count(),
        1,
        "{stderr}"
    );
    // The log filled in its first seconds; the companion commanded on to the end of its 150 s.
    let stdout = String::from_utf8_lossy(&o.stdout);
    let commanded: u32 = stdout
        .split("commanded ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no summary: {stdout}"));
    assert!(commanded > 200, "{stdout}");
    // The ground stations heard it through the flight controller (its tlog has their view).
    drop(fc);
    let sim_tlog = std::fs::read(dir.join("sim/sim.tlog")).expect("the sim's tlog");
    let said = b"Log full at 0.01 MB: companion.tlog stopped";
    assert!(
        sim_tlog.windows(said.len()).any(|w| w == said),
        "no STATUSTEXT in the flight controller's tlog"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
