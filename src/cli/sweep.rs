//! `sailmpc sweep --out DIR`: every controller on a matrix of single-leg scenarios (wind
//! directions x speeds x gusts), run in parallel on all cores with a progress bar; writes
//! `sweep.csv`, `SWEEP.md` and `polar.svg`, then prints the summary and the wall time.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};

use sailmpc::identify::{BaseBoat, Coefficient};
use sailmpc::model::Boat;
use sailmpc::sweep::{self, Gusts, Matrix, Sweep, WallClock};

use super::controllers;
use super::experiment::write_all;
use super::params::ParamArgs;
use super::progress;

/// Which gust settings to sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum GustArg {
    /// Gusty wind only.
    On,
    /// Steady wind only.
    Off,
    /// Both, steady first.
    Both,
}

impl From<GustArg> for Gusts {
    fn from(g: GustArg) -> Self {
        match g {
            GustArg::On => Gusts::On,
            GustArg::Off => Gusts::Off,
            GustArg::Both => Gusts::Both,
        }
    }
}

/// Arguments of `sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Output folder for sweep.csv, SWEEP.md and polar.svg.
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
    /// Controllers to run, comma separated (collaborative, separated, offset-free, ardupilot).
    #[arg(long, value_delimiter = ',', default_value = controllers::ALL)]
    controllers: Vec<String>,
    /// True wind speeds, m/s, comma separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "2,4,6,8,11",
        allow_negative_numbers = true
    )]
    speeds: Vec<f64>,
    /// Number of wind directions, evenly spaced round the compass from dead upwind.
    #[arg(long, default_value_t = 8)]
    directions: usize,
    /// Steady wind, gusty wind, or both.
    #[arg(long, value_enum, default_value_t = GustArg::Both)]
    gusts: GustArg,
    /// Threads to run on (default: every core).
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Model mismatch: sail the matrix with the emulator's boat scaled in one coefficient at
    /// a time by each of these factors (e.g. 0.7,1.3), the controllers' model unscaled; writes
    /// mismatch.csv, MISMATCH.md and mismatch.svg instead of the sweep's outputs.
    #[arg(long, value_delimiter = ',')]
    mismatch: Vec<f64>,
    /// Coefficients --mismatch scales, comma separated (default: all nine of `identify`).
    #[arg(long, value_delimiter = ',')]
    mismatch_coefficients: Vec<String>,
    #[command(flatten)]
    params: ParamArgs,
}

impl SweepArgs {
    /// Runs the sweep and writes its outputs.
    pub fn run(self) -> anyhow::Result<()> {
        let kinds = controllers::parse(&self.controllers)?;
        let matrix = Matrix::new(self.directions, &self.speeds, self.gusts.into())?;
        if self.jobs == Some(0) {
            anyhow::bail!("--jobs 0: must be at least 1 thread");
        }
        let params = self.params.store()?;
        let sweep = Sweep::new(&kinds, matrix, Boat::fujin(), &params)?;
        let cores = sweep::default_threads();
        let threads = self.jobs.unwrap_or(cores);
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("creating {}", self.out.display()))?;
        if !self.mismatch.is_empty() {
            return self.run_mismatch(&sweep, &params, threads);
        }

        let bar = progress::bar("sweep");
        let started = Instant::now();
        let outcomes = sweep.run(&params, threads, &|f| {
            bar.set_position((f.clamp(0.0, 1.0) * 1000.0) as u64)
        });
        let seconds = started.elapsed().as_secs_f64();
        bar.finish_and_clear();

        let threads = threads.min(outcomes.len()).max(1);
        let clock = WallClock {
            seconds,
            threads,
            cores,
        };
        write_all(
            &self.out,
            vec![
                ("sweep.csv".into(), sweep::sweep_csv(&outcomes)),
                (
                    "SWEEP.md".into(),
                    sweep::sweep_markdown(&sweep, &outcomes, &params, &clock),
                ),
                ("polar.svg".into(), sweep::polar_figure(&sweep, &outcomes)),
            ],
        )?;
        let common = sweep::common_cells(&sweep.controllers, &outcomes);
        print!(
            "{}",
            sweep::summary_table(
                &sweep::summarise(&sweep.controllers, &outcomes),
                common.len()
            )
        );
        println!(
            "{} in {seconds:.1} s wall on {threads} threads ({cores} cores); wrote {}",
            sweep::run_count(
                outcomes.len(),
                sweep.matrix.cells().len(),
                sweep.controllers.len()
            ),
            ["SWEEP.md", "sweep.csv", "polar.svg"]
                .map(|f| self.out.join(f).display().to_string())
                .join(", ")
        );
        Ok(())
    }

    fn run_mismatch(
        &self,
        sweep: &Sweep,
        params: &sailmpc::params::ParamStore,
        threads: usize,
    ) -> anyhow::Result<()> {
        anyhow::ensure!(
            self.mismatch.iter().all(|s| s.is_finite() && *s > 0.0),
            "--mismatch: scale factors must be positive numbers (0.7 = 30 % less)"
        );
        let coefficients: Vec<Coefficient> = if self.mismatch_coefficients.is_empty() {
            Coefficient::ALL.to_vec()
        } else {
            self.mismatch_coefficients
                .iter()
                .map(|s| {
                    Coefficient::from_slug(s.trim())
                        .with_context(|| format!("--mismatch-coefficients: no coefficient {s:?}"))
                })
                .collect::<anyhow::Result<_>>()?
        };
        let points = sweep::mismatch_points(&coefficients, &self.mismatch);
        let bar = progress::bar("mismatch");
        let started = Instant::now();
        let outcomes =
            sweep::run_mismatch(sweep, &BaseBoat::fujin(), &points, params, threads, &|f| {
                bar.set_position((f.clamp(0.0, 1.0) * 1000.0) as u64)
            })?;
        bar.finish_and_clear();
        let seconds = started.elapsed().as_secs_f64();
        let md = sweep::mismatch_markdown(sweep, &outcomes);
        write_all(
            &self.out,
            vec![
                ("mismatch.csv".into(), sweep::mismatch_csv(&outcomes)),
                ("MISMATCH.md".into(), md.clone()),
                (
                    "mismatch.svg".into(),
                    sweep::mismatch_figure(sweep, &outcomes),
                ),
            ],
        )?;
        print!("{md}");
        println!(
            "{} runs in {seconds:.1} s wall on {threads} threads; wrote {}",
            points.len() * sweep.jobs().len(),
            ["MISMATCH.md", "mismatch.csv", "mismatch.svg"]
                .map(|f| self.out.join(f).display().to_string())
                .join(", ")
        );
        Ok(())
    }
}
