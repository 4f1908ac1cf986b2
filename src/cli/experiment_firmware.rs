//! `sailmpc experiment ardupilot-tune` and `sailmpc experiment ardupilot`: the experiments on
//! ArduPilot's real firmware (src/experiment/firmware.rs), with their files: the search's
//! TUNING.md and best.parm, the side by side's SIDE_BY_SIDE.md, side_by_side.csv and figures.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use sailmpc::control::ControllerKind;
use sailmpc::experiment::firmware::{
    best, cells_csv, side_by_side, side_by_side_figures, side_by_side_markdown, tune,
    tuning_markdown, Bench, Sailor, TuningSpace,
};
use sailmpc::firmware::process::locate;
use sailmpc::physics::params as physics_params;
use sailmpc::scenario::Scenario;

use super::params::ParamArgs;

/// The firmware experiments' options.
#[derive(Debug, Args, Default)]
pub struct FirmwareExperimentArgs {
    /// ArduPilot's SITL firmware: an `ardurover` binary or a folder holding bin/ardurover
    /// (default: $SAILMPC_ARDUPILOT).
    #[arg(long, value_name = "PATH", num_args = 0..=1, default_missing_value = "")]
    ardupilot: Option<PathBuf>,
    /// The search space of `ardupilot-tune`.
    #[arg(long, default_value = "ardupilot/tuning.toml")]
    tuning: PathBuf,
    /// The scenarios of `ardupilot` (comma separated).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "scenarios/four_point.toml,scenarios/side_wind_3.toml,scenarios/side_wind_5.toml,scenarios/side_wind_8.toml,scenarios/upwind_return.toml,scenarios/four_point_gusty.toml"
    )]
    scenarios: Vec<PathBuf>,
}

impl FirmwareExperimentArgs {
    fn bench(&self, out: &Path, params: &ParamArgs) -> anyhow::Result<Bench> {
        let given = self
            .ardupilot
            .as_deref()
            .filter(|p| !p.as_os_str().is_empty());
        let mut physics = physics_params::store();
        physics_params::silence(&mut physics);
        Ok(Bench {
            binary: locate(given)?,
            params: params.store()?,
            physics_params: physics,
            fc_defaults: Vec::new(),
            out: out.join("runs"),
        })
    }

    /// The scenarios at `paths`, the output folder made, the bench.
    fn prepare(
        &self,
        paths: &[PathBuf],
        out: &Path,
        params: &ParamArgs,
    ) -> anyhow::Result<(Vec<Scenario>, Bench)> {
        let scenarios = paths
            .iter()
            .map(|p| Scenario::load(p))
            .collect::<Result<_, _>>()?;
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        Ok((scenarios, self.bench(out, params)?))
    }

    fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
        Ok(tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?)
    }

    /// The search: every trial on stderr as it ends, TUNING.md and best.parm in `out`.
    pub fn tune(&self, out: &Path, params: &ParamArgs) -> anyhow::Result<()> {
        let space = TuningSpace::load(&self.tuning)?;
        let (scenarios, bench) = self.prepare(&space.scenarios, out, params)?;
        let started = std::time::Instant::now();
        let mut n = 0;
        let trials = Self::runtime()?.block_on(tune(&bench, &space, &scenarios, &mut |t| {
            n += 1;
            eprintln!(
                "trial {:>3} ({:>5.0} s): {:<28} score {:>7.1}{}",
                n - 1,
                started.elapsed().as_secs_f64(),
                t.change,
                t.score,
                if t.kept { "  kept" } else { "" }
            );
        }))?;
        let command = format!(
            "sailmpc experiment ardupilot-tune --ardupilot PATH --tuning {} --out {}",
            self.tuning.display(),
            out.display()
        );
        let md = tuning_markdown(&trials, &command);
        write(&out.join("TUNING.md"), &md)?;
        if let Some(b) = best(&trials) {
            write(
                &out.join("best.parm"),
                &sailmpc::experiment::firmware::parm_text(&b.settings),
            )?;
            println!(
                "{} settings tried in {:.0} s; the best scores {:.1}: {}",
                trials.len(),
                started.elapsed().as_secs_f64(),
                b.score,
                out.join("best.parm").display()
            );
        }
        Ok(())
    }

    /// The side by side: SIDE_BY_SIDE.md, side_by_side.csv and the figures in `out`.
    pub fn side_by_side(
        &self,
        out: &Path,
        params: &ParamArgs,
        kinds: &[ControllerKind],
    ) -> anyhow::Result<()> {
        let (scenarios, bench) = self.prepare(&self.scenarios, out, params)?;
        let mut sailors = vec![Sailor::ArduPilot];
        sailors.extend(
            kinds
                .iter()
                .filter(|k| **k != ControllerKind::OffsetFree)
                .map(|k| Sailor::Companion(*k)),
        );
        let started = std::time::Instant::now();
        let cells =
            Self::runtime()?.block_on(side_by_side(&bench, &scenarios, &sailors, &mut |c| {
                eprintln!(
                    "{:>5.0} s: {} / {}: {}",
                    started.elapsed().as_secs_f64(),
                    c.scenario,
                    c.sailor.label(),
                    c.summary
                        .metrics
                        .arrival()
                        .map_or("not complete".into(), |a| format!("{a:.1} s"))
                );
            }))?;
        let command = format!(
            "sailmpc experiment ardupilot --ardupilot PATH --out {}",
            out.display()
        );
        write(
            &out.join("SIDE_BY_SIDE.md"),
            &side_by_side_markdown(&cells, &command),
        )?;
        write(&out.join("side_by_side.csv"), &cells_csv(&cells))?;
        for (name, svg) in side_by_side_figures(&cells, &scenarios) {
            write(&out.join(name), &svg)?;
        }
        println!(
            "{} runs in {:.0} s: {}",
            cells.len(),
            started.elapsed().as_secs_f64(),
            out.join("SIDE_BY_SIDE.md").display()
        );
        Ok(())
    }
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}
