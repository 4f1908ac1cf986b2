//! `sailmpc companion`: the companion alone, pointed at a flight controller. With
//! `--behind-fc` it is component 191 behind ArduPilot Rover (the flight controller owns the
//! mission, the modes and the ground stations); without, it serves ground stations itself as
//! the vehicle, in front of `sailmpc physics` (the emulator's topology until it becomes a flight
//! controller too).

use std::path::PathBuf;

use clap::Args;

use sailmpc::companion::behind;
use sailmpc::flight_controller::run::{run, CompanionConfig, StopWhen};
use sailmpc::link::Endpoint;
use sailmpc::model::Boat;

use super::params::ParamArgs;
use super::signing::SigningArgs;

/// Arguments of `companion`.
#[derive(Debug, Args)]
pub struct CompanionArgs {
    /// The flight controller: tcpout:HOST:PORT (ArduPilot SITL, `sailmpc physics`), tcpin, udpin or udpout.
    #[arg(long, default_value = "tcpout:127.0.0.1:5760")]
    vehicle: Endpoint,
    /// The ground-station link: udpout:HOST:PORT (QGC and pymavlink listen on 14550) or udpin:HOST:PORT.
    #[arg(long, default_value = "udpout:127.0.0.1:14550")]
    gcs: Endpoint,
    /// Lockstep with `sailmpc physics --lockstep`.
    #[arg(long)]
    lockstep: bool,
    /// Boat file the controller predicts with.
    #[arg(long, default_value = "boats/fujin.toml")]
    boat: PathBuf,
    /// Where the mission and parameters persist across restarts.
    #[arg(long, default_value = "state")]
    state_dir: PathBuf,
    /// Telemetry log (.tlog): of the GCS link; with --behind-fc, of the link to the flight
    /// controller (its telemetry and the companion's commands, what `identify` reads).
    #[arg(long)]
    tlog: Option<PathBuf>,
    /// Stop after this much vehicle time, s.
    #[arg(long)]
    duration: Option<f64>,
    /// Print no live status line.
    #[arg(long)]
    quiet: bool,
    /// Arm and start the stored mission as soon as the boat's state is known (unattended).
    #[arg(long)]
    auto: bool,
    /// Component 191 behind a flight controller that owns the mission, modes and ground
    /// stations (ArduPilot Rover with ardupilot/scripts/sailmpc_servo.lua): no GCS link.
    #[arg(long, conflicts_with_all = ["auto", "lockstep", "signing_key_file", "signing_passphrase"])]
    behind_fc: bool,
    #[command(flatten)]
    params: ParamArgs,
    #[command(flatten)]
    signing: SigningArgs,
}

impl CompanionArgs {
    /// Runs the companion until Ctrl-C (or `--duration`).
    pub fn run(self) -> anyhow::Result<()> {
        let boat = Boat::load(&self.boat)?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?;
        if self.behind_fc {
            let cfg = behind::BehindConfig {
                vehicle: self.vehicle,
                boat,
                params: self.params.store()?,
                duration_s: self.duration,
                lockstep: self.lockstep,
                tlog: self.tlog,
                pacer: None,
                stop: None,
            };
            let s = runtime.block_on(behind::run(cfg))?;
            println!(
                "companion: {:.1} s of vehicle time, commanded {} control periods, {} items reached, {} fallbacks, {} mission downloads, {} reconnects",
                s.vehicle_time_s,
                s.periods_commanded,
                s.arrivals.len(),
                s.fallbacks,
                s.downloads,
                s.reconnects
            );
            return Ok(());
        }
        let cfg = CompanionConfig {
            vehicle: self.vehicle,
            gcs: self.gcs,
            lockstep: self.lockstep,
            speedup: None,
            boat,
            params: self.params.store()?,
            state_dir: Some(self.state_dir),
            resume: true,
            initial_mission: None,
            tlog: self.tlog,
            track: None,
            status_line: !self.quiet,
            stop: StopWhen {
                duration_s: self.duration,
                on_complete: self.auto,
            },
            auto_start: self.auto,
            on_complete: None,
            signing: self.signing.options()?,
            companion_port: None,
        };
        let summary = runtime.block_on(run(cfg))?;
        println!(
            "companion: {:.1} s of vehicle time, {} items reached, {} fallbacks",
            summary.sim_time_s,
            summary.arrivals.len(),
            summary.fallbacks
        );
        Ok(())
    }
}
