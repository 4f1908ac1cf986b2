//! The README's commands, run as written (placeholders filled with loopback addresses, and
//! long-running ones stopped with Ctrl-C, as a user would), so the README cannot rot.

use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use sailmpc::link::Decoder;

fn sailmpc() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sailmpc"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// The main job; run from the 14550 test so that no other sim in this file sends there at the
/// same time (both use the README's default GCS link, udpout:127.0.0.1:14550).
fn the_main_job_sails_the_mission_and_writes_its_outputs() {
    // README: `cargo run --release -- sim --auto --lockstep`
    let o = sailmpc()
        .args(["sim", "--auto", "--lockstep"])
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("mission complete") && stdout.contains("#4"),
        "{stdout}"
    );
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("out/sim");
    for f in ["sim.tlog", "track.csv", "summary.md", "track.svg"] {
        assert!(out.join(f).exists(), "out/sim/{f} missing");
    }
}

/// Waits for a HEARTBEAT from system 1 component 1 on `socket`.
fn heartbeat_on(socket: &UdpSocket, within: Duration) -> bool {
    heartbeat_of(socket, 1, within)
}

/// Waits for a HEARTBEAT from system 1 component `component` on `socket`.
fn heartbeat_of(socket: &UdpSocket, component: u8, within: Duration) -> bool {
    let until = Instant::now() + within;
    let (mut buf, mut d) = (vec![0u8; 65536], Decoder::new());
    socket
        .set_read_timeout(Some(Duration::from_millis(200)))
        .expect("timeout");
    while Instant::now() < until {
        if let Ok(n) = socket.recv(&mut buf) {
            d.push(&buf[..n]);
            while let Some((h, m)) = d.next_message() {
                if h.system_id == 1
                    && h.component_id == component
                    && matches!(
                        m,
                        mavlink::dialects::ardupilotmega::MavMessage::HEARTBEAT(_)
                    )
                {
                    return true;
                }
            }
        }
    }
    false
}

fn interrupt(child: &mut std::process::Child) -> std::process::ExitStatus {
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let until = Instant::now() + Duration::from_secs(20);
    loop {
        if let Ok(Some(status)) = child.try_wait() {
            return status;
        }
        if Instant::now() > until {
            let _ = child.kill();
            panic!("Ctrl-C did not stop the program");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn the_main_job_then_sim_in_real_time_and_sped_up_reach_a_gcs_on_14550() {
    // README: `cargo run --release -- sim` and `cargo run --release -- sim --speedup 10`; a
    // ground station listens on UDP 127.0.0.1:14550.
    let gcs = UdpSocket::bind("127.0.0.1:14550").expect("UDP 14550 free for the test");
    the_main_job_sails_the_mission_and_writes_its_outputs();
    for args in [vec!["sim"], vec!["sim", "--speedup", "10"]] {
        // Drain what the sim before sent, so that only this one's heartbeats count (a stale
        // one would have the Ctrl-C sent before this process listens for it).
        gcs.set_nonblocking(true).expect("nonblocking");
        let mut buf = vec![0u8; 65536];
        while gcs.recv(&mut buf).is_ok() {}
        gcs.set_nonblocking(false).expect("blocking");
        let mut child = sailmpc()
            .args(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start");
        let heard = heartbeat_on(&gcs, Duration::from_secs(20));
        let status = interrupt(&mut child);
        assert!(heard, "{args:?}: no HEARTBEAT on 14550");
        assert!(status.success(), "{args:?}: exit {status:?} after Ctrl-C");
    }
}

#[test]
fn your_own_companion_sails_behind_sims_flight_controller() {
    // README: `cargo run --release -- sim --no-companion --speedup 5 --companion-port
    // udpin:127.0.0.1:14560` and `cargo run --release -- companion --behind-fc --vehicle
    // udpout:127.0.0.1:14560`, on a free port instead of 14560, and the GCS link on a free port
    // instead of 14550 (the main-job test's). The ground station hears the companion (1/191)
    // through the flight controller.
    let gcs = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let gcs_port = gcs.local_addr().expect("addr").port();
    let port = UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free port")
        .port();
    let state = std::env::temp_dir().join(format!("sailmpc-readme-behind-{}", std::process::id()));
    let mut sim = sailmpc()
        .args([
            "sim",
            "--no-companion",
            "--speedup",
            "5",
            "--companion-port",
        ])
        .arg(format!("udpin:127.0.0.1:{port}"))
        .args([
            "--gcs",
            &format!("udpout:127.0.0.1:{gcs_port}"),
            "--quiet",
            "--out",
        ])
        .arg(&state)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start sim");
    let mut companion = sailmpc()
        .args(["companion", "--behind-fc", "--vehicle"])
        .arg(format!("udpout:127.0.0.1:{port}"))
        .args(["--quiet", "--state-dir"])
        .arg(state.join("companion"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the companion");
    let heard = heartbeat_of(&gcs, 191, Duration::from_secs(20));
    let c = interrupt(&mut companion);
    let s = interrupt(&mut sim);
    assert!(heard, "no HEARTBEAT from 1/191 reached the ground station");
    assert!(
        c.success() && s.success(),
        "exit after Ctrl-C: {c:?}, {s:?}"
    );
}

#[test]
fn the_companion_command_drives_the_emulator() {
    // README: `sailmpc companion --vehicle tcpout:FC_HOST:5760 --gcs udpout:GCS_HOST:14550`,
    // with the emulator as the flight controller (`sailmpc physics` serves tcpin:127.0.0.1:5760
    // like ArduPilot SITL; here on a free port) and the GCS on another free UDP port.
    let mut sitl = sailmpc()
        .args(["physics", "--endpoint", "tcpin:127.0.0.1:0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start sitl");
    let mut line = String::new();
    let stdout = sitl.stdout.take().expect("stdout");
    std::io::BufRead::read_line(&mut std::io::BufReader::new(stdout), &mut line)
        .expect("sitl says where it serves");
    let addr = line
        .split(" on ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .expect("address")
        .to_string();
    let gcs = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let gcs_port = gcs.local_addr().expect("addr").port();
    // The GCS hears the companion while it runs (the datagrams wait in the socket buffer).
    let state = std::env::temp_dir().join(format!("sailmpc-readme-state-{}", std::process::id()));
    let o = sailmpc()
        .args([
            "companion",
            "--vehicle",
            &format!("tcpout:{addr}"),
            "--gcs",
            &format!("udpout:127.0.0.1:{gcs_port}"),
        ])
        .args(["--duration", "3", "--quiet", "--state-dir"])
        .arg(&state)
        .output()
        .expect("run companion");
    // README: `sailmpc companion --signing-key-file boat.key` (64 hex digits here).
    let key = state.with_extension("key");
    std::fs::write(&key, "ab".repeat(32)).expect("key file");
    let signed = sailmpc()
        .args(["companion", "--vehicle", &format!("tcpout:{addr}")])
        .args(["--gcs", &format!("udpout:127.0.0.1:{gcs_port}")])
        .args(["--duration", "2", "--quiet", "--signing-key-file"])
        .arg(&key)
        .arg("--state-dir")
        .arg(state.with_extension("signed"))
        .output()
        .expect("run companion with a key");
    let _ = sitl.kill();
    let _ = sitl.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("companion: "),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(
        heartbeat_on(&gcs, Duration::from_secs(1)),
        "the GCS heard no HEARTBEAT from the companion"
    );
    assert!(
        signed.status.success(),
        "{}",
        String::from_utf8_lossy(&signed.stderr)
    );
}

#[test]
fn the_experiment_command_regenerates_the_report() {
    // README: `cargo run --release -- experiment all --out results` (into a temporary folder).
    let out = std::env::temp_dir().join(format!("sailmpc-readme-results-{}", std::process::id()));
    let o = sailmpc()
        .args(["experiment", "all", "--out"])
        .arg(&out)
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(out.join("REPORT.md")).expect("report");
    for controller in [
        "collaborative MPC",
        "separation MPC",
        "offset-free MPC",
        "ArduPilot-style",
    ] {
        assert!(
            report.contains(controller),
            "{controller} missing from the report"
        );
    }
}

#[test]
fn the_sweep_command_regenerates_the_committed_sweep() {
    // README: `cargo run --release -- sweep --out results/sweep` (into a temporary folder).
    let out = std::env::temp_dir().join(format!("sailmpc-readme-sweep-{}", std::process::id()));
    let o = sailmpc()
        .args(["sweep", "--out"])
        .arg(&out)
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("320 runs (80 cells x 4 controllers)"),
        "{stdout}"
    );
    // The committed results are this command's output: the same rows, in the same order
    // (the numbers themselves are compared by whoever regenerates them).
    let keys = |csv: &str| -> Vec<String> {
        csv.lines()
            .map(|l| l.split(',').take(5).collect::<Vec<_>>().join(","))
            .collect()
    };
    let fresh = std::fs::read_to_string(out.join("sweep.csv")).expect("sweep.csv");
    let committed = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("results/sweep/sweep.csv"),
    )
    .expect("results/sweep/sweep.csv");
    assert_eq!(keys(&fresh), keys(&committed));
    for f in ["SWEEP.md", "polar.svg"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let _ = std::fs::remove_dir_all(&out);
}
