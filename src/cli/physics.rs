//! `sailmpc physics`: the boat's physics on a MAVLink endpoint, like ArduPilot's SITL on
//! tcpin:127.0.0.1:5760, in real time, sped up, or in lockstep with the companion.

use std::io::Write;
use std::path::PathBuf;
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::Context;
use clap::Args;

use sailmpc::link::Endpoint;
use sailmpc::physics::sensors::GeoOrigin;
use sailmpc::physics::vehicle::{DEFAULT_EPOCH_UNIX_US, DEFAULT_HOME};
use sailmpc::physics::{params, Server, TimeMode, Vehicle, VehicleConfig};
use sailmpc::protocol::parm_file;
use sailmpc::scenario::Scenario;

/// Arguments of `physics`.
#[derive(Debug, Args)]
pub struct PhysicsArgs {
    /// Scenario file: initial state, wind schedule, home (TOML).
    #[arg(long, default_value = "scenarios/four_point.toml")]
    scenario: PathBuf,
    /// Where to serve: tcpin:HOST:PORT, udpin:HOST:PORT or udpout:HOST:PORT.
    #[arg(long, default_value = "tcpin:127.0.0.1:5760")]
    endpoint: Endpoint,
    /// Run simulated time this many times faster than the wall clock.
    #[arg(long, default_value_t = 1.0, conflicts_with = "lockstep")]
    speedup: f64,
    /// Advance time only on the companion's LOCKSTEP markers (deterministic, CPU-bound).
    #[arg(long)]
    lockstep: bool,
    /// Lockstep control period: simulated seconds per marker unless the marker says.
    #[arg(long, default_value_t = 0.5)]
    period: f64,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 0)]
    noise_seed: u64,
    /// Turn every sensor noise off (SIM_*_NOISE = 0), after the parameter file.
    #[arg(long)]
    no_noise: bool,
    /// Home as LAT,LON in degrees; overrides the scenario's [home].
    #[arg(long, value_parser = parse_home, allow_hyphen_values = true)]
    home: Option<(f64, f64)>,
    /// Parameter file (.parm, ArduPilot format) with SIM_* values.
    #[arg(long)]
    param_file: Option<PathBuf>,
    /// MAVLink system id of the vehicle.
    #[arg(long, default_value_t = 1)]
    sysid: u8,
}

fn parse_home(s: &str) -> Result<(f64, f64), String> {
    let err = || format!("`{s}`: expected LAT,LON in degrees, e.g. -35.363,149.165");
    let (lat, lon) = s.split_once(',').ok_or_else(err)?;
    let lat: f64 = lat.trim().parse().map_err(|_| err())?;
    let lon: f64 = lon.trim().parse().map_err(|_| err())?;
    if !(lat.abs() <= 90.0 && lon.abs() <= 180.0) {
        return Err(err());
    }
    Ok((lat, lon))
}

impl PhysicsArgs {
    /// Runs the emulator until interrupted.
    pub fn run(self) -> anyhow::Result<()> {
        anyhow::ensure!(
            self.speedup.is_finite() && self.speedup > 0.0,
            "--speedup {}: must be a number > 0",
            self.speedup
        );
        anyhow::ensure!(
            self.period.is_finite() && self.period > 0.0 && self.period <= 3600.0,
            "--period {}: must be 0 < period <= 3600 s",
            self.period
        );
        let scenario = Scenario::load(&self.scenario)?;
        let mut store = params::store();
        if let Some(path) = &self.param_file {
            let entries = parm_file::load(path)?;
            parm_file::apply(&mut store, &entries)
                .with_context(|| format!("applying {}", path.display()))?;
        }
        if self.no_noise {
            params::silence(&mut store);
        }
        let (lat, lon) = self
            .home
            .or(scenario.home.map(|h| (h.lat_deg, h.lon_deg)))
            .unwrap_or(DEFAULT_HOME);
        // Lockstep runs must repeat exactly, so their clock starts at a fixed date.
        let epoch_unix_us = if self.lockstep {
            DEFAULT_EPOCH_UNIX_US
        } else {
            SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(DEFAULT_EPOCH_UNIX_US, |d| d.as_micros() as u64)
        };
        let config = VehicleConfig {
            system_id: self.sysid,
            home: GeoOrigin::from_degrees(lat, lon),
            noise_seed: self.noise_seed,
            epoch_unix_us,
            ..Default::default()
        };
        let vehicle = Vehicle::new(&scenario, config, store);
        let mode = if self.lockstep {
            TimeMode::Lockstep {
                period_s: self.period,
            }
        } else {
            TimeMode::RealTime {
                speedup: self.speedup,
            }
        };
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        runtime.block_on(async {
            let server = Server::bind(&self.endpoint)
                .await
                .with_context(|| format!("binding {}", self.endpoint))?;
            let clock = match mode {
                TimeMode::Lockstep { period_s } => format!("lockstep, {period_s} s per marker"),
                TimeMode::RealTime { speedup } => format!("{speedup}x real time"),
            };
            // The first line names the bound address, so scripts and tests can use port 0.
            println!(
                "sailmpc physics: {} on {} ({clock}), home {lat:.6},{lon:.6}",
                scenario.name,
                server.local_addr()?,
            );
            std::io::stdout().flush()?;
            tokio::select! {
                r = server.run(vehicle, mode) => r.context("serving"),
                r = tokio::signal::ctrl_c() => r.context("waiting for Ctrl-C"),
            }
        })
    }
}
