//! A flight controller that goes away and comes back (a reboot, a pulled cable): the companion
//! pauses control and reconnects, it never exits. `sailmpc physics` on a fixed loopback TCP port
//! is killed and started again on the same port, with the companion (both roles: serving
//! ground stations itself, and `--behind-fc`) running throughout. Every wait is bounded.

mod common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::gcs::{gather_stderr, Log, Sim};

fn sailmpc() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sailmpc"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn free_tcp_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    l.local_addr().expect("addr").port()
}

fn free_udp_port() -> u16 {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    s.local_addr().expect("addr").port()
}

fn start_sitl(port: u16) -> Sim {
    let child = sailmpc()
        .args(["physics", "--no-noise", "--speedup", "10", "--endpoint"])
        .arg(format!("tcpin:127.0.0.1:{port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start sitl");
    Sim(child)
}

/// Starts the companion with `args`, gathering its stderr lines into `log`.
fn start_companion(args: &[String], log: &Log) -> Sim {
    let mut child = sailmpc()
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start companion");
    gather_stderr(&mut child, log);
    Sim(child)
}

/// Waits until a line of `log` from index `from` on contains `needle`; its index.
fn wait_line(log: &Log, from: usize, needle: &str, within: Duration) -> usize {
    let deadline = Instant::now() + within;
    loop {
        {
            let lines = log.lock().unwrap_or_else(|p| p.into_inner());
            if let Some(i) = lines.iter().skip(from).position(|l| l.contains(needle)) {
                return from + i;
            }
            assert!(
                Instant::now() < deadline,
                "no line with {needle:?} within {within:?}; the companion said: {:?}",
                &lines[from.min(lines.len())..]
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn survives_a_flight_controller_restart(role: &[String], connected: &str) {
    let port = free_tcp_port();
    let sitl = start_sitl(port);
    let log = Log::default();
    let mut args = vec![
        "companion".to_string(),
        "--quiet".to_string(),
        "--vehicle".to_string(),
        format!("tcpout:127.0.0.1:{port}"),
    ];
    args.extend(role.iter().cloned());
    let mut companion = start_companion(&args, &log);
    let up = wait_line(&log, 0, connected, Duration::from_secs(20));
    // Let it run, then take the flight controller away.
    std::thread::sleep(Duration::from_millis(500));
    drop(sitl);
    let lost = wait_line(&log, up, "reconnecting", Duration::from_secs(20));
    // Away for a while (the companion keeps trying), then back on the same port.
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        companion.0.try_wait().expect("status").is_none(),
        "the companion exited when the flight controller went away: {:?}",
        log.lock().unwrap_or_else(|p| p.into_inner())
    );
    let _sitl = start_sitl(port);
    wait_line(&log, lost, "back", Duration::from_secs(20));
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        companion.0.try_wait().expect("status").is_none(),
        "the companion is still running after the reconnection"
    );
}

#[test]
fn behind_the_flight_controller_the_companion_reconnects() {
    survives_a_flight_controller_restart(
        &["--behind-fc".to_string()],
        "behind the flight controller",
    );
}

#[test]
fn serving_ground_stations_the_companion_reconnects() {
    let state = common::gcs::temp_dir("reconnect-gcs");
    survives_a_flight_controller_restart(
        &[
            "--gcs".to_string(),
            format!("udpout:127.0.0.1:{}", free_udp_port()),
            "--state-dir".to_string(),
            state.to_string_lossy().into_owned(),
        ],
        "vehicle link",
    );
}
