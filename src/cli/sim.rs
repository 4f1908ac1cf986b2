//! `sailmpc sim`: the emulator and the companion together, one command. The scenario's mission
//! (the paper's four points by default) is loaded, the GCS link sends to UDP 14550, a status
//! line runs, and the run leaves a `.tlog`, a CSV track, a summary and an SVG of the track.
//!
//! Every run ends or is yours to end: `--auto` stops when the mission completes or at the time
//! limit (`--duration`, else the scenario's `duration_s`), and a mission not complete is said
//! with where, when and why, and exits [`super::EXIT_NOT_COMPLETE`]; without `--auto` a
//! ground station drives in real time until Ctrl-C (or `--duration`). Either way no output file
//! grows past LOG_FILE_MAX_MB.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use sailmpc::autopilot::scenario_mission;
use sailmpc::companion::behind::{self, BehindConfig};
use sailmpc::flight_controller::outcome::NotComplete;
use sailmpc::flight_controller::run::{
    run, CompanionConfig, CompanionPort, RunSummary, Stop, StopWhen,
};
use sailmpc::flight_controller::summary;
use sailmpc::guidance::geo::GeoOrigin;
use sailmpc::link::Endpoint;
use sailmpc::physics::vehicle::{DEFAULT_EPOCH_UNIX_US, DEFAULT_HOME};
use sailmpc::physics::{params as physics_params, Server, TimeMode, Vehicle, VehicleConfig};
use sailmpc::scenario::Scenario;

use super::params::ParamArgs;
use super::signing::SigningArgs;
use super::sim_firmware::{FirmwareArgs, SimOnFirmware};

/// Arguments of `sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Scenario: initial state, wind, home and the mission's waypoints.
    #[arg(long, default_value = "scenarios/four_point.toml")]
    scenario: PathBuf,
    /// The ground-station link: udpout:HOST:PORT or udpin:HOST:PORT.
    #[arg(long, default_value = "udpout:127.0.0.1:14550")]
    gcs: Endpoint,
    /// Where the physics serves the flight controller; port 0 picks a free one.
    #[arg(long, default_value = "tcpin:127.0.0.1:0")]
    physics: Endpoint,
    /// Deterministic and as fast as the CPU allows: time advances on the companion's markers.
    #[arg(long)]
    lockstep: bool,
    /// Simulated time this many times faster than the wall clock (without --lockstep; default
    /// 1, real time). With --ardupilot: the firmware's --speedup, its pace at most (default: as
    /// fast as it goes).
    #[arg(long, conflicts_with = "lockstep")]
    speedup: Option<f64>,
    /// Arm and start the mission at once, and stop when it completes or at the time limit (an
    /// unattended run): exit 0 when the mission completed, 3 when it did not.
    #[arg(long)]
    auto: bool,
    /// Stop after this much simulated time, s. Default: with --auto, the scenario's
    /// duration_s; without, none (the run is a ground station's, until Ctrl-C).
    #[arg(long)]
    duration: Option<f64>,
    /// Folder for the tlog, track, summary and state.
    #[arg(long, default_value = "out/sim")]
    out: PathBuf,
    /// Where the mission and parameters persist (default: OUT/state).
    #[arg(long)]
    state_dir: Option<PathBuf>,
    /// Seed of the emulator's sensor noise.
    #[arg(long, default_value_t = 0)]
    noise_seed: u64,
    /// No sensor noise.
    #[arg(long)]
    no_noise: bool,
    /// Print no live status line.
    #[arg(long)]
    quiet: bool,
    /// The flight controller's companion port (as ArduPilot's SERIAL2): the built-in
    /// companion connects here, or, with --no-companion, one you start
    /// (`sailmpc companion --behind-fc --vehicle udpout:HOST:PORT`).
    #[arg(long, default_value = "udpin:127.0.0.1:0")]
    companion_port: Endpoint,
    /// Start no companion: the flight controller sails with its own ArduPilot-style
    /// controller until a companion connects to --companion-port.
    #[arg(long)]
    no_companion: bool,
    /// The boat file the companion predicts with (default: the scenario's boat, the one the
    /// physics sails).
    #[arg(long, value_name = "FILE")]
    boat: Option<PathBuf>,
    #[command(flatten)]
    params: ParamArgs,
    #[command(flatten)]
    signing: SigningArgs,
    #[command(flatten)]
    firmware: FirmwareArgs,
}

/// The summary and the track's SVG (the track CSV and the tlog are written as the run goes).
fn write_outputs(dir: &Path, name: &str, s: &RunSummary) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let title = format!("sailmpc sim: {name}");
    std::fs::write(dir.join("summary.md"), summary::markdown(s, &title))?;
    std::fs::write(dir.join("track.svg"), summary::track_svg(s, &title))?;
    Ok(())
}

impl SimArgs {
    /// `--ardupilot`: the same mission with ArduPilot's firmware as the flight controller.
    /// Always unattended (the ground station arms it and starts AUTO), so a mission not
    /// complete exits as under `--auto`.
    fn run_on_firmware(&self, scenario: Scenario) -> anyhow::Result<()> {
        let mut physics = physics_params::store();
        if self.no_noise {
            physics_params::silence(&mut physics);
        }
        let duration_s = self.duration.unwrap_or(scenario.duration_s);
        let items = scenario.course.waypoints.len() as u16;
        let summary = self.firmware.run(SimOnFirmware {
            scenario,
            params: self.params.store()?,
            physics_params: physics,
            boat: self.boat.as_deref(),
            no_companion: self.no_companion,
            noise_seed: self.noise_seed,
            duration_s,
            speedup: self.speedup,
            out: &self.out,
            quiet: self.quiet,
        })?;
        if summary.completed {
            return Ok(());
        }
        let reached = summary.arrivals.iter().map(|&(s, _)| s).max().unwrap_or(0);
        Err(NotComplete {
            item: (reached + 1).min(items),
            items,
            time_s: summary.fc_time_s - summary.mission_start_s,
            reason: summary
                .stopped
                .clone()
                .unwrap_or_else(|| "stopped".to_string()),
            stop: Stop::TimeLimit,
        }
        .into())
    }

    /// Runs emulator and companion until the mission completes (--auto), the time limit, or
    /// Ctrl-C. A mission not complete is an error (`NotComplete`) when the run was
    /// unattended (--auto) or reached its time limit; a run its user stopped with Ctrl-C says
    /// the same and is not.
    pub fn run(self) -> anyhow::Result<()> {
        if let Some(x) = self.speedup {
            anyhow::ensure!(
                x.is_finite() && x > 0.0,
                "--speedup {x}: must be a number > 0"
            );
        }
        let speedup = self.speedup.unwrap_or(1.0);
        if let Some(d) = self.duration {
            anyhow::ensure!(
                d.is_finite() && d > 0.0,
                "--duration {d}: must be a time > 0 s"
            );
        }
        let scenario = Scenario::load(&self.scenario)?;
        if self.firmware.enabled() {
            return self.run_on_firmware(scenario);
        }
        // An unattended run ends: at its mission's end, or at the scenario's duration.
        let duration_s = self.duration.or(self.auto.then_some(scenario.duration_s));
        // The program's defaults, not the scenario's [params]: a sim is a boat to sail any
        // mission in (sailing guidance on); the paper's settings belong to the experiments.
        let params = self.params.store()?;
        // The flight controller sails with ArduPilot's sailing rules whenever the companion
        // does not (no companion, not in AUTO, a companion gone quiet); the companion sails
        // with the controller CTRL_TYPE chooses.
        let fc_params = self.params.flight_controller_store()?;
        let signing = self.signing.options()?;
        let (lat, lon) = scenario
            .home
            .map(|h| (h.lat_deg, h.lon_deg))
            .unwrap_or(DEFAULT_HOME);
        let home = GeoOrigin::from_degrees(lat, lon);
        let mut sim_store = physics_params::store();
        if self.no_noise {
            physics_params::silence(&mut sim_store);
        }
        let vehicle = Vehicle::new(
            &scenario,
            VehicleConfig {
                home,
                noise_seed: self.noise_seed,
                epoch_unix_us: DEFAULT_EPOCH_UNIX_US,
                ..Default::default()
            },
            sim_store,
        );
        // The physics runs in lockstep with the flight controller always, and the flight
        // controller with its companion: `--speedup` (and real time) paces the lockstep to the
        // wall clock, `--lockstep` lets it run as fast as it can once armed.
        let period_s = params.read(&sailmpc::control::MPC_T);
        let mode = TimeMode::Lockstep { period_s };
        let out = self.out.clone();
        let name = scenario.name.clone();
        let on_complete_out = out.clone();
        let on_complete_name = name.clone();
        let cfg_gcs = self.gcs.clone();
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?;
        let summary = runtime.block_on(async move {
            let server = Server::bind(&self.physics)
                .await
                .with_context(|| format!("binding {}", self.physics))?;
            let addr = server.local_addr()?;
            tokio::spawn(server.run(vehicle, mode));
            let vehicle_endpoint: Endpoint = format!("tcpout:{addr}").parse()?;
            eprintln!(
                "sailmpc sim: {} ({}), emulator on {addr}, GCS link {}; output in {}",
                scenario.name,
                if self.lockstep {
                    "lockstep".to_string()
                } else {
                    format!("{speedup}x real time")
                },
                cfg_gcs,
                out.display()
            );
            let (bound_tx, bound_rx) = tokio::sync::oneshot::channel();
            let companion_port = Some(CompanionPort {
                endpoint: self.companion_port.clone(),
                lockstep: !self.no_companion,
                bound: (!self.no_companion).then_some(bound_tx),
            });
            let cfg = CompanionConfig {
                vehicle: vehicle_endpoint,
                gcs: self.gcs,
                lockstep: true,
                speedup: (!self.lockstep).then_some(speedup),
                boat: scenario.boat.clone(),
                params: fc_params,
                state_dir: Some(self.state_dir.unwrap_or_else(|| out.join("state"))),
                resume: false,
                initial_mission: Some(scenario_mission(&scenario, &home)),
                tlog: Some(out.join("sim.tlog")),
                track: Some(out.join("track.csv")),
                status_line: !self.quiet,
                stop: StopWhen {
                    duration_s,
                    on_complete: self.auto,
                },
                auto_start: self.auto,
                on_complete: Some(Box::new(move |s: &RunSummary| {
                    if let Err(e) = write_outputs(&on_complete_out, &on_complete_name, s) {
                        eprintln!("sailmpc: error: writing the summary: {e:#}");
                    }
                })),
                signing,
                companion_port,
            };
            let fc = tokio::spawn(run(cfg));
            // The companion behind the flight controller, as on a boat: it reads the mission
            // and the mode from the flight controller and steers through its servo contract.
            let companion = match bound_rx.await {
                Ok(addr) => Some(tokio::spawn(behind::run(BehindConfig {
                    vehicle: format!("udpout:{addr}").parse()?,
                    boat: scenario.boat.clone(),
                    params,
                    duration_s: None,
                    lockstep: true,
                    // The sim's own tlog has the ground stations' view; the companion is
                    // stopped, not ended, when the run is over.
                    tlog: None,
                    pacer: None,
                    stop: None,
                }))),
                // --no-companion, or the flight controller failed first.
                Err(_) => None,
            };
            let summary = fc
                .await
                .map_err(|e| anyhow::anyhow!("flight controller: {e}"))?;
            if let Some(c) = companion {
                c.abort();
            }
            summary
        })?;
        write_outputs(&self.out, &name, &summary)?;
        let arrivals: Vec<String> = summary
            .arrivals
            .iter()
            .map(|(s, t)| format!("#{s} {t:.1} s"))
            .collect();
        let truncated = summary.truncated_text();
        println!(
            "sim: {}; {:.1} s simulated in {:.2} s ({:.0}x); reached {}; max cross-track {:.2} m; heel max {:.1} deg mean {:.1} deg; companion sailed {} of {} control periods; {}{}",
            summary.outcome(),
            summary.sim_time_s,
            summary.wall_s,
            summary.speedup(),
            if arrivals.is_empty() { "nothing".to_string() } else { arrivals.join(", ") },
            summary.max_cross_track(),
            summary.max_heel(),
            summary.mean_heel(),
            summary.companion_periods,
            summary.periods,
            summary.peak_rss_kb.map(|kb| format!("peak memory {:.1} MB", kb as f64 / 1024.0)).unwrap_or_default(),
            if truncated.is_empty() { String::new() } else { format!("; {truncated}") }
        );
        std::io::stdout().flush()?;
        match summary.not_complete {
            // Unattended, or stopped by its time limit: the run did not do what it was for.
            Some(n) if self.auto || n.stop == Stop::TimeLimit => Err(n.into()),
            Some(n) => {
                eprintln!("sailmpc: {n}");
                Ok(())
            }
            None => Ok(()),
        }
    }
}
