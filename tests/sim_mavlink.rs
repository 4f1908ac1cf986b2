//! `sailmpc sim` end to end over real MAVLink: a ground-station client of our own, on UDP,
//! uploads the four-point mission, arms, switches to AUTO and sees every waypoint reached and
//! the mission complete; and an unattended lockstep run reaches the waypoints at the times
//! the in-process experiment does.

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

/// Starts `sailmpc sim` in lockstep with the GCS link on a port the OS picks, and returns it
/// with that port (read from the line the program prints on stdout).
fn start_sim(out: &std::path::Path, state: &std::path::Path) -> (Sim, u16) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sailmpc"))
        .args([
            "sim",
            "--lockstep",
            "--quiet",
            "--no-noise",
            "--duration",
            "1000000",
        ])
        .args(["--gcs", "udpin:127.0.0.1:0", "--out"])
        .arg(out)
        .arg("--state-dir")
        .arg(state)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start sim");
    let stdout = child.stdout.take().expect("piped stdout");
    let sim = Sim(child);
    let mut lines = std::io::BufRead::lines(std::io::BufReader::new(stdout));
    let port = loop {
        let line = lines
            .next()
            .expect("sim printed its GCS port")
            .expect("utf-8 stdout");
        if let Some(addr) = line.strip_prefix("sailmpc: GCS link on ") {
            break addr
                .rsplit(':')
                .next()
                .and_then(|p| p.parse().ok())
                .expect("a port");
        }
    };
    // Keep draining stdout so the child never blocks on a full pipe.
    std::thread::spawn(move || lines.for_each(drop));
    (sim, port)
}

/// Turns off the streams this test does not read: in lockstep the sim runs hundreds of times
/// faster than real time, and a flood of telemetry over loopback UDP can overflow the test's
/// socket buffer and lose the few messages it waits for (a real GCS on a radio link does the
/// same with SET_MESSAGE_INTERVAL).
async fn quiet_streams(c: &mut Client) {
    for id in [1.0, 30.0, 33.0, 36.0, 74.0, 168.0, 251.0] {
        let result = c
            .command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, id, -1.0)
            .await;
        assert_eq!(result, MavResult::MAV_RESULT_ACCEPTED);
    }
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
    let (_sim, port) = start_sim(&temp_dir("gcs"), &temp_dir("gcs-state"));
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
    quiet_streams(&mut c).await;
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
            // While the client set up, the disarmed boat drifted for about as long as that
            // took in wall time (lockstep keeps the wall clock while disarmed).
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
    // The experiment's per-leg maximum is about the 10 m acceptance radius: a new leg starts at
    // the waypoint just reached, up to 10 m from where the boat switched.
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

async fn greet(c: &mut Client) {
    let started = Instant::now();
    loop {
        assert!(started.elapsed() < DEADLINE, "no HEARTBEAT from the sim");
        c.send(&gcs_heartbeat()).await;
        if let Some(MavMessage::HEARTBEAT(_)) = c.recv(Duration::from_millis(300)).await {
            return;
        }
    }
}

async fn download(c: &mut Client) -> Vec<MISSION_ITEM_INT_DATA> {
    use mavlink::dialects::ardupilotmega::{MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA};
    c.send(&MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        },
    ))
    .await;
    let count = c
        .expect("MISSION_COUNT", |m| match m {
            MavMessage::MISSION_COUNT(n) => Some(n.count),
            _ => None,
        })
        .await;
    let mut items = Vec::new();
    for seq in 0..count {
        c.send(&MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }))
        .await;
        items.push(
            c.expect("MISSION_ITEM_INT", |m| match m {
                MavMessage::MISSION_ITEM_INT(i) if i.seq == seq => Some(i.clone()),
                _ => None,
            })
            .await,
        );
    }
    items
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_uploaded_mission_survives_a_restart() {
    let (out, state) = (temp_dir("restart-out"), temp_dir("restart-state"));
    let items: Vec<_> = four_point_items().into_iter().take(3).collect();
    {
        let (_sim, port) = start_sim(&out, &state);
        let mut c = Client::connect(port).await;
        greet(&mut c).await;
        c.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: items.len() as u16,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }))
        .await;
        loop {
            match c.recv(Duration::from_secs(5)).await {
                Some(MavMessage::MISSION_REQUEST_INT(r)) => {
                    c.send(&MavMessage::MISSION_ITEM_INT(
                        items[usize::from(r.seq)].clone(),
                    ))
                    .await
                }
                Some(MavMessage::MISSION_ACK(a)) => {
                    assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
                    break;
                }
                Some(_) => {}
                None => panic!("upload stalled"),
            }
        }
    } // the sim is killed here, as a power cut would
    let (_sim, port) = start_sim(&out, &state);
    let mut c = Client::connect(port).await;
    greet(&mut c).await;
    let back = download(&mut c).await;
    let key = |i: &MISSION_ITEM_INT_DATA| (i.seq, i.x, i.y, i.command, i.param2.to_bits());
    assert_eq!(
        back.iter().map(key).collect::<Vec<_>>(),
        items.iter().map(key).collect::<Vec<_>>()
    );
}
