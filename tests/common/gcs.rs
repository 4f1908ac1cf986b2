//! A ground-station client of our own over loopback UDP, and `sailmpc sim` started on a port
//! the OS picks: what the Rust end-to-end tests drive the program with. Every wait is bounded.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType, MavModeFlag,
    MavResult, MavState, MavType, COMMAND_LONG_DATA, HEARTBEAT_DATA, MISSION_COUNT_DATA,
    MISSION_ITEM_INT_DATA,
};
use tokio::net::UdpSocket;

use sailmpc::guidance::geo::{to_deg_e7, GeoOrigin};
use sailmpc::link::{Decoder, Framer};

/// Bound on the whole conversation; the mission itself takes well under a second.
pub const DEADLINE: Duration = Duration::from_secs(90);

pub struct Sim(pub Child);

/// Lines a child process wrote on stderr, gathered by a thread.
pub type Log = std::sync::Arc<std::sync::Mutex<Vec<String>>>;

/// Starts gathering `child`'s stderr (it must be piped) into `log`.
pub fn gather_stderr(child: &mut Child, log: &Log) {
    use std::io::BufRead;
    let Some(stderr) = child.stderr.take() else {
        panic!("stderr is not piped");
    };
    let log = log.clone();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            log.lock().unwrap_or_else(|p| p.into_inner()).push(line);
        }
    });
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `sailmpc sim` in lockstep with the GCS link on a port the OS picks, and returns it
/// with that port (read from the line the program prints on stdout).
pub fn start_sim(out: &std::path::Path, state: &std::path::Path) -> (Sim, u16) {
    start_sim_with(out, state, &[])
}

/// `start_sim` with extra arguments (e.g. `--set FS_GCS_ENABLE=1`).
pub fn start_sim_with(
    out: &std::path::Path,
    state: &std::path::Path,
    extra: &[&str],
) -> (Sim, u16) {
    start_sim_timed(out, state, "--lockstep", extra)
}

/// `start_sim_with` in another time mode: `"--lockstep"` or e.g. `"--speedup=20"`.
pub fn start_sim_timed(
    out: &std::path::Path,
    state: &std::path::Path,
    time_mode: &str,
    extra: &[&str],
) -> (Sim, u16) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sailmpc"))
        .args([
            "sim",
            time_mode,
            "--quiet",
            "--no-noise",
            "--duration",
            "1000000",
        ])
        .args(["--gcs", "udpin:127.0.0.1:0", "--out"])
        .arg(out)
        .arg("--state-dir")
        .arg(state)
        .args(extra)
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
pub async fn quiet_streams(c: &mut Client) {
    for id in [1.0, 30.0, 33.0, 36.0, 74.0, 168.0] {
        let result = c
            .command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, id, -1.0)
            .await;
        assert_eq!(result, MavResult::MAV_RESULT_ACCEPTED);
    }
}

pub fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("sailmpc-sim-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

pub struct Client {
    socket: UdpSocket,
    framer: Framer,
    decoder: Decoder,
    buf: Vec<u8>,
    /// For a listening client (`--gcs udpout:` toward it): where the vehicle last sent from.
    peer: Option<std::net::SocketAddr>,
    listening: bool,
    /// The vehicle's clock as last seen in ATTITUDE or GLOBAL_POSITION_INT, ms.
    pub vehicle_ms: Option<u32>,
    /// Every MISSION_ITEM_REACHED received, whichever helper read it, with `vehicle_ms` then.
    pub reached: Vec<(u16, Option<u32>)>,
}

impl Client {
    pub async fn connect(port: u16) -> Client {
        let socket = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        socket.connect(("127.0.0.1", port)).await.expect("connect");
        Client::on(socket, false)
    }

    /// A client on a port of its own that a vehicle started with `--gcs udpout:127.0.0.1:PORT`
    /// sends to (as QGC listens on 14550); it answers whoever sent last, so a restarted vehicle,
    /// on another source port, is followed. Returns the port.
    pub async fn listen() -> (Client, u16) {
        let socket = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let port = socket.local_addr().expect("addr").port();
        (Client::on(socket, true), port)
    }

    fn on(socket: UdpSocket, listening: bool) -> Client {
        Client {
            socket,
            framer: Framer::new(255, 190),
            decoder: Decoder::new(),
            buf: vec![0; 65536],
            peer: None,
            listening,
            vehicle_ms: None,
            reached: Vec::new(),
        }
    }

    pub async fn send(&mut self, msg: &MavMessage) {
        let bytes = self.framer.frame(msg);
        // The sim may not be listening yet during start-up (or, for a listening client, not
        // heard from yet); the caller retries.
        let _ = match (self.listening, self.peer) {
            (false, _) => self.socket.send(&bytes).await,
            (true, Some(peer)) => self.socket.send_to(&bytes, peer).await,
            (true, None) => return,
        };
    }

    /// The next message from the vehicle (1, 1), or None after `wait`.
    pub async fn recv(&mut self, wait: Duration) -> Option<MavMessage> {
        let until = Instant::now() + wait;
        loop {
            if let Some((h, m)) = self.decoder.next_message() {
                if h.system_id == 1 && h.component_id == 1 {
                    match &m {
                        MavMessage::ATTITUDE(a) => self.vehicle_ms = Some(a.time_boot_ms),
                        MavMessage::GLOBAL_POSITION_INT(g) => {
                            self.vehicle_ms = Some(g.time_boot_ms)
                        }
                        MavMessage::MISSION_ITEM_REACHED(r) => {
                            self.reached.push((r.seq, self.vehicle_ms))
                        }
                        _ => {}
                    }
                    return Some(m);
                }
                continue;
            }
            let left = until.checked_duration_since(Instant::now())?;
            match tokio::time::timeout(left, self.socket.recv_from(&mut self.buf)).await {
                Ok(Ok((n, from))) => {
                    self.peer = Some(from);
                    self.decoder.push(&self.buf[..n]);
                }
                _ => return None,
            }
        }
    }

    /// Waits for a message `pick` accepts.
    pub async fn expect<T>(
        &mut self,
        what: &str,
        mut pick: impl FnMut(&MavMessage) -> Option<T>,
    ) -> T {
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

    pub async fn command(&mut self, command: MavCmd, p1: f32, p2: f32) -> MavResult {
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

pub fn gcs_heartbeat() -> MavMessage {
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
pub fn four_point_items() -> Vec<MISSION_ITEM_INT_DATA> {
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

pub async fn greet(c: &mut Client) {
    let started = Instant::now();
    loop {
        assert!(started.elapsed() < DEADLINE, "no HEARTBEAT from the sim");
        c.send(&gcs_heartbeat()).await;
        if let Some(MavMessage::HEARTBEAT(_)) = c.recv(Duration::from_millis(300)).await {
            return;
        }
    }
}

/// Uploads `items` (MISSION_COUNT, each MISSION_REQUEST_INT answered) and returns the ACK's
/// result.
pub async fn upload(c: &mut Client, items: &[MISSION_ITEM_INT_DATA]) -> MavMissionResult {
    c.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: items.len() as u16,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    }))
    .await;
    let started = Instant::now();
    loop {
        assert!(started.elapsed() < DEADLINE, "upload did not finish");
        match c.recv(Duration::from_secs(5)).await {
            Some(MavMessage::MISSION_REQUEST_INT(r)) => {
                let item = items[usize::from(r.seq)].clone();
                c.send(&MavMessage::MISSION_ITEM_INT(item)).await;
            }
            Some(MavMessage::MISSION_ACK(a)) => return a.mavtype,
            Some(_) => {}
            None => panic!("upload stalled"),
        }
    }
}

pub async fn download(c: &mut Client) -> Vec<MISSION_ITEM_INT_DATA> {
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

/// Runs `sailmpc sim --auto --lockstep` (no noise, telemetry to the discard port) with `extra`
/// arguments, writing into `out`; returns its stdout, the summary line among it.
pub fn run_unattended(out: &std::path::Path, extra: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_sailmpc"))
        .args(["sim", "--auto", "--lockstep", "--quiet", "--no-noise"])
        .args(["--gcs", "udpout:127.0.0.1:9"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .expect("run sim");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).to_string()
}
