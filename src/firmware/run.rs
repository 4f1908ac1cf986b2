//! One run of the main job on ArduPilot's real firmware: the sockets and tasks around
//! [`super::gcs::GroundStation`] and the JSON physics.
//!
//! In order: a free instance number; our physics serving ArduPilot's JSON backend on its UDP
//! port, the boat held at the start; the firmware started in its own folder with the servo
//! script and the parameter files; the ground station on SERIAL0 (the firmware waits for that
//! connection before it runs), its link logged to `sim.tlog`; the companion on SERIAL1, its
//! control paced by the physics ([`crate::vehicle_link::pacing`]) so that it keeps to the
//! flight controller's clock at any pace. The station uploads the mission, arms, picks AUTO,
//! and the physics releases the boat; the run ends when the last mark is reached, at the time
//! limit, or when something fails, and every wait on the way is bounded.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::sync::{mpsc, oneshot, watch};

use crate::companion::behind::{self, BehindConfig, BehindSummary};
use crate::guidance::geo::GeoOrigin;
use crate::guidance::Point;
use crate::link::{Decoder, Framer, Tlog};
use crate::model::Boat;
use crate::params::ParamStore;
use crate::physics::json::{
    Command, Hooks, JsonConfig, JsonPhysics, JsonServer, Phase as Launching, TruthSample,
};
use crate::physics::vehicle::DEFAULT_HOME;
use crate::protocol::mission::Mission;
use crate::scenario::Scenario;
use crate::vehicle_link::{pacer, PaceHandle, SyncError};

use super::gcs::{GcsEvent, GroundStation, Phase};
use super::metrics::{measure, RunMetrics, Sample};
use super::process::{free_instance, Launch};

/// The ground station's ids (MAVProxy's and QGC's defaults).
pub const GCS_ID: (u8, u8) = (255, 190);
/// Wall time the firmware may take to accept the ground station's connection.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(15);
/// Wall time without any progress of the flight controller's clock that ends a run.
const STALL_TIMEOUT: Duration = Duration::from_secs(20);
/// Physics time between truth samples, s.
pub const TRUTH_EVERY_S: f64 = 0.1;
/// Truth samples kept at most (7.3 h of a run at [`TRUTH_EVERY_S`]): the memory a runaway
/// run may take is bounded, as its files are.
pub const TRUTH_MAX: usize = 1 << 18;
/// Wall time a sync with the companion may take before the physics goes on without it.
const SYNC_PATIENCE: Duration = Duration::from_secs(2);

/// Everything a run is set up with.
#[derive(Debug, Clone)]
pub struct RunConfig {
    /// The firmware binary.
    pub binary: PathBuf,
    /// The scenario: the physics' boat, wind, start and the mission's marks.
    pub scenario: Scenario,
    /// The physics' parameters (SIM_* noise and slew).
    pub physics_params: ParamStore,
    /// Seed of the physics' noise.
    pub noise_seed: u64,
    /// The program's parameters: the companion's (MPC_*, CTRL_TYPE, ...) and the logs' bound.
    pub params: ParamStore,
    /// The boat the companion predicts with, or None for ArduPilot sailing alone.
    pub companion: Option<Boat>,
    /// ArduPilot parameter files after the built-in ones, as (file name, text).
    pub fc_defaults: Vec<(String, String)>,
    /// Where the firmware's folder, the tlog and the track go.
    pub out: PathBuf,
    /// Mission time limit, s from the mission's start.
    pub duration_s: f64,
    /// The firmware's `--speedup` (its pace at most; the physics and the companion may slow it).
    pub speedup: f64,
    /// Say nothing but errors.
    pub quiet: bool,
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct FirmwareSummary {
    /// The mission's start on the flight controller's clock (the end of the launch), s.
    pub mission_start_s: f64,
    /// The flight controller's clock at the end, s.
    pub fc_time_s: f64,
    /// Wall time of the whole run, s.
    pub wall_s: f64,
    /// Wall time of the mission alone (AUTO to the end), s.
    pub mission_wall_s: f64,
    /// Whether the last mark was reached.
    pub completed: bool,
    /// Why the run stopped early, if it did.
    pub stopped: Option<String>,
    /// Mission items reached, with the time since the mission's start, s.
    pub arrivals: Vec<(u16, f64)>,
    /// The truth, from the mission's start.
    pub samples: Vec<Sample>,
    /// Every truth sample with the physics' time (for the track file).
    pub truth: Vec<TruthSample>,
    /// The figures.
    pub metrics: RunMetrics,
    /// The companion's own summary (None without a companion).
    pub companion: Option<BehindSummary>,
    /// Control periods of the mission (its time over MPC_T).
    pub mission_periods: u64,
    /// The flight controller's STATUSTEXTs, with its time, s.
    pub texts: Vec<(f64, String)>,
    /// The mission's marks in the local frame, home first.
    pub marks: Vec<Point>,
}

impl FirmwareSummary {
    /// The companion's share of the mission's control periods, 0..1.
    pub fn companion_share(&self) -> Option<f64> {
        let c = self.companion.as_ref()?;
        (self.mission_periods > 0)
            .then(|| (c.periods_commanded as f64 / self.mission_periods as f64).min(1.0))
    }
}

/// The ArduPilot parameters that depend on the boat and the scenario: the servo outputs from
/// the boat file's `[servos]`, and the wind vane's speed sensor.
fn run_parm(scenario: &Scenario) -> String {
    let s = &scenario.boat.servos;
    let mut text = String::from(
        "# Written by sailmpc sim --ardupilot for this run: the boat file's servo outputs and\n\
         # the scenario's wind vane.\n",
    );
    for (out, function) in [(&s.rudder, 26), (&s.sail, 89)] {
        let (n, m) = (out.output, out.map);
        text.push_str(&format!(
            "SERVO{n}_FUNCTION {function}\nSERVO{n}_MIN {}\nSERVO{n}_TRIM {}\nSERVO{n}_MAX {}\n",
            m.pwm_min, m.pwm_trim, m.pwm_max
        ));
    }
    if !scenario.wind_speed_sensor {
        text.push_str("# A vane without a wind speed sensor.\nWNDVN_SPEED_TYPE 0\n");
    }
    text
}

/// Runs the mission on the firmware; the error names what failed, with the end of the
/// firmware's log.
pub async fn run(cfg: RunConfig) -> anyhow::Result<FirmwareSummary> {
    let started = Instant::now();
    let scenario = &cfg.scenario;
    let home = scenario
        .home
        .map(|h| GeoOrigin::from_degrees(h.lat_deg, h.lon_deg))
        .unwrap_or_else(|| GeoOrigin::from_degrees(DEFAULT_HOME.0, DEFAULT_HOME.1));
    let mission: Mission = crate::autopilot::scenario_mission(scenario, &home);
    std::fs::create_dir_all(&cfg.out).with_context(|| format!("creating {}", cfg.out.display()))?;

    // The physics on the firmware's JSON port.
    let ports = free_instance()?;
    let server = JsonServer::bind(([127, 0, 0, 1], ports.json).into())
        .await
        .with_context(|| format!("binding the physics to UDP 127.0.0.1:{}", ports.json))?;
    let mut physics_cfg = JsonConfig::from_params(&cfg.physics_params, cfg.noise_seed);
    physics_cfg.launch_distance_m = LAUNCH_DISTANCE_M;
    let physics = JsonPhysics::new(scenario, physics_cfg);
    let (commands, commands_rx) = mpsc::channel(8);
    let (truth_tx, mut truth_rx) = mpsc::channel(1 << 16);
    let (companion_pacer, pace) = match cfg.companion {
        Some(_) => {
            let (p, h) = pacer();
            (Some(p), Some(h))
        }
        None => (None, None),
    };
    let (gate_tx, gate_rx) = watch::channel(u64::MAX);
    let (waiting_tx, waiting_rx) = watch::channel(0);
    let hooks = Hooks {
        pace: Some(gate_rx),
        waiting: Some(waiting_tx),
        commands: Some(commands_rx),
        truth: Some(truth_tx),
        truth_every_s: TRUTH_EVERY_S,
        quiet: true,
        ..Hooks::default()
    };
    let physics_task = tokio::spawn(server.run(physics, hooks));
    let (clock, clock_rx) = mpsc::channel(4);
    let master = ClockMaster {
        handle: pace,
        gate: gate_tx,
        due_us: u64::MAX,
        hold: None,
        held_at: None,
    };
    let clock_task = tokio::spawn(master.run(waiting_rx, clock_rx));
    let truth_task = tokio::spawn(async move {
        let mut all = Vec::new();
        while let Some(s) = truth_rx.recv().await {
            if all.len() < TRUTH_MAX {
                all.push(s);
            }
        }
        all
    });

    // The firmware.
    let (lat, lon) = (home.lat.to_degrees(), home.lon.to_degrees());
    let mut defaults = vec![
        ("fujin.parm".to_string(), FUJIN_PARM.to_string()),
        (
            "sailmpc.parm".to_string(),
            super::process::SCRIPT_PARM.to_string(),
        ),
        ("run.parm".to_string(), run_parm(scenario)),
    ];
    defaults.extend(cfg.fc_defaults.iter().cloned());
    let launch = Launch {
        binary: cfg.binary.clone(),
        dir: cfg.out.join("ardupilot"),
        ports,
        defaults,
        home: (lat, lon, 0.0, scenario.initial.state().heading.to_degrees()),
        speedup: cfg.speedup,
    };
    let mut firmware = launch.start()?;
    // Always said (even --quiet): an external companion or a ground station needs the ports.
    eprintln!(
        "sailmpc sim: ArduPilot SITL instance {} in {}: SERIAL1 tcp:127.0.0.1:{} ({}), SERIAL2 tcp:127.0.0.1:{} for a ground station (MAVProxy --master tcp:127.0.0.1:{})",
        ports.instance,
        launch.dir.display(),
        ports.serial1,
        if cfg.companion.is_some() { "the companion" } else { "free for a companion" },
        ports.serial1 + 1,
        ports.serial1 + 1,
    );
    let fail = |firmware: &super::process::Firmware, what: String| {
        anyhow::anyhow!(
            "{what}\nthe end of the firmware's log ({}):\n{}",
            firmware.log.display(),
            firmware.log_tail(15)
        )
    };

    // The ground station on SERIAL0: the firmware runs once it has this connection.
    let deadline = Instant::now() + CONNECT_TIMEOUT;
    let stream = loop {
        match TcpStream::connect(("127.0.0.1", ports.serial0)).await {
            Ok(s) => break s,
            Err(e) if Instant::now() < deadline && firmware.exited().is_none() => {
                let _ = e;
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            Err(e) => {
                return Err(fail(
                    &firmware,
                    format!(
                        "the firmware's SERIAL0 (TCP {}) did not accept a connection: {e}",
                        ports.serial0
                    ),
                ))
            }
        }
    };
    stream.set_nodelay(true)?;
    let (mut rd, mut wr) = stream.into_split();

    // The companion on SERIAL1; Ctrl-C stops the run, the companion with it.
    let stop = std::sync::Arc::new(tokio::sync::Notify::new());
    let interrupted = std::sync::Arc::new(tokio::sync::Notify::new());
    crate::vehicle_link::listen_for_ctrl_c(interrupted.clone())?;
    let companion = match (&cfg.companion, companion_pacer) {
        (Some(boat), Some(p)) => Some(tokio::spawn(behind::run(BehindConfig {
            vehicle: format!("tcpout:127.0.0.1:{}", ports.serial1).parse()?,
            boat: boat.clone(),
            params: cfg.params.clone(),
            duration_s: None,
            lockstep: false,
            tlog: Some(cfg.out.join("companion.tlog")),
            pacer: Some(p),
            stop: Some(stop.clone()),
        }))),
        _ => None,
    };

    let log_cap = crate::link::capped::max_bytes(&cfg.params);
    let mut tlog = Tlog::create(&cfg.out.join("sim.tlog"), 0, log_cap)?;
    let mut gcs = GroundStation::new(GCS_ID, (1, 1), mission.clone());
    gcs.engage_on_request = true;
    let mut framer = Framer::new(GCS_ID.0, GCS_ID.1);
    let mut decoder = Decoder::new();
    let mut buf = vec![0u8; 65_536];
    let mut summary = FirmwareSummary {
        marks: mission
            .items
            .iter()
            .map(|i| {
                let (n, e) = home.to_local_e7(i.x, i.y);
                Point::new(n, e)
            })
            .collect(),
        ..Default::default()
    };
    // The first leg starts where the boat starts: the scenario's initial position.
    if let Some(h) = summary.marks.first_mut() {
        *h = Point::new(scenario.initial.north_m, scenario.initial.east_m);
    }
    let mut mission_start: Option<f64> = None;
    let mut auto_wall: Option<Instant> = None;
    let mut last_progress = (0u64, Instant::now());
    let mut release: Option<oneshot::Receiver<crate::physics::json::Launch>> = None;
    let mut failed: Option<String> = None;
    let mut engage_at: Option<u64> = None;
    let result: anyhow::Result<()> = loop {
        let n = tokio::select! {
            r = rd.read(&mut buf) => r,
            () = tokio::time::sleep(Duration::from_millis(200)) => Ok(usize::MAX),
            () = interrupted.notified() => {
                summary.stopped = Some("interrupted (Ctrl-C)".into());
                break Ok(());
            }
        };
        let mut out = Vec::new();
        match n {
            Ok(0) => break Err(fail(&firmware, "the firmware closed SERIAL0".into())),
            Ok(usize::MAX) => {}
            Ok(n) => {
                decoder.push(&buf[..n]);
                while let Some((h, m, bytes)) = decoder.next_message_with_bytes() {
                    tlog.frame_at(super::process::unix_us_now(), &bytes)?;
                    out.extend(gcs.handle((h.system_id as u8, h.component_id), &m));
                }
            }
            Err(e) => break Err(fail(&firmware, format!("reading SERIAL0: {e}"))),
        }
        out.extend(gcs.poll());
        for o in out {
            let bytes = framer.frame(&o.msg);
            tlog.frame_at(super::process::unix_us_now(), &bytes)?;
            wr.write_all(&bytes).await?;
        }
        let now_ms = gcs.time_ms();
        let mut done = false;
        for e in gcs.take_events() {
            match e {
                GcsEvent::Armed(t) if release.is_none() && mission_start.is_none() => {
                    engage_at = Some(t);
                }
                GcsEvent::Reached { seq, time_ms } => {
                    let t = time_ms as f64 / 1000.0 - mission_start.unwrap_or(0.0);
                    if !summary.arrivals.iter().any(|(s, _)| *s == seq) {
                        summary.arrivals.push((seq, t));
                        if !cfg.quiet {
                            eprintln!("sailmpc sim: reached #{seq} at {t:.1} s");
                        }
                    }
                }
                GcsEvent::MissionComplete(_) => {
                    summary.completed = true;
                    done = true;
                }
                GcsEvent::Text { text, time_ms } => {
                    summary.texts.push((time_ms as f64 / 1000.0, text));
                }
                GcsEvent::Failed(why) if mission_start.is_none() && release.is_none() => {
                    failed = Some(why);
                    done = true;
                }
                GcsEvent::Failed(why) => {
                    summary.stopped = Some(why);
                    done = true;
                }
                GcsEvent::LeftAuto { mode, time_ms } if !summary.completed => {
                    summary
                        .texts
                        .push((time_ms as f64 / 1000.0, format!("mode {mode}: left AUTO")));
                }
                _ => {}
            }
        }
        if let Some(t) = engage_at.take() {
            // The clock stops a whole second of its time after the arm was seen; AUTO and the
            // release then fall at that one frame, whatever the pace.
            let (tx, halted) = oneshot::channel();
            let _ = clock
                .send(Clock::Hold((t + ENGAGE_AFTER_MS) * 1000, tx))
                .await;
            let at = match tokio::time::timeout(STALL_TIMEOUT, halted).await {
                Ok(Ok(at)) => at,
                _ => {
                    break Err(fail(
                        &firmware,
                        "the firmware's clock did not reach the moment to engage AUTO".into(),
                    ))
                }
            };
            for o in gcs.engage_now() {
                let bytes = framer.frame(&o.msg);
                tlog.frame_at(super::process::unix_us_now(), &bytes)?;
                wr.write_all(&bytes).await?;
            }
            let (tx, rx) = oneshot::channel();
            let _ = commands.send(Command::Release(Some(tx))).await;
            // The physics takes the release before it answers the frame it stands at (it
            // reads its commands while it waits at the gate), and the AUTO above is in the
            // firmware's socket: both act from that frame on.
            let launch = rx.await.ok();
            let _ = clock.send(Clock::Resume).await;
            mission_start = launch.map(|l| l.mission_start_s);
            auto_wall = Some(Instant::now());
            if !cfg.quiet {
                eprintln!(
                    "sailmpc sim: ArduPilot armed; AUTO and the boat's release at {:.3} s of its time",
                    at as f64 / 1e6
                );
            }
        }
        if let Some(rx) = release.as_mut() {
            if let Ok(l) = rx.try_recv() {
                mission_start = Some(l.mission_start_s);
                release = None;
            }
        }
        if let Some(start) = mission_start {
            if now_ms as f64 / 1000.0 >= start + cfg.duration_s {
                summary.stopped = Some(format!(
                    "the time limit ({:.0} s) was reached",
                    cfg.duration_s
                ));
                done = true;
            }
        }
        if let Some(why) = failed.take() {
            break Err(fail(
                &firmware,
                format!("before the mission started: {why}"),
            ));
        }
        if done {
            break Ok(());
        }
        if now_ms > last_progress.0 {
            last_progress = (now_ms, Instant::now());
        } else if last_progress.1.elapsed() > STALL_TIMEOUT {
            break Err(fail(
                &firmware,
                format!(
                    "the firmware's clock stood still for {} s at {:.1} s ({})",
                    STALL_TIMEOUT.as_secs(),
                    now_ms as f64 / 1000.0,
                    gcs.phase_name()
                ),
            ));
        }
        if let Some(status) = firmware.exited() {
            break Err(fail(&firmware, format!("the firmware exited ({status})")));
        }
        if gcs.phase() == Phase::Failed {
            break Ok(());
        }
    };
    summary.fc_time_s = gcs.time_ms() as f64 / 1000.0;
    summary.mission_wall_s = auto_wall.map_or(0.0, |t| t.elapsed().as_secs_f64());
    let _ = commands.send(Command::Stop).await;
    clock_task.abort();
    if let Some(c) = companion {
        // Stopped, it gives the servos back and returns its summary; a companion that does
        // not is cut off.
        stop.notify_one();
        match tokio::time::timeout(Duration::from_secs(5), c).await {
            Ok(Ok(Ok(s))) => summary.companion = Some(s),
            Ok(Ok(Err(e))) => eprintln!("sailmpc sim: the companion ended with: {e:#}"),
            _ => eprintln!("sailmpc sim: the companion did not stop within 5 s"),
        }
    }
    firmware.stop();
    tlog.flush()?;
    let _ = tokio::time::timeout(Duration::from_secs(5), physics_task).await;
    summary.truth = truth_task.await.unwrap_or_default();
    result?;
    summary.mission_start_s = mission_start.unwrap_or(f64::NAN);
    finish(&mut summary, &cfg);
    summary.wall_s = started.elapsed().as_secs_f64();
    Ok(summary)
}

/// Vehicle time from the arm seen to AUTO and the release, ms.
const ENGAGE_AFTER_MS: u64 = 1000;

/// How far short of the start the physics holds the boat, m: a one-second push to 2 m/s.
pub const LAUNCH_DISTANCE_M: f64 = 1.0;

/// ArduPilot's parameters for the Fujin through the JSON backend (ardupilot/fujin.parm).
pub const FUJIN_PARM: &str = include_str!("../../ardupilot/fujin.parm");

/// The figures from the truth and the arrivals.
fn finish(summary: &mut FirmwareSummary, cfg: &RunConfig) {
    let start = summary.mission_start_s;
    let last_arrival = summary.arrivals.iter().map(|&(_, t)| t).fold(0.0, f64::max);
    // A completed mission is judged to its last mark; any other to where it stopped.
    let last = if summary.completed {
        last_arrival
    } else {
        summary.fc_time_s - start
    };
    summary.samples = summary
        .truth
        .iter()
        .filter(|s| s.phase == Launching::Sailing && s.t_s >= start && s.t_s - start <= last + 1e-9)
        .map(|s| Sample {
            t: s.t_s - start,
            north: s.state.north,
            east: s.state.east,
            heading: s.state.heading,
            heel: s.state.heel,
            wind_from: s.wind.from,
        })
        .collect();
    let reached: Vec<Option<f64>> = (1..summary.marks.len() as u16)
        .map(|seq| {
            summary
                .arrivals
                .iter()
                .find(|(s, _)| *s == seq)
                .map(|&(_, t)| t)
        })
        .collect();
    summary.metrics = measure(&summary.samples, &summary.marks, &reached);
    let period = cfg.params.read(&crate::control::MPC_T);
    summary.mission_periods = (last / period).round().max(0.0) as u64;
}

/// What the ground station asks of the firmware's clock.
#[derive(Debug)]
enum Clock {
    /// Stop at the first frame past this time (us); its time goes back on the sender.
    Hold(u64, oneshot::Sender<u64>),
    /// Go on after a hold.
    Resume,
}

/// The one master of the firmware's clock: the JSON physics' gate, set for the companion and
/// the ground station.
///
/// - The companion ([`crate::vehicle_link::pacing`]): the gate lets the physics run up to the
///   companion's next due tick; a frame waiting beyond it is answered only after the companion
///   has synced (taken its tick and sent its commands, or said there is nothing due yet in what
///   the firmware has flushed, when one more frame goes through). A companion that does not
///   answer within [`SYNC_PATIENCE`] is let be: the gate opens until it answers again.
/// - The ground station: a hold stops the clock at a frame of its choosing, so that what it
///   sends then (AUTO) and the boat's release fall at the same frame of every run.
struct ClockMaster {
    handle: Option<PaceHandle>,
    gate: watch::Sender<u64>,
    /// The companion's next due tick, us (u64::MAX until it attaches, or without one).
    due_us: u64,
    /// A hold asked for and not yet reached.
    hold: Option<(u64, oneshot::Sender<u64>)>,
    /// The frame a reached hold stands at, until Resume.
    held_at: Option<u64>,
}

impl ClockMaster {
    fn publish(&self) {
        let companion = self.due_us;
        let value = match (&self.hold, self.held_at) {
            (_, Some(at)) => at.saturating_sub(1),
            (Some((at, _)), None) => companion.min(*at),
            (None, None) => companion,
        };
        self.gate.send_replace(value);
    }

    /// A frame at `at_us` waits at the gate.
    async fn waiting(&mut self, at_us: u64) {
        if self.held_at.is_some() {
            return;
        }
        if let Some((hold_at, _)) = &self.hold {
            if at_us > *hold_at {
                if let Some((_, tx)) = self.hold.take() {
                    let _ = tx.send(at_us);
                }
                self.held_at = Some(at_us);
                self.publish();
                return;
            }
        }
        if at_us <= self.due_us {
            return;
        }
        let Some(handle) = self.handle.as_mut() else {
            return;
        };
        match handle.sync(SYNC_PATIENCE).await {
            Ok(a) if a.next_due_ms * 1000 > self.due_us => {
                self.due_us = a.next_due_ms * 1000;
                self.publish();
                if self.due_us < at_us {
                    // Due again already (a late tick): let this frame through.
                    self.gate.send_replace(at_us);
                }
            }
            // Nothing due yet in what the firmware has flushed: one more frame.
            Ok(_) => {
                self.gate.send_replace(at_us);
            }
            Err(SyncError::Gone) => {
                self.handle = None;
                self.due_us = u64::MAX;
                self.publish();
            }
            Err(SyncError::Timeout(s)) => {
                eprintln!(
                    "sailmpc sim: the companion did not answer a sync in {s:.1} s; the firmware's clock goes on without it"
                );
                self.handle = None;
                self.due_us = u64::MAX;
                self.publish();
            }
        }
    }

    async fn run(mut self, mut waiting: watch::Receiver<u64>, mut asks: mpsc::Receiver<Clock>) {
        self.publish();
        let mut last_at = 0;
        loop {
            let attached = self.handle.as_ref().map(PaceHandle::attached);
            if let Some(Some(a)) = attached {
                if self.due_us == u64::MAX {
                    self.due_us = a.next_due_ms * 1000;
                    self.publish();
                }
            }
            let unattached = matches!(attached, Some(None));
            tokio::select! {
                r = waiting.changed() => {
                    if r.is_err() {
                        return;
                    }
                    last_at = *waiting.borrow_and_update();
                    self.waiting(last_at).await;
                }
                ask = asks.recv() => match ask {
                    Some(Clock::Hold(at, tx)) => {
                        self.hold = Some((at, tx));
                        self.publish();
                    }
                    Some(Clock::Resume) => {
                        self.held_at = None;
                        self.publish();
                        // The frame it stood at may be the companion's to sync first.
                        self.waiting(last_at).await;
                    }
                    None => return,
                },
                () = tokio::time::sleep(Duration::from_millis(20)), if unattached => {}
            }
        }
    }
}
