//! `sailmpc physics`: the boat's physics on a MAVLink endpoint, like ArduPilot's SITL on
//! tcpin:127.0.0.1:5760, in real time, sped up, or in lockstep with the companion; or, with
//! `--json`, behind the real ArduPilot firmware as its JSON physics backend
//! (`ardurover --model JSON:127.0.0.1`, docs/json_physics.md).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::Context;
use clap::Args;
use tokio::sync::mpsc;

use sailmpc::link::Endpoint;
use sailmpc::model::{wrap_2pi, Boat};
use sailmpc::physics::json::track::TrackWriter;
use sailmpc::physics::json::{Command, Hooks, JsonConfig, JsonPhysics, JsonServer, Report};
use sailmpc::physics::sensors::GeoOrigin;
use sailmpc::physics::vehicle::{DEFAULT_EPOCH_UNIX_US, DEFAULT_HOME};
use sailmpc::physics::{params, Server, TimeMode, Vehicle, VehicleConfig};
use sailmpc::protocol::params::ParamStore;
use sailmpc::protocol::parm_file;
use sailmpc::scenario::Scenario;

/// ArduPilot's JSON backend sends to this port plus 10 per instance (`-I`).
const JSON_BASE_PORT: u16 = 9002;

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
    /// Serve ArduPilot SITL's JSON physics protocol on this UDP address instead of MAVLink
    /// (ardurover --model JSON:127.0.0.1 -I N sends to port 9002 + 10 N; port 0 picks one).
    #[arg(long, value_name = "ADDR:PORT",
          conflicts_with_all = ["endpoint", "lockstep", "speedup", "period", "sysid"])]
    json: Option<SocketAddr>,
    /// Boat file for the physics instead of the scenario's.
    #[arg(long)]
    boat: Option<PathBuf>,
    /// With --json: write the truth (state, servos, wind) to this CSV file.
    #[arg(long, requires = "json")]
    track: Option<PathBuf>,
    /// With --track: physics seconds between rows (0: every frame).
    #[arg(long, default_value_t = 0.1, requires = "track")]
    track_every: f64,
    /// With --json: stop at this physics time, s (else at Ctrl-C).
    #[arg(long, requires = "json")]
    duration: Option<f64>,
    /// With --json: release the held boat at this physics time, s (else when a line is read
    /// on standard input, e.g. Enter).
    #[arg(long, requires = "json")]
    release_at: Option<f64>,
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
        let mut scenario = Scenario::load(&self.scenario)?;
        if let Some(path) = &self.boat {
            scenario.boat = Boat::load(path)?;
        }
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
        if let Some(addr) = self.json {
            return self.run_json(addr, &scenario, &store, (lat, lon));
        }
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

impl PhysicsArgs {
    /// `--json`: ArduPilot's JSON physics until Ctrl-C or --duration; prints the counters.
    fn run_json(
        &self,
        addr: SocketAddr,
        scenario: &Scenario,
        store: &ParamStore,
        (lat, lon): (f64, f64),
    ) -> anyhow::Result<()> {
        for (name, v) in [
            ("--duration", self.duration),
            ("--release-at", self.release_at),
        ] {
            if let Some(v) = v {
                anyhow::ensure!(
                    v.is_finite() && v >= 0.0,
                    "{name} {v}: must be a time >= 0 s"
                );
            }
        }
        anyhow::ensure!(
            self.track_every.is_finite() && self.track_every >= 0.0,
            "--track-every {}: must be a time >= 0 s",
            self.track_every
        );
        let physics = JsonPhysics::new(scenario, JsonConfig::from_params(store, self.noise_seed));
        let track = match &self.track {
            Some(path) => {
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir)
                        .with_context(|| format!("creating {}", dir.display()))?;
                }
                let file =
                    File::create(path).with_context(|| format!("creating {}", path.display()))?;
                Some((path.clone(), file))
            }
            None => None,
        };
        let heading = wrap_2pi(scenario.initial.state().heading).to_degrees();
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        runtime.block_on(async {
            let server = JsonServer::bind(addr)
                .await
                .with_context(|| format!("binding UDP {addr}"))?;
            let bound = server.local_addr()?;
            println!(
                "sailmpc physics: {} on {bound} (ArduPilot JSON backend), home {lat:.6},{lon:.6}",
                scenario.name
            );
            let instance = bound
                .port()
                .checked_sub(JSON_BASE_PORT)
                .filter(|d| d % 10 == 0)
                .map_or_else(|| "(no -I sends to this port)".to_string(), |d| (d / 10).to_string());
            println!(
                "sailmpc physics: run ardurover --model JSON:{} -I {instance} --home {lat:.6},{lon:.6},0,{heading:.0} \
                 --defaults ardupilot/fujin.parm -w",
                bound.ip()
            );
            let release = match self.release_at {
                Some(t) => format!("at {t} s of physics time"),
                None => "when a line is read on standard input".to_string(),
            };
            println!("sailmpc physics: the boat is held at the start; it is released {release}");
            std::io::stdout().flush()?;

            let (cmd_tx, cmd_rx) = mpsc::channel(8);
            let (truth_tx, writer) = match track {
                Some((path, file)) => {
                    let (tx, rx) = mpsc::channel(1 << 16);
                    (Some(tx), Some(tokio::spawn(write_track(path, file, rx))))
                }
                None => (None, None),
            };
            if self.release_at.is_none() {
                release_on_a_line(cmd_tx.clone());
            }
            let hooks = Hooks {
                commands: Some(cmd_rx),
                truth: truth_tx,
                truth_every_s: self.track_every,
                until_s: self.duration,
                release_at_s: self.release_at,
                ..Hooks::default()
            };
            let run = server.run(physics, hooks);
            tokio::pin!(run);
            let report = tokio::select! {
                r = &mut run => r,
                r = tokio::signal::ctrl_c() => {
                    r.context("waiting for Ctrl-C")?;
                    let _ = cmd_tx.send(Command::Stop).await;
                    run.await
                }
            }
            .context("serving")?;
            if let Some(writer) = writer {
                writer.await.context("the track writer")??;
            }
            println!("{}", counters(&report));
            Ok(())
        })
    }
}

/// Releases the boat at the first line read on standard input (nothing at its end). A thread
/// of its own, not the runtime's: a read that never returns must not hold up the exit.
fn release_on_a_line(tx: mpsc::Sender<Command>) {
    std::thread::spawn(move || {
        let mut line = String::new();
        if matches!(std::io::stdin().read_line(&mut line), Ok(n) if n > 0) {
            let _ = tx.blocking_send(Command::Release(None));
        }
    });
}

/// Writes the truth samples to the track file until the physics ends.
async fn write_track(
    path: PathBuf,
    file: File,
    mut rx: mpsc::Receiver<sailmpc::physics::json::TruthSample>,
) -> anyhow::Result<()> {
    let mut w = TrackWriter::new(BufWriter::new(file));
    while let Some(s) = rx.recv().await {
        w.write(&s)
            .with_context(|| format!("writing {}", path.display()))?;
        // Flushed whenever it has caught up, so the file is live (`tail -f`, tests).
        if rx.is_empty() {
            w.flush()
                .with_context(|| format!("writing {}", path.display()))?;
        }
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))
}

/// The end-of-run line.
fn counters(r: &Report) -> String {
    let p = &r.physics;
    let e = &r.edge;
    let launch = r.launch.map_or(
        "the boat held (not released since ArduPilot last started)".to_string(),
        |l| {
            format!(
                "released at {:.3} s, mission start {:.3} s",
                l.released_at_s, l.mission_start_s
            )
        },
    );
    format!(
        "sailmpc physics: {} frames, {} answered again, {} resends absorbed, {} bad packets, \
         {} ArduPilot restarts, {} replies, {} track samples dropped, {} gate timeouts; \
         physics time {:.3} s; {launch}",
        p.frames,
        p.repeats,
        e.absorbed,
        p.bad_packets,
        p.restarts,
        e.replies,
        e.truth_dropped,
        e.gate_timeouts,
        r.time_s
    )
}
