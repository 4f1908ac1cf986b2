//! `sailmpc sim` end to end over real MAVLink: a ground-station client of our own, on UDP,
//! uploads the four-point mission, arms, switches to AUTO and sees every waypoint reached and
//! the mission complete; and an unattended lockstep run reaches the waypoints at the times
//! the in-process experiment does.

use std::net::UdpSocket as StdUdp;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType, MavModeFlag,
    MavResult, MavState, MavType, MissionState, COMMAND_LONG_DATA, HEARTBEAT_DATA,
    MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA,
};
use tokio::net::UdpSocket;

use sailmpc::guidance::geo::{to_deg_e7, GeoOrigin};
use sailmpc::link::{Decoder, Framer};

/// Bound on the whole conversation; the mission itself takes well under a second.
const DEADLINE: Duration = Duration::from_secs(90);

struct Sim(Child);

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_udp_port() -> u16 {
    StdUdp::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("sailmpc-sim-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

struct Client {
    socket: UdpSocket,
    framer: Framer,
    decoder: Decoder,
    buf: Vec<u8>,
}

impl Client {
    async fn connect(port: u16) -> Client {
        let socket = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        socket.connect(("127.0.0.1", port)).await.expect("connect");
        Client {
            socket,
            framer: Framer::new(255, 190),
            decoder: Decoder::new(),
            buf: vec![0; 65536],
        }
    }

    async fn send(&mut self, msg: &MavMessage) {
        let bytes = self.framer.frame(msg);
        // The sim may not be listening yet during start-up; the caller retries.
        let _ = self.socket.send(&bytes).await;
    }

    /// The next message from the vehicle (1, 1), or None after `wait`.
    async fn recv(&mut self, wait: Duration) -> Option<MavMessage> {
        let until = Instant::now() + wait;
        loop {
            if let Some((h, m)) = self.decoder.next_message() {
                if h.system_id == 1 && h.component_id == 1 {
                    return Some(m);
                }
                continue;
            }
            let left = until.checked_duration_since(Instant::now())?;
            match tokio::time::timeout(left, self.socket.recv(&mut self.buf)).await {
                Ok(Ok(n)) => self.decoder.push(&self.buf[..n]),
                _ => return None,
            }
        }
    }

    /// Waits for a message `pick` accepts.
    async fn expect<T>(&mut self, what: &str, mut pick: impl FnMut(&MavMessage) -> Option<T>) -> T {
        let until = Instant::now() + Duration::from_secs(20);
        while Instant::now() < until {
            if let Some(m) = self.recv(Duration::from_secs(1)).await {
                if let Some(t) = pick(&m) {
                    return t;
                }
            }
        }
        panic!("no {what} within 20 s");
    }

    async fn command(&mut self, command: MavCmd, p1: f32, p2: f32) -> MavResult {
        let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p1,
            param2: p2,
            command,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        });
        self.send(&msg).await;
        self.expect("COMMAND_ACK", |m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == command => Some(a.result),
            _ => None,
        })
        .await
    }
}

fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// The four-point mission as MISSION_ITEM_INTs, home first (the scenario's home and waypoints).
fn four_point_items() -> Vec<MISSION_ITEM_INT_DATA> {
    let home = GeoOrigin::from_degrees(36.0664, 120.37);
    [
        (0.0, 0.0),
        (100.0, 100.0),
        (200.0, 0.0),
        (100.0, -100.0),
        (0.0, 0.0),
    ]
    .iter()
    .enumerate()
    .map(|(seq, &(n, e))| {
        let (lat, lon) = home.to_global(n, e);
        MISSION_ITEM_INT_DATA {
            seq: seq as u16,
            x: to_deg_e7(lat),
            y: to_deg_e7(lon),
            param2: 10.0,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            target_system: 1,
            target_component: 1,
            autocontinue: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..Default::default()
        }
    })
    .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ground_station_uploads_arms_and_the_mission_completes() {
    let port = free_udp_port();
    let out = temp_dir("gcs");
    let child = Command::new(env!("CARGO_BIN_EXE_sailmpc"))
        .args([
            "sim",
            "--lockstep",
            "--quiet",
            "--no-noise",
            "--duration",
            "3000",
            "--gcs",
        ])
        .arg(format!("udpin:127.0.0.1:{port}"))
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start sim");
    let _sim = Sim(child);
    let started = Instant::now();
    let mut c = Client::connect(port).await;

    // Heartbeat identity: component 1, a surface boat flying ArduPilot.
    let hb = loop {
        assert!(started.elapsed() < DEADLINE, "no HEARTBEAT from the sim");
        c.send(&gcs_heartbeat()).await;
        if let Some(MavMessage::HEARTBEAT(h)) = c.recv(Duration::from_millis(300)).await {
            break h;
        }
    };
    assert_eq!(
        (hb.mavtype, hb.autopilot),
        (
            MavType::MAV_TYPE_SURFACE_BOAT,
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
        )
    );

    // Upload: MISSION_COUNT, answer each MISSION_REQUEST_INT, then the ACK.
    let items = four_point_items();
    c.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: items.len() as u16,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    }))
    .await;
    let result = loop {
        assert!(started.elapsed() < DEADLINE, "upload did not finish");
        match c.recv(Duration::from_secs(5)).await {
            Some(MavMessage::MISSION_REQUEST_INT(r)) => {
                let item = items[usize::from(r.seq)].clone();
                c.send(&MavMessage::MISSION_ITEM_INT(item)).await;
            }
            Some(MavMessage::MISSION_ACK(a)) => break a.mavtype,
            _ => {}
        }
    };
    assert_eq!(result, MavMissionResult::MAV_MISSION_ACCEPTED);

    assert_eq!(
        c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)
            .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        c.command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 10.0).await,
        MavResult::MAV_RESULT_ACCEPTED
    );

    let (mut reached, mut max_xtrack) = (Vec::new(), 0.0f32);
    loop {
        assert!(
            started.elapsed() < DEADLINE,
            "mission did not complete; reached {reached:?}"
        );
        match c.recv(Duration::from_secs(5)).await {
            Some(MavMessage::MISSION_ITEM_REACHED(r)) => reached.push(r.seq),
            Some(MavMessage::NAV_CONTROLLER_OUTPUT(n)) => {
                max_xtrack = max_xtrack.max(n.xtrack_error.abs())
            }
            Some(MavMessage::MISSION_CURRENT(m))
                if m.mission_state == MissionState::MISSION_STATE_COMPLETE =>
            {
                break
            }
            Some(_) => {}
            None => c.send(&gcs_heartbeat()).await,
        }
    }
    println!("reached {reached:?}; largest cross-track error reported {max_xtrack:.2} m");
    assert_eq!(reached, vec![1, 2, 3, 4]);
    // The boat drifted while the client set up, then sailed the legs; the experiment's per-leg
    // maximum is the 10 m acceptance radius (a new leg starts at the waypoint just reached).
    assert!(max_xtrack < 15.0, "cross-track {max_xtrack} m");
}

#[test]
fn an_unattended_lockstep_run_matches_the_in_process_experiment() {
    let out = temp_dir("auto");
    let o = Command::new(env!("CARGO_BIN_EXE_sailmpc"))
        .args([
            "sim",
            "--auto",
            "--lockstep",
            "--quiet",
            "--no-noise",
            "--gcs",
            "udpout:127.0.0.1:9",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("run sim");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    println!("{stdout}");
    let times: Vec<f64> = stdout
        .split('#')
        .skip(1)
        .filter_map(|s| s.split_whitespace().nth(1)?.parse().ok())
        .collect();
    let scenario =
        sailmpc::scenario::Scenario::from_file("sitl/four_point.toml".as_ref()).expect("scenario");
    let runs = sailmpc::experiment::four_point(
        &scenario,
        &[sailmpc::control::ControllerKind::Collaborative],
        &sailmpc::default_params(),
        &|_| {},
    );
    let expected = &runs[0].metrics.arrival_s;
    assert_eq!(times.len(), 4, "{stdout}");
    for (got, want) in times.iter().zip(expected) {
        assert!(
            (got - want).abs() <= 0.5,
            "arrivals over MAVLink {times:?}, in process {expected:?}"
        );
    }
    for f in ["sim.tlog", "track.csv", "summary.md", "track.svg"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
}
