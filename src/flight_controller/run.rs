//! The flight controller running: a control loop on the vehicle's clock and a GCS task on the
//! wall clock ([`super::gcs_task`]), sharing the autopilot and the GCS session behind one lock
//! ([`super::shared`]).
//!
//! The loop is a `select!` between the vehicle link's next tick and Ctrl-C. Each tick (one
//! control period in lockstep, 100 ms in real time): fold the vehicle's telemetry into the
//! snapshot; run the autopilot's guarded step (`crate::autopilot::guard`: the failsafes, the
//! step when a period is due, the heel limit); turn its events and the streams due into
//! messages; playing the flight controller, lay the companion's pulses over its own outputs
//! ([`super::companion_port`]); send the servo commands (and, in lockstep, the marker that
//! lets simulated time advance). A lost link is reconnected in real time.

use std::path::PathBuf;
use std::sync::atomic::AtomicU64;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use mavlink::dialects::ardupilotmega::MavSeverity;
use tokio::sync::mpsc;

use crate::autopilot::failsafe::{Failsafe, FS_SENS_TIMEOUT};
use crate::autopilot::Autopilot;
use crate::link::Endpoint;
use crate::model::Boat;
use crate::params::{ParamDef, ParamStore};
use crate::protocol::mission::Mission;
use crate::protocol::{status_text, Outgoing};
use crate::vehicle_link::{
    listen_for_ctrl_c, LinkConfig, ServoMode, VehicleLink, COMPANION_COMPONENT, SYSID_THISMAV,
};

use super::control_loop::{ControlLoop, Next};
use super::gcs::GcsSession;
use super::gcs_link::GcsLink;
use super::gcs_signing::SigningOptions;
use super::gcs_task::{gcs_loop, Links, Outbox, Via};
pub use super::outcome::{NotComplete, Stop};
use super::persist::StateDir;
use super::resume::{self, Recorder};
use super::shared::{lock, Core};
use super::summary::TrackCsv;
pub use super::summary::{RunSummary, TrackPoint};
use super::telemetry::Snapshot;
use crate::link::{capped, Tlog};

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
    /// Telemetry log of the GCS link (at most LOG_FILE_MAX_MB).
    pub tlog: Option<PathBuf>,
    /// The track CSV, one row per control period, written as the run goes (at most
    /// LOG_FILE_MAX_MB).
    pub track: Option<PathBuf>,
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

/// Runs the flight controller until `cfg.stop` (or Ctrl-C, or a link failure).
pub async fn run(mut cfg: CompanionConfig) -> anyhow::Result<RunSummary> {
    let started = Instant::now();
    let (params, core, boot_texts) = boot(&cfg)?;
    let own = lock(&core).gcs.own();
    // One listener for the whole run, from before the first HEARTBEAT goes out (a script may
    // interrupt as soon as it sees one): a Ctrl-C that arrives while the loop is busy outside
    // the select (most of the time, in lockstep) is kept until the loop next waits.
    let interrupted = Arc::new(tokio::sync::Notify::new());
    listen_for_ctrl_c(interrupted.clone())?;
    let (links, tlog) = open_links(&mut cfg, own, &params).await?;
    let track_csv = match &cfg.track {
        Some(path) => Some(
            TrackCsv::create(path, capped::max_bytes(&params))
                .with_context(|| format!("creating {}", path.display()))?,
        ),
        None => None,
    };
    let clock = Arc::new(AtomicU64::new(0));
    let (marker_tx, markers) = tokio::sync::watch::channel(None::<u32>);
    let (tx, rx) = mpsc::unbounded_channel::<Vec<(Via, Outgoing)>>();
    let tx = Outbox(tx);
    let _ = tx.send(boot_texts);
    let plays_fc = links.port.is_some();
    let gcs_task = tokio::spawn(gcs_loop(
        links,
        core.clone(),
        rx,
        tlog,
        clock.clone(),
        marker_tx,
    ));

    let mut link_cfg =
        LinkConfig::from_params(&params, (own.0, COMPANION_COMPONENT), cfg.lockstep)?;
    if !cfg.lockstep {
        // A vehicle that falls silent must trip the data failsafe, not end the program.
        link_cfg.tick_timeout = Duration::from_secs_f64(params.read(&FS_SENS_TIMEOUT));
    }
    if plays_fc {
        link_cfg.servos.mode = ServoMode::FcOutputs;
    }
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
    let mut fc = ControlLoop::new(
        &mut cfg,
        &params,
        link_cfg,
        plays_fc,
        core.clone(),
        tx,
        markers,
        clock,
        started,
        track_csv,
    );
    let result: anyhow::Result<()> = loop {
        let tick = tokio::select! {
            t = link.next_tick(fc.tick_ms) => t,
            _ = interrupted.notified() => break Ok(()),
        };
        let tick = match tick {
            Ok(t) => t,
            Err(e) => match fc
                .link_trouble(e, &mut link, &cfg.vehicle, &interrupted)
                .await
            {
                Ok(Next::Go) => continue,
                Ok(Next::Stop) => break Ok(()),
                Err(e) => break Err(e),
            },
        };
        match fc.period(&tick, &mut link, &mut cfg).await {
            Ok(Next::Go) => {}
            Ok(Next::Stop) => break Ok(()),
            Err(e) => break Err(e),
        }
    };
    let mut summary = fc.finish(result.is_ok(), &params);
    // Give the GCS task a moment to send what the last tick queued, then stop it.
    drop(fc);
    let _ = tokio::time::timeout(Duration::from_millis(500), gcs_task).await;
    // The tlog may have filled with those last messages.
    summary.truncated = lock(&core).logs_full.clone();
    result.map(|()| summary)
}

/// The state directory, the mission and parameters it keeps, the autopilot resumed from its
/// progress, and the GCS session: everything before the first socket. Returns the parameters,
/// the shared core, and the texts to send once a ground station can hear them.
fn boot(cfg: &CompanionConfig) -> anyhow::Result<(ParamStore, Arc<Mutex<Core>>, Vec<Outgoing>)> {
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
    let own = (
        params.read(&SYSID_THISMAV) as u8,
        params.read(&GCS_COMP_ID) as u8,
    );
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
        watch: Default::default(),
        logs_full: Vec::new(),
    }));
    lock(&core).record_progress();
    Ok((params, core, boot_texts))
}

/// Binds the ground stations' link (announced on stdout, so that scripts and tests can use
/// port 0 and read the port back), the companion port if asked for, and opens the tlog.
async fn open_links(
    cfg: &mut CompanionConfig,
    own: (u8, u8),
    params: &ParamStore,
) -> anyhow::Result<(Links, Option<Tlog>)> {
    let gcs_link =
        GcsLink::bind_signed(&cfg.gcs, own, cfg.signing.clone(), cfg.state_dir.as_deref())
            .await
            .with_context(|| format!("GCS link {}", cfg.gcs))?;
    println!("sailmpc: GCS link on {}", gcs_link.local_addr()?);
    std::io::Write::flush(&mut std::io::stdout())?;
    let tlog = match &cfg.tlog {
        Some(path) => {
            let epoch = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_micros() as u64)
                .unwrap_or(0);
            Some(
                Tlog::create(path, epoch, capped::max_bytes(params))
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
    Ok((
        Links {
            gcs: gcs_link,
            port,
        },
        tlog,
    ))
}
