//! `sailmpc identify LOG --out boat.toml`: fit the boat file's scale factors to a log (the
//! project's CSV, a `.tlog` or an ArduPilot DataFlash `.BIN`) and write the fitted boat file,
//! a report and the fit's figure;
//! `sailmpc manoeuvre`: sail the identification manoeuvre on the emulator and write its log.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use sailmpc::identify::{
    add_noise, fit_figure_svg, identified_boat_toml, identify, looks_like_dataflash,
    manoeuvre_wind, parse_bin, parse_csv_log, report_markdown, sail_manoeuvre, BaseBoat,
    Coefficient, FitConfig, FitLog, LogRequirements, ManoeuvreConfig, SensorNoise,
};
use sailmpc::model::Boat;

use super::progress;

/// Arguments of `identify`.
#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// The log: the flight controller's DataFlash `.BIN` (known by its first bytes), a `.tlog`
    /// (MAVLink telemetry) or the project's CSV (any other extension).
    log: PathBuf,
    /// Where to write the fitted boat file; the report (.md) and the figure (.svg) go beside it.
    #[arg(long)]
    out: PathBuf,
    /// The boat file the scale factors apply to.
    #[arg(long, default_value = "boats/fujin.toml")]
    base: PathBuf,
    /// Coefficients to fit, comma-separated (default: all of sail_lift, sail_drag, resistance,
    /// hull_side_force, hull_yaw_moment, rudder, gm, roll_damping, yaw_damping).
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Name of the fitted boat in its file.
    #[arg(long, default_value = "identified")]
    name: String,
}

/// Arguments of `manoeuvre`.
#[derive(Debug, Args)]
pub struct ManoeuvreArgs {
    /// The emulator's boat (the boat being identified).
    #[arg(long, default_value = "boats/fujin.toml")]
    boat: PathBuf,
    /// Output CSV log.
    #[arg(long, default_value = "out/manoeuvre.csv")]
    out: PathBuf,
    /// True wind angles to sail, deg (positive: wind over starboard), comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        default_value = "60,90,120,150,-150,-120,-90,-60"
    )]
    angles: Vec<f64>,
    /// Heel above which the sail is eased, deg.
    #[arg(long, default_value_t = 20.0)]
    heel_limit: f64,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Log the exact state (no sensor noise).
    #[arg(long)]
    no_noise: bool,
}

/// Reads a log file into the fit's log. A file that starts with a DataFlash record header
/// (0xA3 0x95) is the flight controller's own log whatever its name; else `.tlog` is MAVLink
/// telemetry, and anything else the project's CSV. A `.bin` that does not start as DataFlash
/// is refused with its first bytes, not read as CSV.
pub fn read_log(path: &Path) -> anyhow::Result<FitLog> {
    let ext = |e: &str| path.extension().is_some_and(|x| x.eq_ignore_ascii_case(e));
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    if looks_like_dataflash(&bytes) || ext("bin") {
        let bin = parse_bin(&bytes).with_context(|| format!("log {}", path.display()))?;
        eprintln!("{}: {}", path.display(), bin.summary());
        return Ok(bin.log);
    }
    if ext("tlog") {
        return sailmpc::identify::parse_tlog(&bytes)
            .with_context(|| format!("log {}", path.display()));
    }
    let text = String::from_utf8(bytes).map_err(|e| {
        anyhow::anyhow!(
            "{}: not UTF-8 text (byte {})",
            path.display(),
            e.utf8_error().valid_up_to()
        )
    })?;
    parse_csv_log(&text).with_context(|| format!("log {}", path.display()))
}

fn read_base(path: &Path) -> anyhow::Result<BaseBoat> {
    if !path.exists() && path == Path::new("boats/fujin.toml") {
        return Ok(BaseBoat::fujin());
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(BaseBoat::from_toml(&text, path)?)
}

impl IdentifyArgs {
    /// Runs `identify`.
    pub fn run(self) -> anyhow::Result<()> {
        let base = read_base(&self.base)?;
        let log = read_log(&self.log)?;
        let mut cfg = FitConfig::default();
        if !self.only.is_empty() {
            cfg.free = self
                .only
                .iter()
                .map(|s| {
                    Coefficient::from_slug(s.trim())
                        .with_context(|| format!("--only: no coefficient {s:?}"))
                })
                .collect::<anyhow::Result<_>>()?;
        }
        let bar = progress::bar("fitting");
        // Two passes at most, each bounded by the solver's patience.
        let most = 2 * (cfg.patience + 2) * (cfg.free.len() + 1);
        let ident = identify(&base, &log, &LogRequirements::default(), &cfg, &|n| {
            bar.set_position((1000 * n / most).min(999) as u64)
        });
        bar.finish_and_clear();
        let ident =
            ident.with_context(|| format!("{} cannot identify the boat", self.log.display()))?;
        let toml = identified_boat_toml(&base, &ident, &self.name)?;
        let boat = Boat::from_toml(&toml, &self.out)?;
        if let Some(dir) = self.out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        std::fs::write(&self.out, &toml)
            .with_context(|| format!("writing {}", self.out.display()))?;
        let report = report_markdown(&ident);
        let md = self.out.with_extension("md");
        std::fs::write(&md, &report).with_context(|| format!("writing {}", md.display()))?;
        let svg = self.out.with_extension("svg");
        std::fs::write(&svg, fit_figure_svg(&base.boat, &boat, &log, &cfg))
            .with_context(|| format!("writing {}", svg.display()))?;
        println!("{report}");
        println!(
            "wrote {}, {} and {}",
            self.out.display(),
            md.display(),
            svg.display()
        );
        Ok(())
    }
}

impl ManoeuvreArgs {
    /// Runs `manoeuvre`.
    pub fn run(self) -> anyhow::Result<()> {
        let boat = Boat::load(&self.boat)?;
        anyhow::ensure!(
            !self.angles.is_empty()
                && self
                    .angles
                    .iter()
                    .all(|a| a.is_finite() && a.abs() <= 180.0),
            "--angles: give wind angles within +-180 deg"
        );
        let cfg = ManoeuvreConfig {
            wind_angles_deg: self.angles.clone(),
            heel_limit_deg: self.heel_limit,
            ..ManoeuvreConfig::default()
        };
        let bar = progress::bar("manoeuvre");
        // The manoeuvre's own trim comes from the reference boat: it does not know the boat.
        let mut series = sail_manoeuvre(
            &boat,
            &Boat::fujin(),
            &cfg,
            &manoeuvre_wind(&cfg),
            &mut progress::updater(&bar),
        );
        bar.finish_and_clear();
        let worst = series
            .samples
            .iter()
            .map(|s| s.state.heel.abs())
            .fold(0.0, f64::max);
        if !self.no_noise {
            add_noise(&mut series, &SensorNoise::default(), self.seed);
        }
        if let Some(dir) = self.out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let file =
            File::create(&self.out).with_context(|| format!("creating {}", self.out.display()))?;
        series.write_csv(BufWriter::new(file))?;
        println!(
            "sailed {:.0} s of zig-zags and sail sweeps at {} wind angles on {}; worst heel {:.1} deg (limit {:.0}); wrote {}",
            cfg.duration_s(),
            cfg.wind_angles_deg.len(),
            boat.name,
            worst.to_degrees(),
            self.heel_limit,
            self.out.display()
        );
        Ok(())
    }
}
