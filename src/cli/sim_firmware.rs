//! `sailmpc sim --ardupilot [PATH]`: the main job with ArduPilot Rover's real SITL firmware as
//! the flight controller, on our boat physics through its JSON backend, the companion behind it
//! on SERIAL1 (or, with `--no-companion`, ArduPilot sailing alone). The options shared with the
//! emulator's `sim` (scenario, duration, noise, output folder, parameters) mean the same here.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use sailmpc::firmware::process::locate;
use sailmpc::firmware::report;
use sailmpc::firmware::run::{run, FirmwareSummary, RunConfig};
use sailmpc::model::Boat;
use sailmpc::params::{parm_file, ParamStore};
use sailmpc::scenario::Scenario;

/// The firmware's options of `sim`.
#[derive(Debug, Args, Default)]
pub struct FirmwareArgs {
    /// Run ArduPilot Rover's SITL firmware as the flight controller: PATH is an `ardurover`
    /// binary or a folder holding bin/ardurover (default: $SAILMPC_ARDUPILOT).
    #[arg(long, value_name = "PATH", num_args = 0..=1, default_missing_value = "")]
    ardupilot: Option<PathBuf>,
    /// An ArduPilot parameter file loaded after ardupilot/fujin.parm (repeatable).
    #[arg(long = "fc-params", value_name = "FILE", requires = "ardupilot")]
    fc_files: Vec<PathBuf>,
    /// One ArduPilot parameter, e.g. `--fc-set ATC_STR_RAT_P=0.3` (repeatable, after the files).
    #[arg(long = "fc-set", value_name = "NAME=VALUE", requires = "ardupilot")]
    fc_assignments: Vec<String>,
}

/// What the rest of `sim`'s options say, for a run on the firmware.
pub struct SimOnFirmware<'a> {
    /// The scenario (the physics' boat is its boat).
    pub scenario: Scenario,
    /// The companion's parameters.
    pub params: ParamStore,
    /// The physics' parameters.
    pub physics_params: ParamStore,
    /// The companion's boat file, if not the scenario's.
    pub boat: Option<&'a Path>,
    /// Start no companion.
    pub no_companion: bool,
    /// Seed of the noise.
    pub noise_seed: u64,
    /// Mission time limit, s.
    pub duration_s: f64,
    /// The firmware's pace cap (None: as fast as it goes).
    pub speedup: Option<f64>,
    /// The output folder.
    pub out: &'a Path,
    /// Less on stderr.
    pub quiet: bool,
}

/// The firmware's `--speedup` when none is asked for: the fastest pace it can keep.
const FULL_PACE: f64 = 1000.0;

impl FirmwareArgs {
    /// Whether `--ardupilot` was given.
    pub fn enabled(&self) -> bool {
        self.ardupilot.is_some()
    }

    /// The ArduPilot parameter files after the built-in ones: the user's files, then one with
    /// the single assignments; each line checked for the NAME VALUE form.
    fn fc_defaults(&self) -> anyhow::Result<Vec<(String, String)>> {
        let mut out = Vec::new();
        for (i, f) in self.fc_files.iter().enumerate() {
            let text =
                std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
            parm_file::parse(&text).map_err(|e| anyhow::anyhow!("{}: {e}", f.display()))?;
            out.push((format!("user{i}.parm"), text));
        }
        if !self.fc_assignments.is_empty() {
            let mut text = String::new();
            for a in &self.fc_assignments {
                let Some((name, value)) = a.split_once('=') else {
                    anyhow::bail!("--fc-set {a}: expected NAME=VALUE");
                };
                let v: f64 = value
                    .trim()
                    .parse()
                    .map_err(|_| anyhow::anyhow!("--fc-set {a}: {value} is not a number"))?;
                anyhow::ensure!(v.is_finite(), "--fc-set {a}: {value} is not finite");
                text.push_str(&format!("{} {}\n", name.trim(), value.trim()));
            }
            out.push(("fc_set.parm".to_string(), text));
        }
        Ok(out)
    }

    /// Runs the mission on the firmware and prints the summary line.
    pub fn run(&self, sim: SimOnFirmware<'_>) -> anyhow::Result<FirmwareSummary> {
        let given = self
            .ardupilot
            .as_deref()
            .filter(|p| !p.as_os_str().is_empty());
        let binary = locate(given)?;
        let companion = if sim.no_companion {
            None
        } else {
            Some(match sim.boat {
                Some(p) => Boat::load(p)?,
                None => sim.scenario.boat.clone(),
            })
        };
        let name = sim.scenario.name.clone();
        let cfg = RunConfig {
            binary,
            scenario: sim.scenario,
            physics_params: sim.physics_params,
            noise_seed: sim.noise_seed,
            params: sim.params,
            companion,
            fc_defaults: self.fc_defaults()?,
            out: sim.out.to_path_buf(),
            duration_s: sim.duration_s,
            speedup: sim.speedup.unwrap_or(FULL_PACE),
            quiet: sim.quiet,
        };
        if !sim.quiet {
            eprintln!(
                "sailmpc sim: {name} on ArduPilot's firmware {} ({}), output in {}",
                cfg.binary.display(),
                if cfg.companion.is_some() {
                    "with the companion"
                } else {
                    "ArduPilot alone"
                },
                cfg.out.display()
            );
        }
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?;
        let out = cfg.out.clone();
        let radius = cfg.scenario.course.acceptance_radius_m;
        let cap = sailmpc::link::capped::max_bytes(&cfg.params);
        let summary = runtime.block_on(run(cfg))?;
        write_outputs(&out, &name, &summary, radius, cap)?;
        print_line(&summary);
        Ok(summary)
    }
}

/// `track.csv` (every truth sample, the held start and the launch included), `summary.md`,
/// `track.svg` and `heel.svg` in `dir` (the tlogs and the firmware's own folder are there
/// already).
fn write_outputs(
    dir: &Path,
    name: &str,
    s: &FirmwareSummary,
    radius: f64,
    cap: u64,
) -> anyhow::Result<()> {
    let title = format!("sailmpc sim --ardupilot: {name}");
    let path = dir.join("track.csv");
    let mut track = sailmpc::physics::json::track::TrackWriter::new(Vec::new());
    for t in &s.truth {
        track.write(t)?;
    }
    let mut csv = track.into_inner()?;
    let cap = usize::try_from(cap).unwrap_or(usize::MAX);
    if csv.len() > cap {
        // Whole rows up to LOG_FILE_MAX_MB.
        let end = csv[..cap]
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |i| i + 1);
        csv.truncate(end);
        eprintln!("sailmpc sim: {} stopped at LOG_FILE_MAX_MB", path.display());
    }
    std::fs::write(&path, csv).with_context(|| format!("writing {}", path.display()))?;
    let label = if s.companion.is_some() {
        "companion"
    } else {
        "ArduPilot"
    };
    let runs = [(label, s)];
    for (file, text) in [
        ("summary.md", report::markdown(s, &title)),
        ("track.svg", report::track_svg(&runs, &title, radius)),
        ("heel.svg", report::heel_svg(&runs, &title)),
    ] {
        let path = dir.join(file);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// The one-line summary, as `sim` prints it for the emulator.
fn print_line(s: &FirmwareSummary) {
    let arrivals: Vec<String> = s
        .arrivals
        .iter()
        .map(|(seq, t)| format!("#{seq} {t:.1} s"))
        .collect();
    let share = s
        .companion_share()
        .map(|f| format!("companion sailed {:.0} % of the control periods", f * 100.0))
        .unwrap_or_else(|| "ArduPilot alone".to_string());
    println!(
        "sim (ArduPilot firmware): {}; {:.1} s of mission in {:.2} s wall ({:.2} s in all); reached {}; summed mean cross-track {:.2} m; heel max {:.1} deg mean {:.1} deg; tacks {}; {share}",
        if s.completed { "mission complete".to_string() } else { format!("mission not complete ({})", s.stopped.as_deref().unwrap_or("stopped")) },
        s.metrics.marks.iter().flatten().last().copied().unwrap_or(s.fc_time_s - s.mission_start_s),
        s.mission_wall_s,
        s.wall_s,
        if arrivals.is_empty() { "nothing".to_string() } else { arrivals.join(", ") },
        s.metrics.summed_xtrack(),
        s.metrics.max_heel_deg,
        s.metrics.mean_heel_deg,
        s.metrics.tacks,
    );
}
