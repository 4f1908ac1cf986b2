//! The companion running: the control loop on the vehicle's clock and the GCS task on the wall
//! clock, sharing the autopilot and the GCS session behind one lock.
//!
//! Each tick of the vehicle link (one control period in lockstep, 100 ms in real time):
//! fold the vehicle's telemetry into the snapshot; when a control period is due, step the
//! autopilot (guidance, mode, controller); turn its events and the streams due into GCS
//! messages; send the servo commands (and, in lockstep, the marker that lets simulated time
//! advance). The GCS task answers the ground stations, paces parameter lists and mission
//! re-requests, and sends the 1 Hz HEARTBEAT.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use anyhow::Context;
use mavlink::dialects::ardupilotmega::{MavMessage, MavSeverity};
use tokio::sync::mpsc;

use crate::control::MPC_T;
use crate::link::Endpoint;
use crate::model::{wrap_pi, Boat};
use crate::params::{ParamDef, ParamStore};
use crate::protocol::mission::Mission;
use crate::protocol::{status_text, Outgoing};
use crate::vehicle_link::{listen_for_ctrl_c, SYSID_THISMAV};

use super::gcs::{GcsSession, Link, Undecodable};
use super::gcs_link::GcsLink;
use super::gcs_signing::SigningOptions;
use super::persist::StateDir;
use super::resume::{self, Recorder};
use super::routing::{route, target_of};
use super::servo_gate::may_steer;
use super::telemetry::{self, Snapshot};
use super::tlog::Tlog;
use crate::autopilot::failsafe::{Change, Failsafe, GcsAction, FS_SENS_TIMEOUT};
use crate::autopilot::{Autopilot, Event, Mode};
use crate::vehicle_link::{LinkConfig, ServoMode, VehicleLink, VehicleLinkError};

/// GCS_COMP_ID: the companion's component id on the GCS link.
pub const GCS_COMP_ID: ParamDef = ParamDef::int(
    "GCS_COMP_ID",
    1.0,
    1.0,
    255.0,
    "Component id the companion uses toward ground stations (1, as QGC expects, unless a flight controller is there)",
);

/// The companion's own parameters.
pub const COMPANION_PARAMS: &[ParamDef] = &[SYSID_THISMAV, GCS_COMP_ID];

/// A callback run once when the mission completes.
pub type OnComplete = Box<dyn FnMut(&RunSummary) + Send>;

/// When a run stops by itself.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StopWhen {
    /// After this much vehicle time, s.
    pub duration_s: Option<f64>,
    /// When the mission completes.
    pub on_complete: bool,
}

/// Everything a companion run is set up with.
pub struct CompanionConfig {
    /// The flight controller (or emulator).
    pub vehicle: Endpoint,
    /// The ground stations.
    pub gcs: Endpoint,
    /// Lockstep with the emulator.
    pub lockstep: bool,
    /// In lockstep, vehicle time this many times as fast as the wall clock all the time (None:
    /// the wall clock's pace while disarmed, as fast as the CPU allows once armed).
    pub speedup: Option<f64>,
    /// The boat the controller predicts with.
    pub boat: Boat,
    /// Parameters (before the state directory's are applied).
    pub params: ParamStore,
    /// Where the mission, parameters and progress persist; None keeps nothing.
    pub state_dir: Option<PathBuf>,
    /// Carry on a run that a restart interrupted (BOOT_RESUME); off for `sim`, whose emulator
    /// starts afresh with the companion, so there is nothing to carry on.
    pub resume: bool,
    /// A mission to load when the state directory holds none.
    pub initial_mission: Option<Mission>,
    /// Telemetry log of the GCS link.
    pub tlog: Option<PathBuf>,
    /// Print a live status line on stderr.
    pub status_line: bool,
    /// When to stop.
    pub stop: StopWhen,
    /// Arm and switch to AUTO as soon as the boat's state is known (unattended runs).
    pub auto_start: bool,
    /// Called once when the mission completes (the sim writes its summary there).
    pub on_complete: Option<OnComplete>,
    /// MAVLink 2 signing on the GCS link (default: off unless the state directory holds a key).
    pub signing: SigningOptions,
    /// Play the flight controller (`sailmpc sim`): a companion connects to this endpoint as
    /// component 191, messages are routed between it and the ground stations, its
    /// MAV_CMD_USER_1 pulses drive the servos while armed in AUTO, and this run's own
    /// controller sails otherwise; the servos are commanded with the flight controller's
    /// outputs ([`ServoMode::FcOutputs`]). None: the companion in front of a vehicle.
    pub companion_port: Option<CompanionPort>,
}

/// The flight controller's link to its companion (see [`CompanionConfig::companion_port`]).
pub struct CompanionPort {
    /// Where the companion connects (udpin; port 0 picks a free one).
    pub endpoint: Endpoint,
    /// The companion there runs in lockstep (`sim`'s own): each period's marker is relayed to
    /// it and its answer waited for before time moves on.
    pub lockstep: bool,
    /// Told the address bound, once it is.
    pub bound: Option<tokio::sync::oneshot::Sender<std::net::SocketAddr>>,
}

/// One control period of the track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// Vehicle time, s.
    pub t: f64,
    /// North of home, m.
    pub north: f64,
    /// East of home, m.
    pub east: f64,
    /// Heading, deg.
    pub heading_deg: f64,
    /// Heel, deg.
    pub heel_deg: f64,
    /// Surge, m/s.
    pub surge: f64,
    /// Sail, deg (NaN when not commanding).
    pub sail_deg: f64,
    /// Rudder, deg (NaN when not commanding).
    pub rudder_deg: f64,
    /// Cross-track error, m (NaN when not steering for a target).
    pub cross_track: f64,
    /// Mission item being sailed to.
    pub item: u16,
    /// Mode.
    pub mode: Mode,
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    /// Vehicle time at the end, s.
    pub sim_time_s: f64,
    /// Wall time of the run, s.
    pub wall_s: f64,
    /// Mission items reached with their vehicle times, s.
    pub arrivals: Vec<(u16, f64)>,
    /// Whether the mission completed.
    pub completed: bool,
    /// Periods the controller fell back to its baseline.
    pub fallbacks: u64,
    /// Control periods in which the companion's pulses were on the outputs (when this run
    /// plays the flight controller).
    pub companion_periods: u64,
    /// The track, one point per control period.
    pub track: Vec<TrackPoint>,
    /// Mission waypoints in the local frame (north, east, radius), for plots.
    pub waypoints: Vec<(f64, f64, f64)>,
    /// Peak resident memory of the process, kB (Linux), at the end.
    pub peak_rss_kb: Option<u64>,
}

impl RunSummary {
    /// Largest |cross-track error| while sailing the mission, m.
    pub fn max_cross_track(&self) -> f64 {
        self.track
            .iter()
            .filter(|p| p.mode == Mode::Auto && p.cross_track.is_finite())
            .map(|p| p.cross_track.abs())
            .fold(0.0, f64::max)
    }

    /// Largest |heel|, deg.
    pub fn max_heel(&self) -> f64 {
        self.track
            .iter()
            .map(|p| p.heel_deg.abs())
            .fold(0.0, f64::max)
    }

    /// Mean |heel|, deg.
    pub fn mean_heel(&self) -> f64 {
        let n = self.track.len().max(1) as f64;
        self.track.iter().map(|p| p.heel_deg.abs()).sum::<f64>() / n
    }

    /// Vehicle time per wall time.
    pub fn speedup(&self) -> f64 {
        self.sim_time_s / self.wall_s.max(1e-9)
    }
}

/// State shared by the control loop and the GCS task.
struct Core {
    ap: Autopilot,
    gcs: GcsSession,
    snap: Snapshot,
    store: Option<StateDir>,
    progress: Recorder,
    failsafe: Failsafe,
    /// The wall clock both tasks measure GCS silence on.
    wall0: Instant,
}

impl Core {
    fn wall_ms(&self) -> u64 {
        self.wall0.elapsed().as_millis() as u64
    }

    /// Stores the mission progress if it changed (a restart carries on from it).
    fn record_progress(&mut self) {
        if let Some(store) = &self.store {
            if let Err(e) = self.progress.note(store, &self.ap) {
                eprintln!("sailmpc: error: saving the mission progress: {e}");
            }
        }
    }

    /// The run ends on purpose (Ctrl-C, its duration, the mission done): the next start does
    /// not carry it on.
    fn stopped_on_purpose(&mut self) {
        if let Some(store) = &self.store {
            if let Err(e) = self.progress.stop(store, &self.ap) {
                eprintln!("sailmpc: error: saving the mission progress: {e}");
            }
        }
    }
}

fn lock(core: &Mutex<Core>) -> MutexGuard<'_, Core> {
    // A panic while holding the lock leaves consistent data behind (every update is a plain
    // assignment), so a poisoned lock is still usable.
    core.lock().unwrap_or_else(|p| p.into_inner())
}

/// The Linux peak resident set size of this process, kB.
pub fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Runs the companion until `cfg.stop` (or Ctrl-C, or a link failure).
pub async fn run(mut cfg: CompanionConfig) -> anyhow::Result<RunSummary> {
    let started = Instant::now();
    let mut params = cfg.params.clone();
    let store = match &cfg.state_dir {
        Some(dir) => Some(
            StateDir::open(dir).with_context(|| format!("state directory {}", dir.display()))?,
        ),
        None => None,
    };
    let mut boot_texts = Vec::new();
    let mut mission = cfg.initial_mission.clone().unwrap_or_default();
    if let Some(s) = &store {
        let loaded = s.load(&mut params);
        for p in &loaded.problems {
            eprintln!("sailmpc: warning: {p}");
            boot_texts.push(status_text(
                MavSeverity::MAV_SEVERITY_WARNING,
                "Stored state unreadable; defaults used",
            ));
        }
        if let Some(m) = loaded.mission {
            mission = m;
        } else if !mission.is_empty() {
            // The first run with a state directory stores the initial mission.
            s.save_mission(&mission)
                .with_context(|| format!("saving the mission in {}", s.path().display()))?;
        }
    }
    let sysid = params.read(&SYSID_THISMAV) as u8;
    let own = (sysid, params.read(&GCS_COMP_ID) as u8);
    let mut ap = Autopilot::new(cfg.boat.clone(), params.clone());
    ap.set_mission(mission.clone());
    boot_texts.extend(resume::at_boot(
        store.as_ref(),
        cfg.resume,
        &params,
        &mut ap,
    ));
    let mut gcs = GcsSession::new(own, params.clone(), mission);
    // MISSION_CURRENT must name a resumed item from the first message on.
    let _ = gcs.missions.set_current(ap.current_item());
    let core = Arc::new(Mutex::new(Core {
        ap,
        gcs,
        snap: Snapshot::default(),
        store,
        progress: Recorder::default(),
        failsafe: Failsafe::new(&params),
        wall0: Instant::now(),
    }));
    lock(&core).record_progress();

    // One listener for the whole run, from before the first HEARTBEAT goes out (a script may
    // interrupt as soon as it sees one): a Ctrl-C that arrives while the loop is busy outside
    // the select (most of the time, in lockstep) is kept until the loop next waits.
    let interrupted = Arc::new(tokio::sync::Notify::new());
    listen_for_ctrl_c(interrupted.clone())?;

    let gcs_link =
        GcsLink::bind_signed(&cfg.gcs, own, cfg.signing.clone(), cfg.state_dir.as_deref())
            .await
            .with_context(|| format!("GCS link {}", cfg.gcs))?;
    // On stdout, so that scripts and tests can use port 0 and read the port back.
    println!("sailmpc: GCS link on {}", gcs_link.local_addr()?);
    std::io::Write::flush(&mut std::io::stdout())?;
    let clock = Arc::new(AtomicU64::new(0));
    let tlog = match &cfg.tlog {
        Some(path) => {
            let epoch = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_micros() as u64)
                .unwrap_or(0);
            Some(
                Tlog::create(path, epoch)
                    .with_context(|| format!("creating {}", path.display()))?,
            )
        }
        None => None,
    };
    let mut port = None;
    if let Some(cp) = cfg.companion_port.as_mut() {
        let l = GcsLink::bind(&cp.endpoint, own)
            .await
            .with_context(|| format!("companion port {}", cp.endpoint))?;
        let addr = l.local_addr()?;
        println!("sailmpc: companion port on {addr}");
        std::io::Write::flush(&mut std::io::stdout())?;
        if let Some(tx) = cp.bound.take() {
            let _ = tx.send(addr);
        }
        port = Some(l);
    }
    let plays_fc = port.is_some();
    let companion_lockstep =
        cfg.lockstep && cfg.companion_port.as_ref().is_some_and(|p| p.lockstep);
    let (marker_tx, mut markers) = tokio::sync::watch::channel(None::<u32>);
    let (tx, rx) = mpsc::unbounded_channel::<Vec<(Via, Outgoing)>>();
    let tx = Outbox(tx);
    let _ = tx.send(boot_texts);
    let links = Links {
        gcs: gcs_link,
        port,
    };
    let gcs_task = tokio::spawn(gcs_loop(
        links,
        core.clone(),
        rx,
        tlog,
        clock.clone(),
        marker_tx,
    ));

    let mut link_cfg = LinkConfig::from_params(
        &params,
        (sysid, crate::vehicle_link::COMPANION_COMPONENT),
        cfg.lockstep,
    )?;
    if !cfg.lockstep {
        // A vehicle that falls silent must trip the data failsafe, not end the program.
        link_cfg.tick_timeout = Duration::from_secs_f64(params.read(&FS_SENS_TIMEOUT));
    }
    if plays_fc {
        link_cfg.servos.mode = ServoMode::FcOutputs;
    }
    let mut own_input = None;
    // In lockstep the companion is waited for from the first period, so that a run is the
    // same whenever the companion's process gets to connect.
    let mut companion = CompanionClock {
        answering: companion_lockstep,
        first: true,
    };
    let mut next_companion_heartbeat = 0u64;
    let mut companion_met = false;
    let mut link = tokio::select! {
        link = VehicleLink::connect_with(&cfg.vehicle, link_cfg) => link?,
        _ = interrupted.notified() => {
            // Ctrl-C before the vehicle answered: a clean stop with nothing run.
            lock(&core).stopped_on_purpose();
            return Ok(RunSummary {
                wall_s: started.elapsed().as_secs_f64(),
                ..Default::default()
            });
        }
    };
    eprintln!("sailmpc: vehicle link {} connected", cfg.vehicle);
    let control_ms = (params.read(&MPC_T) * 1000.0).round() as u64;
    // Telemetry goes out at tick granularity, so ticks come every 100 ms (or each control
    // period, if shorter) in lockstep too: a 4 Hz ATTITUDE stream must not become 2 Hz.
    let tick_ms = control_ms.min(100);
    let mut next_control = 0u64;
    let mut summary = RunSummary::default();
    let mut status = StatusLine::new(cfg.status_line);
    let mut completion_reported = false;
    let mut pace: Option<(Instant, u64, f64)> = None;
    let result: anyhow::Result<()> = loop {
        let tick = tokio::select! {
            t = link.next_tick(tick_ms) => match t {
                Ok(t) => t,
                Err(e @ (VehicleLinkError::Closed { .. } | VehicleLinkError::Io { .. }))
                    if !cfg.lockstep =>
                {
                    // A flight controller that reboots or a cable that is pulled: control
                    // pauses (its own sailing carries on) until the link is back.
                    match reconnect(&cfg.vehicle, link_cfg, &e, &tx, &interrupted).await {
                        Some(l) => {
                            link = l;
                            continue;
                        }
                        None => break Ok(()),
                    }
                }
                Err(VehicleLinkError::NoTick { .. }) if !cfg.lockstep => {
                    // No vehicle data at all: the safe state, said once, and keep listening.
                    let (change, safe) = {
                        let mut c = lock(&core);
                        (c.failsafe.check_sensors(None), c.ap.safe_input())
                    };
                    if let Some(ch) = change {
                        eprintln!("sailmpc: {}", ch.text());
                        let _ = tx.send(vec![status_text(MavSeverity::MAV_SEVERITY_CRITICAL, ch.text())]);
                    }
                    if let Err(e) = link.command(safe).await {
                        break Err(e.into());
                    }
                    continue;
                }
                Err(e) => break Err(e.into()),
            },
            _ = interrupted.notified() => break Ok(()),
        };
        let now = tick.time_ms;
        if companion_lockstep && !companion_met {
            // Before the first period: the companion answers a marker first, so that its
            // stream requests are in and it is a peer of the port when the period's
            // telemetry goes out, whenever its process got to connect.
            companion_met = true;
            let marker = crate::sitl::lockstep::emulator_marker(now * 1000).message();
            let again = || {
                let _ = tx.send_via(Via::Port, vec![Outgoing::broadcast(marker.clone())]);
            };
            again();
            if let Some(text) = companion.wait(&mut markers, now, again).await {
                let _ = tx.send(vec![status_text(MavSeverity::MAV_SEVERITY_WARNING, text)]);
            }
        }
        clock.store(now, Ordering::Relaxed);
        let mut input = None;
        let mut control_tick = false;
        let (out, gcs_streams, to_port) = {
            let mut guard = lock(&core);
            let c = &mut *guard;
            c.snap.time_ms = now;
            c.snap.state = tick.view.state();
            c.snap.lat_lon = tick
                .view
                .lat_lon()
                .map(|(a, b)| (a.to_radians(), b.to_radians()));
            c.snap.wind = tick.view.wind();
            c.snap.wind_speed_measured = tick
                .view
                .wind_with_source()
                .is_some_and(|w| w.1 == crate::vehicle_link::view::WindSource::Sensor);
            c.snap.gps = tick.view.gps().map(|g| g.value);
            c.snap.rejected = tick.view.rejected();
            c.snap.unix_us = tick
                .view
                .system_time_unix_us()
                .map(|t| t.value + now.saturating_sub(t.time_ms) * 1000);
            let mut events = Vec::new();
            let mut changes = Vec::new();
            let wall_ms = c.wall_ms();
            if let Some(ch) = c.failsafe.check_gcs(wall_ms) {
                if c.ap.armed() {
                    let mode = match ch {
                        Change::GcsLost(GcsAction::Rtl) => Some(Mode::Rtl),
                        Change::GcsLost(GcsAction::Hold) => Some(Mode::Hold),
                        _ => None,
                    };
                    if let Some(m) = mode {
                        let _ = c.ap.set_mode(m);
                    }
                }
                changes.push(ch);
            }
            // The state and the wind: the controller needs both fresh.
            let age = tick
                .view
                .state_time_ms()
                .zip(tick.view.wind_with_source().map(|w| w.2))
                .map(|(s, w)| now.saturating_sub(s.min(w)));
            changes.extend(c.failsafe.check_sensors(age));
            if now >= next_control {
                control_tick = true;
            }
            if now >= next_control && c.failsafe.sensors_stale() {
                next_control = now + control_ms;
                input = c.ap.safe_input();
                c.snap.input = input;
                c.snap.nav = None;
            }
            if now >= next_control {
                next_control = now + control_ms;
                if let (Some(state), Some((lat, lon)), Some(wind)) =
                    (c.snap.state, c.snap.lat_lon, c.snap.wind)
                {
                    if cfg.auto_start && !c.ap.armed() && summary.track.is_empty() {
                        auto_start(&mut c.ap, lat, lon);
                    }
                    let d = c.ap.step(now as f64 / 1000.0, &state, lat, lon, &wind);
                    input = d.input;
                    if let Some(u) = input {
                        let sail_max = params.read_deg(&crate::control::SAIL_ANGLE_MAX);
                        let (limited, ch) = c.failsafe.limit_heel(state.heel, u, sail_max);
                        input = Some(limited);
                        changes.extend(ch);
                    }
                    c.snap.input = input;
                    c.snap.nav = d.nav;
                    events = d.events;
                    record(&mut summary, &c.ap, &c.snap, &events, now);
                }
            }
            c.record_progress();
            let mut released = None;
            if plays_fc {
                // The companion's pulses are on the outputs from the moment they are taken, as
                // the script puts them there: SERVO_OUTPUT_RAW says so from this tick on.
                let (pulses, text) = c.gcs.servos.pulses(now * 1000);
                released = text;
                if let Some((rudder, sail)) = c.snap.outputs_pwm.as_mut() {
                    *rudder = pulses.rudder.unwrap_or(*rudder);
                    *sail = pulses.sail.unwrap_or(*sail);
                }
            }
            let mut out;
            let mut to_port = Vec::new();
            let mut gcs_streams = Vec::new();
            if plays_fc {
                // Each link gets its own streams, at its own rates.
                out = c.gcs.events(&c.snap, &c.ap, &events);
                gcs_streams = c.gcs.streams(Link::Gcs, &c.snap, &c.ap);
                to_port = c.gcs.streams(Link::Companion, &c.snap, &c.ap);
            } else {
                out = c.gcs.telemetry(&c.snap, &c.ap, &events);
            }
            out.extend(released.map(|t| status_text(MavSeverity::MAV_SEVERITY_INFO, t)));
            for ch in &changes {
                let severity = match ch {
                    Change::SensorsBack | Change::GcsBack | Change::HeelCleared => {
                        MavSeverity::MAV_SEVERITY_INFO
                    }
                    _ => MavSeverity::MAV_SEVERITY_CRITICAL,
                };
                out.push(status_text(severity, ch.text()));
            }
            out.extend(
                tick.forward
                    .iter()
                    .filter(|(_, m)| {
                        matches!(
                            m,
                            mavlink::dialects::ardupilotmega::MavMessage::STATUSTEXT(_)
                        )
                    })
                    .map(|(_, m)| Outgoing::broadcast(m.clone())),
            );
            out.extend(
                tick.notices
                    .iter()
                    .map(|n| status_text(n.severity(), &n.text())),
            );
            if plays_fc && now >= next_companion_heartbeat {
                // The companion judges the flight controller's HEARTBEAT on the vehicle
                // clock, as it would ArduPilot's at a speed-up; the ground stations' go at
                // 1 Hz of wall time from the GCS task.
                next_companion_heartbeat = now + 1000;
                to_port.push(Outgoing::broadcast(telemetry::heartbeat(&c.ap)));
            }
            if plays_fc && !may_steer(c.ap.armed(), c.ap.mode()) {
                // Leaving AUTO or disarming gives the outputs back at once, as the script does.
                if let Some(text) = c.gcs.servos.release() {
                    out.push(status_text(MavSeverity::MAV_SEVERITY_INFO, text));
                }
            }
            status.show(&c.ap, &c.snap);
            if companion_lockstep {
                // Last on the companion's link: it answers once it has all of this period.
                let marker = crate::sitl::lockstep::emulator_marker(now * 1000).message();
                to_port.push(Outgoing::broadcast(marker));
            }
            (out, gcs_streams, to_port)
        };
        // Events first (a MISSION_ITEM_REACHED before the MISSION_CURRENT that says COMPLETE),
        // then each link's streams; the lockstep marker last on the companion's.
        let _ = tx.send(out);
        let _ = tx.send_via(Via::Gcs, gcs_streams);
        let _ = tx.send_via(Via::Port, to_port);
        if plays_fc {
            if control_tick {
                own_input = input;
            }
            if companion_lockstep {
                // The companion answers each period before time moves on: its commands for
                // [now, now + tick) are then in before the physics steps.
                let marker = crate::sitl::lockstep::emulator_marker(now * 1000).message();
                let again = || {
                    let _ = tx.send_via(Via::Port, vec![Outgoing::broadcast(marker.clone())]);
                };
                if let Some(text) = companion.wait(&mut markers, now, again).await {
                    let _ = tx.send(vec![status_text(MavSeverity::MAV_SEVERITY_WARNING, text)]);
                }
            }
            let (out, output) = {
                let mut c = lock(&core);
                let (pulses, text) = c.gcs.servos.pulses(now * 1000);
                let own = if c.ap.armed() && c.ap.mode() == Mode::Manual {
                    // MANUAL: the outputs follow the pilot's RC input (the ground station's
                    // override), and stay where they are without one.
                    let rc = c.gcs.rc_override;
                    let last = c.snap.outputs_pwm;
                    let rudder = rc.rudder.or(last.map(|l| l.0));
                    let sail = rc.sail.or(last.map(|l| l.1));
                    let servos = link_cfg.servos;
                    rudder.zip(sail).map(|(r, s)| crate::model::Input {
                        rudder: servos.rudder.angle(f64::from(r)),
                        sail: servos.sail.angle(f64::from(s)),
                    })
                } else {
                    own_input
                };
                let output = fc_output(own, pulses, &link_cfg.servos);
                let servos = link_cfg.servos;
                c.snap.outputs_pwm = match output {
                    Some(u) => Some((
                        pulses.rudder.unwrap_or_else(|| servos.rudder_pwm(u.rudder)),
                        pulses.sail.unwrap_or_else(|| servos.sail_pwm(u.sail)),
                    )),
                    // Nothing commanded yet (disarmed since boot): the outputs as they are.
                    None => c.snap.outputs_pwm.or_else(|| {
                        tick.view.servo_pwm().map(|p| {
                            let at = |ch: u8| p.value[usize::from(ch.max(1) - 1)];
                            (at(servos.rudder_channel), at(servos.sail_channel))
                        })
                    }),
                };
                if control_tick {
                    c.snap.input = output;
                    summary.companion_periods +=
                        u64::from(pulses.rudder.is_some() || pulses.sail.is_some());
                    if let (Some(p), Some(u)) = (summary.track.last_mut(), output) {
                        p.sail_deg = u.sail.to_degrees();
                        p.rudder_deg = u.rudder.to_degrees();
                    }
                }
                (
                    text.map(|t| status_text(MavSeverity::MAV_SEVERITY_INFO, t)),
                    output,
                )
            };
            let _ = tx.send(out.into_iter().collect());
            input = output;
        }
        if summary.completed && !completion_reported {
            completion_reported = true;
            if let Some(f) = cfg.on_complete.as_mut() {
                summary.sim_time_s = now as f64 / 1000.0;
                summary.wall_s = started.elapsed().as_secs_f64();
                f(&summary);
            }
        }
        if cfg.lockstep {
            let speed = match cfg.speedup {
                Some(s) => Some(s),
                None => (!lock(&core).ap.armed()).then_some(1.0),
            };
            pace_lockstep(&mut pace, speed, now).await;
        }
        let done = summary.completed && cfg.stop.on_complete;
        let timed_out = cfg
            .stop
            .duration_s
            .is_some_and(|d| now as f64 / 1000.0 >= d);
        let sent = if control_tick || plays_fc {
            link.command(input).await
        } else {
            link.keep().await
        };
        if let Err(e) = sent {
            if cfg.lockstep {
                break Err(e.into());
            }
            // The next read finds the closed link and reconnects.
            eprintln!("sailmpc: {e}");
        }
        if done || timed_out {
            break Ok(());
        }
    };
    status.finish();
    {
        let mut c = lock(&core);
        if result.is_ok() {
            c.stopped_on_purpose();
        }
        summary.fallbacks = c.ap.fallbacks();
        summary.waypoints = waypoints(&c.ap, c.gcs.missions.mission(), &params);
    }
    summary.sim_time_s = clock.load(Ordering::Relaxed) as f64 / 1000.0;
    summary.wall_s = started.elapsed().as_secs_f64();
    summary.peak_rss_kb = peak_rss_kb();
    // Give the GCS task a moment to send what the last tick queued, then stop it.
    drop(tx);
    let _ = tokio::time::timeout(Duration::from_millis(500), gcs_task).await;
    result.map(|()| summary)
}

/// Connects to the vehicle again after `lost`, saying so to the ground stations, until it
/// answers (None: interrupted first).
async fn reconnect(
    vehicle: &Endpoint,
    link_cfg: LinkConfig,
    lost: &VehicleLinkError,
    tx: &Outbox,
    interrupted: &tokio::sync::Notify,
) -> Option<VehicleLink> {
    eprintln!("sailmpc: {lost}; reconnecting");
    let _ = tx.send(vec![status_text(
        MavSeverity::MAV_SEVERITY_CRITICAL,
        "Vehicle link lost: control paused, reconnecting",
    )]);
    let link = VehicleLink::reconnect(vehicle, link_cfg, interrupted).await?;
    eprintln!("sailmpc: vehicle link {vehicle} back");
    let _ = tx.send(vec![status_text(
        MavSeverity::MAV_SEVERITY_INFO,
        "Vehicle link back",
    )]);
    Some(link)
}

/// In lockstep, keeps simulated time to `speed` times the wall clock (None: as fast as the CPU
/// allows). `sim --lockstep` paces at 1 while the boat is disarmed, so that a script's or a
/// person's set-up (connect, upload, arm) costs the boat seconds of drifting, not the hundreds
/// of seconds it would at full speed, and not at all once armed; `sim` and `sim --speedup N`
/// pace at 1 or N throughout, which keeps the companion in lockstep however busy the machine
/// is (a companion that renews a 600 ms hold in wall time could not keep up at 50x). `pace`
/// holds the wall instant and vehicle time the spell at this speed began, and the speed.
async fn pace_lockstep(pace: &mut Option<(Instant, u64, f64)>, speed: Option<f64>, now_ms: u64) {
    let Some(speed) = speed.filter(|s| s.is_finite() && *s > 0.0) else {
        *pace = None;
        return;
    };
    if pace.is_some_and(|(_, _, s)| s != speed) {
        *pace = None;
    }
    let (wall0, sim0, _) = *pace.get_or_insert((Instant::now(), now_ms, speed));
    let due = wall0 + Duration::from_secs_f64(now_ms.saturating_sub(sim0) as f64 / 1000.0 / speed);
    tokio::time::sleep_until(due.into()).await;
}

/// Arms and starts the mission (home from the mission, or here).
fn auto_start(ap: &mut Autopilot, lat: f64, lon: f64) {
    if ap.home().is_none() {
        ap.set_home(crate::guidance::geo::GeoOrigin { lat, lon });
    }
    let armed = ap.arm(true, false);
    let auto = ap.set_mode(Mode::Auto);
    if let Err(why) = armed.and(auto) {
        eprintln!("sailmpc: warning: could not start the mission: {why}");
    }
}

fn record(
    summary: &mut RunSummary,
    ap: &Autopilot,
    snap: &Snapshot,
    events: &[Event],
    now_ms: u64,
) {
    let t = now_ms as f64 / 1000.0;
    for e in events {
        match e {
            Event::ItemReached(seq) => summary.arrivals.push((*seq, t)),
            Event::MissionComplete => summary.completed = true,
            _ => {}
        }
    }
    let (Some(s), Some((lat, lon)), Some(home)) = (snap.state, snap.lat_lon, ap.home()) else {
        return;
    };
    let (north, east) = home.to_local(lat, lon);
    summary.track.push(TrackPoint {
        t,
        north,
        east,
        heading_deg: s.heading.to_degrees(),
        heel_deg: s.heel.to_degrees(),
        surge: s.surge,
        sail_deg: snap.input.map(|u| u.sail.to_degrees()).unwrap_or(f64::NAN),
        rudder_deg: snap
            .input
            .map(|u| u.rudder.to_degrees())
            .unwrap_or(f64::NAN),
        cross_track: snap.nav.map(|n| n.cross_track).unwrap_or(f64::NAN),
        item: ap.current_item(),
        mode: ap.mode(),
    });
}

fn waypoints(ap: &Autopilot, mission: &Mission, params: &ParamStore) -> Vec<(f64, f64, f64)> {
    let Some(home) = ap.home() else {
        return Vec::new();
    };
    let default = params.read(&crate::guidance::WP_RADIUS);
    mission
        .items
        .iter()
        .skip(1)
        .filter(|i| i.has_position())
        .map(|i| {
            let (n, e) = home.to_local_e7(i.x, i.y);
            (
                n,
                e,
                if i.param2 > 0.0 {
                    f64::from(i.param2)
                } else {
                    default
                },
            )
        })
        .collect()
}

/// Which link the GCS task sends a message on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Via {
    /// By its target ([`Links::send`]).
    Routed,
    /// The ground stations' link only (their streams).
    Gcs,
    /// The companion's port only (its streams, its HEARTBEAT on the vehicle clock, the
    /// lockstep marker), in order.
    Port,
}

/// `out`, each to go by its target.
fn routed(out: Vec<Outgoing>) -> Vec<(Via, Outgoing)> {
    out.into_iter().map(|o| (Via::Routed, o)).collect()
}

/// The control loop's side of the GCS task's queue: one queue, so that what goes to a link
/// goes in the order it was queued.
struct Outbox(mpsc::UnboundedSender<Vec<(Via, Outgoing)>>);

impl Outbox {
    /// Queues messages to go by their targets.
    fn send(&self, out: Vec<Outgoing>) -> Result<(), ()> {
        if out.is_empty() {
            return Ok(());
        }
        self.0.send(routed(out)).map_err(|_| ())
    }

    /// Queues messages for one link.
    fn send_via(&self, via: Via, out: Vec<Outgoing>) -> Result<(), ()> {
        if out.is_empty() {
            return Ok(());
        }
        self.0
            .send(out.into_iter().map(|o| (via, o)).collect())
            .map_err(|_| ())
    }
}

/// The flight controller's links: the ground stations', and (when it plays the flight
/// controller) the companion's.
struct Links {
    gcs: GcsLink,
    port: Option<GcsLink>,
}

impl Links {
    /// Waits for the next datagram on either link: its messages and whether it came from the
    /// companion's port.
    async fn recv(&mut self) -> (std::io::Result<Vec<(mavlink::MavHeader, MavMessage)>>, bool) {
        match self.port.as_mut() {
            None => (self.gcs.recv().await, false),
            Some(port) => tokio::select! {
                r = self.gcs.recv() => (r, false),
                r = port.recv() => (r, true),
            },
        }
    }

    /// Sends `out`: what is for one link goes there; of the rest, replies to the companion
    /// (component 191, or an address heard on its port) go to the port only, other replies to
    /// the ground stations, broadcasts to both. Returns the frames sent on the ground-station
    /// link, for the tlog.
    async fn send(&mut self, out: &[(Via, Outgoing)]) -> Vec<Vec<u8>> {
        let Some(port) = self.port.as_mut() else {
            let out: Vec<Outgoing> = out.iter().map(|(_, o)| o.clone()).collect();
            return self.gcs.send(&out).await.unwrap_or_default();
        };
        let (mut to_gcs, mut to_port) = (Vec::new(), Vec::new());
        for (via, o) in out {
            let companion = o.target.1 == crate::vehicle_link::COMPANION_COMPONENT
                || (o.target != crate::protocol::BROADCAST && port.has_heard(o.target));
            if *via == Via::Port {
                to_port.push(o.clone());
            } else if *via == Via::Gcs {
                to_gcs.push(o.clone());
            } else if companion {
                to_port.push(o.clone());
            } else if o.target != crate::protocol::BROADCAST {
                to_gcs.push(o.clone());
            } else {
                to_gcs.push(o.clone());
                to_port.push(o.clone());
            }
        }
        let _ = port.send(&to_port).await;
        self.gcs.send(&to_gcs).await.unwrap_or_default()
    }
}

/// Handles the messages of one datagram from a ground station or the companion; the
/// messages to send, and those to pass to the other link ([`route`]).
fn inbound(
    core: &Mutex<Core>,
    msgs: Vec<(mavlink::MavHeader, MavMessage)>,
    routed: bool,
) -> (Vec<Outgoing>, Vec<(mavlink::MavHeader, MavMessage)>) {
    let mut out = Vec::new();
    let mut forward = Vec::new();
    for (header, msg) in msgs {
        let from = (
            u8::try_from(header.system_id).unwrap_or(0),
            header.component_id,
        );
        let mut guard = lock(core);
        let c = &mut *guard;
        if routed {
            let r = route(c.gcs.own(), target_of(&msg));
            if r.forward {
                forward.push((header, msg.clone()));
            }
            if !r.handle {
                continue;
            }
        }
        let wall_ms = c.wall_ms();
        let mut fx = c.gcs.handle(wall_ms, from, &msg, &mut c.ap, &c.snap);
        // The companion's HEARTBEAT is not a ground station's.
        if matches!(msg, MavMessage::HEARTBEAT(_)) && from.0 != c.gcs.own().0 {
            if let Some(ch) = c.failsafe.gcs_heartbeat(wall_ms) {
                fx.out
                    .push(status_text(MavSeverity::MAV_SEVERITY_INFO, ch.text()));
            }
        }
        if fx.params_changed {
            let store = c.gcs.params.store().clone();
            c.failsafe.set_params(&store);
        }
        if let Some(store) = &c.store {
            if fx.mission_changed {
                if let Err(e) = store.save_mission(c.gcs.missions.mission()) {
                    eprintln!("sailmpc: error: saving the mission: {e}");
                }
            }
            if fx.params_changed {
                if let Err(e) = store.save_params(c.gcs.params.store()) {
                    eprintln!("sailmpc: error: saving the parameters: {e}");
                }
            }
        }
        // After the mission: a crash between the two leaves a progress that names the old
        // mission, which is then not resumed.
        c.record_progress();
        out.extend(fx.out);
    }
    (out, forward)
}

/// The GCS task: inbound messages (routed between the two links when there is a companion
/// port), the outbox from the control loop, HEARTBEAT, polling.
async fn gcs_loop(
    mut links: Links,
    core: Arc<Mutex<Core>>,
    mut rx: mpsc::UnboundedReceiver<Vec<(Via, Outgoing)>>,
    mut tlog: Option<Tlog>,
    clock: Arc<AtomicU64>,
    markers: tokio::sync::watch::Sender<Option<u32>>,
) {
    let mut heartbeat = tokio::time::interval(Duration::from_secs(1));
    let mut poll = tokio::time::interval(Duration::from_millis(50));
    let two_links = links.port.is_some();
    let mut answered = None;
    loop {
        let out: Vec<(Via, Outgoing)> = tokio::select! {
            (r, from_port) = links.recv() => {
                let Ok(mut msgs) = r else { continue };
                if from_port {
                    // The companion's lockstep answers are for the control loop alone, and
                    // only once what came before them is answered (below).
                    msgs.retain(|(_, m)| match crate::sitl::lockstep::Marker::parse(m) {
                        Some(marker) => {
                            answered = Some(marker.time_boot_ms);
                            false
                        }
                        None => true,
                    });
                } else if let Some(t) = tlog.as_mut() {
                    for (header, msg) in &msgs {
                        let _ = t.message(clock.load(Ordering::Relaxed), *header, msg);
                    }
                }
                let (mut out, forward) = inbound(&core, msgs, two_links);
                if !forward.is_empty() {
                    let sent = if from_port {
                        links.gcs.forward(&forward).await.unwrap_or_default()
                    } else {
                        if let Some(p) = links.port.as_mut() {
                            let _ = p.forward(&forward).await;
                        }
                        Vec::new()
                    };
                    if let Some(t) = tlog.as_mut() {
                        let now = clock.load(Ordering::Relaxed);
                        for f in sent {
                            let _ = t.frame(now, &f);
                        }
                    }
                }
                if !from_port {
                    for frame in links.gcs.take_undecoded() {
                        let from = (u8::try_from(frame.header.system_id).unwrap_or(0), frame.header.component_id);
                        let what = lock(&core).gcs.undecodable(from, &frame);
                        match what {
                            Undecodable::Command { command, result } => {
                                if let Ok(bytes) = links.gcs.send_raw_ack(command, result, from).await {
                                    if let Some(t) = tlog.as_mut() {
                                        let _ = t.frame(clock.load(Ordering::Relaxed), &bytes);
                                    }
                                }
                            }
                            Undecodable::Messages(m) => out.extend(m),
                            Undecodable::Ignore => {}
                        }
                    }
                } else if let Some(p) = links.port.as_mut() {
                    // Nothing the companion sends is outside the dialect.
                    let _ = p.take_undecoded();
                }
                routed(out)
            }
            m = rx.recv() => match m {
                Some(out) => out,
                None => break,
            },
            _ = heartbeat.tick() => {
                // The ground stations' HEARTBEAT, on the wall clock; the companion gets its
                // own on the vehicle clock from the control loop (a wall-clock one would reach
                // it at a different vehicle time in every lockstep run).
                let hb = [Outgoing::broadcast(telemetry::heartbeat(&lock(&core).ap))];
                if let Ok(frames) = links.gcs.send(&hb).await {
                    if let Some(t) = tlog.as_mut() {
                        let now = clock.load(Ordering::Relaxed);
                        for f in frames {
                            let _ = t.frame(now, &f);
                        }
                    }
                }
                Vec::new()
            }
            _ = poll.tick() => {
                let mut c = lock(&core);
                let now = c.wall_ms();
                routed(c.gcs.poll(now))
            }
        };
        if !out.is_empty() {
            let frames = links.send(&out).await;
            if let Some(t) = tlog.as_mut() {
                let now = clock.load(Ordering::Relaxed);
                for f in frames {
                    let _ = t.frame(now, &f);
                }
            }
        }
        // The companion's answer lets time move on only now: the replies to what it sent
        // before it (a mission item it asked for) are out first, whatever the scheduling.
        if let Some(t) = answered.take() {
            markers.send_replace(Some(t));
        }
    }
    if let Some(t) = tlog.as_mut() {
        let _ = t.flush();
    }
}

/// In lockstep, whether the companion answers the flight controller's markers: it is waited
/// for from its first answer on, and no longer once it misses one (the flight controller's
/// own sailing carries on, as when a companion dies on a boat).
#[derive(Debug, Default)]
struct CompanionClock {
    answering: bool,
    /// Nothing heard yet: the companion may still be starting.
    first: bool,
}

/// How long a lockstep flight controller waits for its companion's answer, wall time.
const COMPANION_ANSWER_WAIT: Duration = Duration::from_secs(2);
/// How long it waits for the companion's first answer (its start, its mission download).
const COMPANION_START_WAIT: Duration = Duration::from_secs(10);
/// How often, while waiting, the marker goes out again.
const COMPANION_MARKER_AGAIN: Duration = Duration::from_millis(100);

impl CompanionClock {
    /// Waits until the companion has answered the marker for `now_ms` (bounded); a text to
    /// send when it stopped answering.
    /// `again` sends the marker once more: every COMPANION_MARKER_AGAIN while waiting, so that
    /// a marker sent before the companion's first message (the port knew no peer yet) or a
    /// lost datagram does not stall the run.
    async fn wait(
        &mut self,
        markers: &mut tokio::sync::watch::Receiver<Option<u32>>,
        now_ms: u64,
        again: impl Fn(),
    ) -> Option<&'static str> {
        if !self.answering {
            // Its first answer, or its first since it last missed one.
            self.answering = markers.has_changed().unwrap_or(false);
            if !self.answering {
                return None;
            }
        }
        let wait = if self.first {
            COMPANION_START_WAIT
        } else {
            COMPANION_ANSWER_WAIT
        };
        let deadline = tokio::time::Instant::now() + wait;
        loop {
            if markers
                .borrow_and_update()
                .is_some_and(|t| u64::from(t) >= now_ms)
            {
                self.first = false;
                return None;
            }
            let until = deadline.min(tokio::time::Instant::now() + COMPANION_MARKER_AGAIN);
            match tokio::time::timeout_at(until, markers.changed()).await {
                Ok(Ok(())) => continue,
                Err(_) if until < deadline => again(),
                _ => {
                    self.first = false;
                    // Until it answers again: its next marker makes it count once more.
                    self.answering = false;
                    return Some("Companion not answering: flight controller sails");
                }
            }
        }
    }
}

/// What the flight controller puts on its outputs: the companion's pulses where it holds
/// them, its own controller's elsewhere (None: nothing commanded).
fn fc_output(
    own: Option<crate::model::Input>,
    pulses: super::servo_gate::Pulses,
    servos: &crate::vehicle_link::ServoConfig,
) -> Option<crate::model::Input> {
    let own = own?;
    Some(crate::model::Input {
        rudder: pulses
            .rudder
            .map_or(own.rudder, |p| servos.rudder.angle(f64::from(p))),
        sail: pulses
            .sail
            .map_or(own.sail, |p| servos.sail.angle(f64::from(p))),
    })
}

/// The live status line: mode, waypoint, speed, heading error, heel, cross-track.
struct StatusLine {
    enabled: bool,
    tty: bool,
    last: Option<Instant>,
}

impl StatusLine {
    fn new(enabled: bool) -> Self {
        StatusLine {
            enabled,
            tty: std::io::stderr().is_terminal(),
            last: None,
        }
    }

    fn show(&mut self, ap: &Autopilot, snap: &Snapshot) {
        // A terminal gets a line rewritten five times a second; a log a line every 10 s.
        let every = if self.tty {
            Duration::from_millis(200)
        } else {
            Duration::from_secs(10)
        };
        if !self.enabled || self.last.is_some_and(|l| l.elapsed() < every) {
            return;
        }
        self.last = Some(Instant::now());
        let (speed, heel, err) = match (snap.state, snap.nav) {
            (Some(s), Some(n)) => (
                s.surge,
                s.heel.to_degrees(),
                wrap_pi(s.heading - n.heading_ref).to_degrees(),
            ),
            (Some(s), None) => (s.surge, s.heel.to_degrees(), f64::NAN),
            _ => (f64::NAN, f64::NAN, f64::NAN),
        };
        let xtrack = snap.nav.map(|n| n.cross_track).unwrap_or(f64::NAN);
        let line = format!(
            "t {:7.1} s  {:<6} {}  wp {}  speed {:4.2} m/s  hdg err {:6.1} deg  heel {:5.1} deg  xtrack {:6.1} m",
            snap.time_ms as f64 / 1000.0,
            ap.mode().name(),
            if ap.armed() { "ARMED   " } else { "disarmed" },
            ap.current_item(),
            speed,
            err,
            heel,
            xtrack
        );
        if self.tty {
            eprint!("\r{line}\x1b[K");
        } else {
            eprintln!("{line}");
        }
    }

    fn finish(&self) {
        if self.enabled && self.tty {
            eprintln!();
        }
    }
}
