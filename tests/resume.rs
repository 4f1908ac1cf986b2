//! Killing the companion mid-mission and starting it again, as a crash or a watchdog would:
//! `sailmpc physics --speedup 20` and `sailmpc companion` as separate processes over real
//! loopback sockets, the companion SIGKILLed (the sitl left running, as a flight controller
//! would be) once mission item 2 is reached and restarted on the same state directory. It must
//! come back with the parameter set before, the same mission, armed in AUTO at item 3, and
//! finish the mission; with BOOT_RESUME=0 it comes back disarmed in HOLD. Vehicle time runs 20
//! times the wall clock; every wait is bounded. The test prints how long the boat went
//! uncommanded and its arrival times beside an uninterrupted run sailed at the same time.

mod common;

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavMissionResult, MavModeFlag, MavParamType, MavResult, MissionState,
    HEARTBEAT_DATA, MISSION_ITEM_INT_DATA, PARAM_REQUEST_READ_DATA, PARAM_SET_DATA,
};

use common::gcs::*;
use sailmpc::protocol::params::{param_id, param_name};

const SPEEDUP: &str = "20";
/// Rover's custom_mode numbers.
const AUTO: u32 = 10;
const HOLD: u32 = 4;

fn sailmpc() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sailmpc"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// `sailmpc physics` sped up on a free TCP port, and that address.
fn start_sitl() -> (Sim, String) {
    let mut child = sailmpc()
        .args(["physics", "--endpoint", "tcpin:127.0.0.1:0", "--no-noise"])
        .args(["--speedup", SPEEDUP])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start sitl");
    let stdout = child.stdout.take().expect("piped stdout");
    let sitl = Sim(child);
    let mut lines = std::io::BufReader::new(stdout).lines();
    let line = lines
        .next()
        .expect("sitl says where it serves")
        .expect("utf-8");
    let addr = line
        .split(" on ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .expect("an address")
        .to_string();
    std::thread::spawn(move || lines.for_each(drop));
    (sitl, addr)
}

/// `sailmpc companion` flying the sitl at `vehicle`, its GCS link toward `gcs_port`.
fn start_companion(vehicle: &str, gcs_port: u16, state: &Path, log: &Log) -> Sim {
    let mut child = sailmpc()
        .args([
            "companion",
            "--quiet",
            "--vehicle",
            &format!("tcpout:{vehicle}"),
        ])
        .args([
            "--gcs",
            &format!("udpout:127.0.0.1:{gcs_port}"),
            "--state-dir",
        ])
        .arg(state)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start companion");
    gather_stderr(&mut child, log);
    Sim(child)
}

/// One boat: the emulator, the companion, the ground station and where the companion keeps
/// its state.
struct Voyage {
    sitl_addr: String,
    state: PathBuf,
    companion: Option<Sim>,
    log: Log,
    c: Client,
    port: u16,
    /// Vehicle time of the AUTO command, ms.
    auto_ms: u32,
    _sitl: Sim,
}

impl Voyage {
    /// Starts the emulator and the companion, uploads the four-point mission, sets
    /// LOIT_RADIUS (and `extra`) and sets off in AUTO.
    async fn set_off(name: &str, extra: &[(&str, f32, MavParamType)]) -> Voyage {
        let (sitl, sitl_addr) = start_sitl();
        let state = temp_dir(&format!("resume-{name}"));
        let (c, port) = Client::listen().await;
        let log = Log::default();
        let companion = start_companion(&sitl_addr, port, &state, &log);
        let mut v = Voyage {
            sitl_addr,
            state,
            companion: Some(companion),
            log,
            c,
            port,
            auto_ms: 0,
            _sitl: sitl,
        };
        v.meet().await;
        assert_eq!(
            upload(&mut v.c, &four_point_items()).await,
            MavMissionResult::MAV_MISSION_ACCEPTED
        );
        let radius = MavParamType::MAV_PARAM_TYPE_REAL32;
        for &(name, value, kind) in [("LOIT_RADIUS", 30.0, radius)].iter().chain(extra) {
            assert_eq!(v.set_param(name, value, kind).await, value, "{name}");
        }
        let arm = v.c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0);
        assert_eq!(arm.await, MavResult::MAV_RESULT_ACCEPTED);
        let auto = v.c.command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, AUTO as f32);
        assert_eq!(auto.await, MavResult::MAV_RESULT_ACCEPTED);
        // Everything above may take less than one telemetry period: the clock after it.
        v.c.vehicle_ms = None;
        v.auto_ms =
            v.c.expect("ATTITUDE", |m| match m {
                MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
                _ => None,
            })
            .await;
        v
    }

    /// Waits for a HEARTBEAT of the companion, then turns off the streams nobody reads here
    /// (at 20x they would be hundreds of datagrams a second) and returns that HEARTBEAT.
    async fn meet(&mut self) -> HEARTBEAT_DATA {
        let hb = self
            .c
            .expect("HEARTBEAT", |m| match m {
                MavMessage::HEARTBEAT(h) => Some(h.clone()),
                _ => None,
            })
            .await;
        self.c.send(&gcs_heartbeat()).await;
        for id in [1.0, 33.0, 62.0, 74.0, 168.0] {
            let off = self
                .c
                .command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, id, -1.0);
            assert_eq!(off.await, MavResult::MAV_RESULT_ACCEPTED);
        }
        hb
    }

    async fn set_param(&mut self, name: &str, value: f32, kind: MavParamType) -> f32 {
        self.c
            .send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value: value,
                target_system: 1,
                target_component: 1,
                param_id: param_id(name),
                param_type: kind,
            }))
            .await;
        self.param_value(name).await
    }

    async fn read_param(&mut self, name: &str) -> f32 {
        self.c
            .send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index: -1,
                target_system: 1,
                target_component: 1,
                param_id: param_id(name),
            }))
            .await;
        self.param_value(name).await
    }

    async fn param_value(&mut self, name: &str) -> f32 {
        self.c
            .expect("PARAM_VALUE", |m| match m {
                MavMessage::PARAM_VALUE(p) if param_name(&p.param_id) == Some(name) => {
                    Some(p.param_value)
                }
                _ => None,
            })
            .await
    }

    /// Sails on until item `seq` is reached, within `wall`.
    async fn until_reached(&mut self, seq: u16, wall: Duration) {
        let until = Instant::now() + wall;
        while !self.c.reached.iter().any(|&(s, _)| s == seq) {
            assert!(
                Instant::now() < until,
                "item {seq} not reached; reached {:?}",
                self.c.reached
            );
            if self.c.recv(Duration::from_secs(1)).await.is_none() {
                self.c.send(&gcs_heartbeat()).await;
            }
        }
    }

    /// SIGKILLs the companion and reads away what it had sent, so that whatever arrives next
    /// comes from the restarted one; returns when it was killed.
    async fn kill(&mut self) -> Instant {
        let mut companion = self.companion.take().expect("running");
        companion.0.kill().expect("SIGKILL");
        let killed = Instant::now();
        let _ = companion.0.wait();
        let until = Instant::now() + Duration::from_secs(5);
        while Instant::now() < until && self.c.recv(Duration::from_millis(50)).await.is_some() {}
        killed
    }

    /// Starts the companion again on the same state directory and GCS port.
    fn restart(&mut self) {
        let companion = start_companion(&self.sitl_addr, self.port, &self.state, &self.log);
        self.companion = Some(companion);
    }

    /// Arrival times after the AUTO command, s.
    fn arrivals(&self) -> Vec<(u16, f64)> {
        self.c
            .reached
            .iter()
            .map(|&(s, t)| (s, ms_between(self.auto_ms, t.unwrap_or(0))))
            .collect()
    }

    fn stderr(&self) -> String {
        self.log
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .join("\n")
    }
}

/// The emulator's servo outputs as a second client of it sees them: (wall instant, vehicle
/// time in ms, rudder pulse, sail pulse). It only listens, so the sitl treats it as a ground
/// station and the companion is not disturbed.
type Servos = Arc<Mutex<Vec<(Instant, u32, u16, u16)>>>;

async fn watch_servos(sitl_addr: &str) -> (Servos, tokio::task::JoinHandle<()>) {
    let mut vehicle = common::Client::connect(sitl_addr.parse().expect("address")).await;
    let seen = Servos::default();
    let into = seen.clone();
    let task = tokio::spawn(async move {
        loop {
            if let (_, MavMessage::SERVO_OUTPUT_RAW(s)) = vehicle.recv().await {
                let sample = (
                    Instant::now(),
                    s.time_usec / 1000,
                    s.servo1_raw,
                    s.servo4_raw,
                );
                into.lock().unwrap_or_else(|p| p.into_inner()).push(sample);
            }
        }
    });
    (seen, task)
}

/// Seconds from vehicle time `from` to `to`, both ms.
fn ms_between(from: u32, to: u32) -> f64 {
    (i64::from(to) - i64::from(from)) as f64 / 1000.0
}

fn armed(hb: &HEARTBEAT_DATA) -> bool {
    hb.base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
}

fn mission_key(items: &[MISSION_ITEM_INT_DATA]) -> Vec<(u16, i32, i32, u16, u8, u32, u32)> {
    items
        .iter()
        .map(|i| {
            let (cmd, frame) = (i.command as u16, i.frame as u8);
            (
                i.seq,
                i.x,
                i.y,
                cmd,
                frame,
                i.param1.to_bits(),
                i.param2.to_bits(),
            )
        })
        .collect()
}

/// What the restarted companion says first: its STATUSTEXTs, HEARTBEAT and MISSION_CURRENT,
/// and (when it commands) the first SERVO_OUTPUT_RAW, each with when it arrived.
#[derive(Default)]
struct Comeback {
    texts: Vec<String>,
    heartbeat: Option<HEARTBEAT_DATA>,
    current: Option<u16>,
    servo: Option<(Instant, u32)>,
}

async fn comeback(c: &mut Client, want_servo: bool) -> Comeback {
    let mut back = Comeback::default();
    let until = Instant::now() + Duration::from_secs(20);
    while back.heartbeat.is_none() || back.current.is_none() || (want_servo && back.servo.is_none())
    {
        assert!(Instant::now() < until, "no comeback: {:?}", back.texts);
        match c.recv(Duration::from_secs(1)).await {
            Some(MavMessage::STATUSTEXT(t)) => {
                back.texts.push(t.text.to_str().unwrap_or("").to_string())
            }
            Some(MavMessage::HEARTBEAT(h)) if back.heartbeat.is_none() => {
                back.heartbeat = Some(h);
                c.send(&gcs_heartbeat()).await;
            }
            Some(MavMessage::MISSION_CURRENT(m)) if back.current.is_none() => {
                back.current = Some(m.seq)
            }
            Some(MavMessage::SERVO_OUTPUT_RAW(s)) if back.servo.is_none() => {
                back.servo = Some((Instant::now(), s.time_usec / 1000))
            }
            _ => {}
        }
    }
    back
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_companion_comes_back_armed_in_auto_and_finishes_the_mission() {
    let sail = Duration::from_secs(60);
    // The uninterrupted run sails at the same time, under the same load, for comparison.
    let baseline = async {
        let mut v = Voyage::set_off("baseline", &[]).await;
        v.until_reached(4, sail).await;
        v.arrivals()
    };
    let interrupted = async {
        let mut v = Voyage::set_off("killed", &[]).await;
        let uploaded = four_point_items();
        let (servos, watcher) = watch_servos(&v.sitl_addr).await;
        v.until_reached(2, sail).await;
        let killed = v.kill().await;
        let restarted = Instant::now();
        v.restart();
        let back = comeback(&mut v.c, true).await;
        let hb = back.heartbeat.expect("HEARTBEAT");
        assert!(armed(&hb), "comes back armed: {hb:?}");
        assert_eq!(hb.custom_mode, AUTO, "comes back in AUTO");
        assert_eq!(
            back.current,
            Some(3),
            "MISSION_CURRENT names the item it was on"
        );
        assert!(
            back.texts
                .iter()
                .any(|t| t == "Resumed AUTO at item 3 after restart"),
            "{:?}",
            back.texts
        );
        assert_eq!(v.read_param("LOIT_RADIUS").await, 30.0, "the parameter set");
        let back_items = download(&mut v.c).await;
        assert_eq!(mission_key(&back_items), mission_key(&uploaded));
        v.until_reached(4, sail).await;
        let complete = v.c.expect("MISSION_CURRENT complete", |m| match m {
            MavMessage::MISSION_CURRENT(m) => {
                (m.mission_state == MissionState::MISSION_STATE_COMPLETE).then_some(m.seq)
            }
            _ => None,
        });
        assert_eq!(complete.await, 4);
        watcher.abort();
        let stderr = v.stderr();
        assert!(
            stderr.contains("sailmpc: Resumed AUTO at item 3 after restart"),
            "{stderr}"
        );
        let reached: Vec<u16> = v.c.reached.iter().map(|r| r.0).collect();
        assert_eq!(reached, vec![1, 2, 3, 4]);

        // The boat went uncommanded from the kill until the emulator's servos moved again.
        let samples = servos.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let last_before = |t: Instant, what: &str| {
            let sample = samples.iter().rev().find(|s| s.0 <= t).copied();
            sample.unwrap_or_else(|| panic!("no servo outputs before the {what}"))
        };
        let before = last_before(killed, "kill");
        // What the servos held while nobody commanded them (a servo still slewing at the kill
        // has arrived by then).
        let held = last_before(restarted, "restart");
        let moved = samples
            .iter()
            .find(|s| s.0 > restarted && (s.2, s.3) != (held.2, held.3))
            .copied()
            .expect("the servos moved after the restart");
        let (gcs_seen, gcs_ms) = back.servo.expect("SERVO_OUTPUT_RAW");
        (
            v.arrivals(),
            before,
            held,
            moved,
            restarted,
            (gcs_seen, gcs_ms),
        )
    };
    let (base, (resumed, before, held, moved, restarted, (gcs_seen, gcs_ms))) =
        tokio::join!(baseline, interrupted);
    println!(
        "restart -> servos moving again: {:.3} s wall, {:.1} s vehicle; the GCS saw the first \
         SERVO_OUTPUT_RAW {:.3} s wall after the restart (vehicle {:.1} s); uncommanded from the \
         kill at {:.1} s to {:.1} s: {:.1} s of vehicle time (the test waits 50 ms wall between \
         kill and restart)",
        (moved.0 - restarted).as_secs_f64(),
        ms_between(held.1, moved.1),
        (gcs_seen - restarted).as_secs_f64(),
        f64::from(gcs_ms) / 1000.0,
        f64::from(before.1) / 1000.0,
        f64::from(moved.1) / 1000.0,
        ms_between(before.1, moved.1),
    );
    // Each run drifted for its own set-up time before AUTO, so the legs after the kill compare.
    let leg = |a: &[(u16, f64)]| a.get(3).zip(a.get(1)).map(|(iv, ii)| iv.1 - ii.1);
    println!(
        "arrivals after AUTO, s: uninterrupted {base:?}; killed after #2 {resumed:?}; \
         #2 -> #4 took {:.1} s uninterrupted, {:.1} s with the kill",
        leg(&base).unwrap_or(f64::NAN),
        leg(&resumed).unwrap_or(f64::NAN),
    );
    assert_eq!(base.len(), 4, "the uninterrupted run finished: {base:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_boot_resume_0_a_killed_companion_comes_back_disarmed_in_hold() {
    let int = MavParamType::MAV_PARAM_TYPE_INT32;
    let mut v = Voyage::set_off("no-resume", &[("BOOT_RESUME", 0.0, int)]).await;
    v.until_reached(1, Duration::from_secs(60)).await;
    v.kill().await;
    v.restart();
    let back = comeback(&mut v.c, false).await;
    let hb = back.heartbeat.expect("HEARTBEAT");
    assert!(!armed(&hb), "comes back disarmed: {hb:?}");
    assert_eq!(hb.custom_mode, HOLD);
    let said = "Not resuming AUTO at item 2: BOOT_RESUME is 0";
    if !back.texts.iter().any(|t| t == said) {
        let why = v.c.expect("the STATUSTEXT saying why", |m| match m {
            MavMessage::STATUSTEXT(t) => t.text.to_str().ok().filter(|t| *t == said).map(drop),
            _ => None,
        });
        why.await;
    }
    assert_eq!(v.read_param("BOOT_RESUME").await, 0.0);
    assert_eq!(v.read_param("LOIT_RADIUS").await, 30.0);
    assert_eq!(download(&mut v.c).await.len(), 5, "the mission is kept");
    // Disarmed: no servo commands, so no SERVO_OUTPUT_RAW, for 2 s of wall time (40 s of boat).
    let until = Instant::now() + Duration::from_secs(2);
    while Instant::now() < until {
        let m = v.c.recv(Duration::from_millis(200)).await;
        assert!(
            !matches!(m, Some(MavMessage::SERVO_OUTPUT_RAW(_))),
            "commands while disarmed"
        );
    }
    let stderr = v.stderr();
    assert!(
        stderr.contains(&format!("sailmpc: {said}; starting disarmed in HOLD")),
        "{stderr}"
    );
}
