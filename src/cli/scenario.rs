//! `sailmpc scenario run FILE`: integrate a scenario with a fixed sail and rudder and write its
//! time series as CSV (the way to look at the bare model before any controller is involved).

use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Subcommand};

use sailmpc::model::Input;
use sailmpc::scenario::{run_fixed_input, Scenario};

use super::progress;

/// Scenario subcommands.
#[derive(Debug, Subcommand)]
pub enum ScenarioCommand {
    /// Run a scenario with fixed sail and rudder and write a CSV time series.
    Run(RunArgs),
}

/// Arguments of `scenario run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Scenario file (TOML), e.g. scenarios/sidewind.toml.
    file: PathBuf,
    /// Output CSV file.
    #[arg(long, default_value = "out/scenario.csv")]
    out: PathBuf,
    /// Sail (boom) angle, deg; overrides the file's fixed_input.
    #[arg(long)]
    sail_deg: Option<f64>,
    /// Rudder angle, deg; overrides the file's fixed_input.
    #[arg(long, allow_hyphen_values = true)]
    rudder_deg: Option<f64>,
}

impl ScenarioCommand {
    /// Runs the subcommand.
    pub fn run(self) -> anyhow::Result<()> {
        match self {
            ScenarioCommand::Run(args) => run(args),
        }
    }
}

fn run(args: RunArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.file)?;
    let fixed = scenario.fixed().unwrap_or_default();
    let input = Input {
        sail: args.sail_deg.map(f64::to_radians).unwrap_or(fixed.sail),
        rudder: args.rudder_deg.map(f64::to_radians).unwrap_or(fixed.rudder),
    };
    for (name, v) in [
        ("--sail-deg", args.sail_deg),
        ("--rudder-deg", args.rudder_deg),
    ] {
        if let Some(v) = v {
            anyhow::ensure!(
                v.is_finite(),
                "{name} {v}: must be a finite angle in degrees"
            );
        }
    }
    let bar = progress::bar(&scenario.name);
    let series = run_fixed_input(&scenario, input, &mut progress::updater(&bar));
    bar.finish_and_clear();
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let file =
        File::create(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    series
        .write_csv(BufWriter::new(file))
        .with_context(|| format!("writing {}", args.out.display()))?;
    let last = series.samples.last().map(|s| s.state).unwrap_or_default();
    println!(
        "{}: {:.0} s simulated, {} samples -> {}; final surge {:.2} m/s, heel {:.1} deg, heading {:.0} deg",
        scenario.name,
        series.samples.last().map(|s| s.t).unwrap_or(0.0),
        series.samples.len(),
        args.out.display(),
        last.surge,
        last.heel.to_degrees(),
        last.heading.to_degrees()
    );
    Ok(())
}
