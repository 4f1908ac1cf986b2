//! `sailmpc experiment sidewind | four-point | all --out DIR`: the paper's experiments for
//! every controller, written as CSV time series, SVG figures and REPORT.md; with `all`, also
//! each controller's speed-against-heel trade-off as its main knob sweeps.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};

use sailmpc::experiment::{self, PaperResults};
use sailmpc::scenario::{Scenario, TimeSeries};

use super::controllers;
use super::params::ParamArgs;
use super::progress;

/// The integral LOS gain the report compares against plain LOS.
const INTEGRAL_LOS_GAIN: f64 = 0.5;

/// Which experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Which {
    /// The side-wind heading hold (paper section 4.1-4.2).
    Sidewind,
    /// The four-point mission (paper section 4.3).
    FourPoint,
    /// Both.
    All,
    /// ArduPilot's own sailing tuned for the boat on its real firmware: the search of
    /// --tuning (needs --ardupilot).
    ArdupilotTune,
    /// The side by side on ArduPilot's real firmware: ArduPilot tuned against the companion's
    /// controllers, every scenario of the comparison (needs --ardupilot).
    Ardupilot,
}

/// Arguments of `experiment`.
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// Which experiment to run.
    which: Which,
    /// Output folder for CSVs, SVGs and REPORT.md.
    #[arg(long, default_value = "out/experiment")]
    out: PathBuf,
    /// Controllers to run, comma separated (collaborative, separated, offset-free, ardupilot).
    #[arg(long, value_delimiter = ',', default_value = controllers::ALL)]
    controllers: Vec<String>,
    /// Side-wind scenario file.
    #[arg(long, default_value = "scenarios/sidewind.toml")]
    sidewind: PathBuf,
    /// Four-point scenario file.
    #[arg(long, default_value = "scenarios/four_point.toml")]
    four_point: PathBuf,
    /// Skip the trade-off sweep of `all` (each controller's knob swept on both scenarios).
    #[arg(long = "no-tradeoff", action = clap::ArgAction::SetFalse)]
    tradeoff: bool,
    #[command(flatten)]
    params: ParamArgs,
    #[command(flatten)]
    firmware: super::experiment_firmware::FirmwareExperimentArgs,
}

impl ExperimentArgs {
    /// Runs the experiments and writes the outputs.
    pub fn run(self) -> anyhow::Result<()> {
        let kinds = controllers::parse(&self.controllers)?;
        match self.which {
            Which::ArdupilotTune => return self.firmware.tune(&self.out, &self.params),
            Which::Ardupilot => return self.firmware.side_by_side(&self.out, &self.params, &kinds),
            _ => {}
        }
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("creating {}", self.out.display()))?;
        // Each scenario brings the parameters it is defined with (the paper's guidance and
        // roll reference); --params and --set still win.
        let mut params = self.params.store()?;
        let paper = PaperResults::load();
        let started = Instant::now();
        let (mut sidewind, mut four_point) = (Vec::new(), Vec::new());
        if matches!(self.which, Which::Sidewind | Which::All) {
            let scenario = Scenario::load(&self.sidewind)?;
            params = self.params.store_for(&scenario)?;
            let bar = progress::bar("side wind");
            sidewind = experiment::sidewind(&scenario, &kinds, &params, &|f| {
                bar.set_position((f * 1000.0) as u64)
            });
            bar.finish_and_clear();
            for r in &sidewind {
                write_csv(
                    &self.out,
                    &format!("sidewind_{}.csv", r.run.controller.slug()),
                    &r.run.series,
                )?;
            }
            write_all(
                &self.out,
                experiment::sidewind_figures(&scenario, &sidewind),
            )?;
        }
        if matches!(self.which, Which::FourPoint | Which::All) {
            let scenario = Scenario::load(&self.four_point)?;
            params = self.params.store_for(&scenario)?;
            let bar = progress::bar("four point");
            four_point = experiment::four_point(&scenario, &kinds, &params, &|f| {
                bar.set_position((f * 1000.0) as u64)
            });
            bar.finish_and_clear();
            for r in &four_point {
                write_csv(
                    &self.out,
                    &format!("four_point_{}.csv", r.run.controller.slug()),
                    &r.run.series,
                )?;
            }
            write_all(
                &self.out,
                experiment::four_point_figures(&scenario, &four_point),
            )?;
        }
        // Beyond the paper: the four-point legs again with integral LOS.
        let mut leeway = String::new();
        if matches!(self.which, Which::FourPoint | Which::All) {
            let scenario = Scenario::load(&self.four_point)?;
            let pairs =
                experiment::integral_los_study(&scenario, &kinds, &params, INTEGRAL_LOS_GAIN)
                    .map_err(|e| anyhow::anyhow!("integral LOS study: {e}"))?;
            leeway = experiment::integral_los_markdown(&pairs, INTEGRAL_LOS_GAIN);
        }
        // Beyond the paper: each controller's speed-against-heel curve as its knob sweeps.
        let mut tradeoff = String::new();
        if self.which == Which::All && self.tradeoff {
            let (side, four) = (
                Scenario::load(&self.sidewind)?,
                Scenario::load(&self.four_point)?,
            );
            let knobs: Vec<_> = experiment::knobs()
                .into_iter()
                .filter(|k| kinds.contains(&k.controller))
                .collect();
            let bar = progress::bar("trade-off");
            let curves = experiment::tradeoff(
                &side,
                &four,
                &self.params.store_for(&side)?,
                &self.params.store_for(&four)?,
                &knobs,
            )
            .map_err(|e| anyhow::anyhow!("trade-off sweep: {e}"))?;
            bar.finish_and_clear();
            let last = |v: &[f64]| v.last().copied().unwrap_or(f64::NAN);
            let paper_point = (
                last(&paper.sidewind.roll.collaborative),
                last(&paper.sidewind.surge_converged.collaborative),
            );
            let targets = experiment::targets(&curves, paper_point, &side.boat);
            tradeoff = experiment::tradeoff_markdown(&curves, &targets);
            write_all(
                &self.out,
                vec![experiment::tradeoff_figure(&curves, &targets)],
            )?;
        }
        let runtime = started.elapsed().as_secs_f64();
        let mut report =
            experiment::report_markdown(&paper, &params, &sidewind, &four_point, runtime);
        report.push('\n');
        report.push_str(&leeway);
        if !tradeoff.is_empty() {
            report.push('\n');
            report.push_str(&tradeoff);
        }
        let path = self.out.join("REPORT.md");
        std::fs::write(&path, &report).with_context(|| format!("writing {}", path.display()))?;
        let comps = experiment::comparisons(&paper, &sidewind, &four_point);
        println!(
            "{} runs in {runtime:.2} s wall; ours points the paper's way in {} of {} comparisons; report: {}",
            sidewind.len() + four_point.len(),
            comps.iter().filter(|c| c.agrees()).count(),
            comps.len(),
            path.display()
        );
        for r in &four_point {
            if !r.metrics.complete() {
                println!(
                    "warning: {} did not reach every waypoint",
                    r.run.controller.label()
                );
            }
        }
        Ok(())
    }
}

fn write_csv(dir: &Path, name: &str, series: &TimeSeries) -> anyhow::Result<()> {
    let path = dir.join(name);
    let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    series
        .write_csv(BufWriter::new(file))
        .with_context(|| format!("writing {}", path.display()))
}

/// Writes each (file name, text) pair into `dir`.
pub(super) fn write_all(dir: &Path, files: Vec<(String, String)>) -> anyhow::Result<()> {
    for (name, text) in files {
        let path = dir.join(name);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
