//! `sailmpc companion --behind-fc --tlog`: the companion logs its link to the flight controller,
//! both ways, as a `.tlog` pymavlink and `sailmpc identify` read (issue 15: a log "as the
//! companion records it"). Here the flight controller is `sim --no-companion`'s, at a speed-up,
//! and the companion joins it over real UDP for a bounded run.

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

#[test]
fn the_companion_logs_its_link_to_the_flight_controller() {
    let dir = std::env::temp_dir().join(format!("sailmpc-companion-tlog-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (_fc, port) = flight_controller(&dir, 20);
    let tlog = dir.join("companion.tlog");
    // 150 s of vehicle time at 20x: the companion takes over on the first leg and sails past
    // the first mark.
    let mut companion = Command::new(env!("CARGO_BIN_EXE_sailmpc"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["companion", "--behind-fc", "--duration", "150"])
        .arg("--vehicle")
        .arg(format!("udpout:127.0.0.1:{port}"))
        .arg("--tlog")
        .arg(&tlog)
        .arg("--state-dir")
        .arg(dir.join("state"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the companion");
    let start = Instant::now();
    let status = loop {
        if let Some(s) = companion.try_wait().expect("companion status") {
            break s;
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = companion.kill();
            panic!("the companion did not stop after its 150 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "companion: {status}");

    let bytes = std::fs::read(&tlog).expect("the tlog was written");
    // Every record: 8 bytes of time, then one frame; both directions are there.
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
