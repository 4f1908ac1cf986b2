//! The sweep (`sailmpc sweep`): every controller on a matrix of single-leg scenarios (the
//! true wind from evenly spaced directions relative to the leg, at several speeds, steady and
//! gusty), run in parallel, reduced to per-run metrics, and written up as a CSV, a Markdown
//! report and a polar diagram of the boat's speed from the model with what the runs achieved
//! beside it. It answers "where on the compass, and in what wind, does each controller get
//! there, and how well", which the paper's two fixed scenarios do not.
//!
//! Pure like the rest of the library: the runs take simulated time, the report takes the wall
//! time as an argument, and the outputs are strings for the command line to write.

mod csv;
mod figure;
pub mod leg;
mod matrix;
mod metrics;
mod mismatch;
mod parallel;
mod report;
mod run;
mod summary;

pub use csv::sweep_csv;
pub use figure::polar_figure;
pub use matrix::{format_deg, Cell, Gusts, Matrix, MatrixError, MAX_DIRECTIONS, MAX_WIND_SPEED};
pub use metrics::{manoeuvres, RunMetrics, MANOEUVRE_HOLD_S, MANOEUVRE_HYSTERESIS};
pub use mismatch::{
    mismatch_csv, mismatch_figure, mismatch_markdown, mismatch_points, run_mismatch,
    MismatchOutcome, MismatchPoint,
};
pub use parallel::{default_threads, map_in_parallel};
pub use report::{run_count, sweep_markdown, WallClock};
pub use run::{run_cell, Outcome};
pub use summary::{common_cells, summarise, summary_table, ControllerSummary};

use crate::control::{ControllerKind, SAIL_HEEL_MAX};
use crate::model::{Boat, SpeedPolar};
use crate::params::ParamStore;

/// A planned sweep: the matrix, the controllers, and what the model says about the boat.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// Controllers, in report order.
    pub controllers: Vec<ControllerKind>,
    /// The matrix.
    pub matrix: Matrix,
    /// The boat.
    pub boat: Boat,
    /// The heel the polar is held to (SAIL_HEEL_MAX), rad.
    pub heel_max: f64,
    /// The model's speed polar at the matrix's wind speeds, heel held to `heel_max`.
    pub polar: SpeedPolar,
}

impl Sweep {
    /// Plans a sweep of `controllers` over `matrix` for `boat` with the heel cap in `params`;
    /// refuses an empty or repeated controller list.
    pub fn new(
        controllers: &[ControllerKind],
        matrix: Matrix,
        boat: Boat,
        params: &ParamStore,
    ) -> Result<Self, MatrixError> {
        if controllers.is_empty() {
            return Err(MatrixError::NoControllers);
        }
        for (i, k) in controllers.iter().enumerate() {
            if controllers[..i].contains(k) {
                return Err(MatrixError::DuplicateController(k.slug()));
            }
        }
        let heel_max = params.read_deg(&SAIL_HEEL_MAX);
        let polar = SpeedPolar::compute(&boat, &matrix.speeds, Some(heel_max));
        Ok(Sweep {
            controllers: controllers.to_vec(),
            matrix,
            boat,
            heel_max,
            polar,
        })
    }

    /// The time limit of the cells at `tws` (see `leg::time_limit_s`), s.
    pub fn time_limit_s(&self, tws: f64) -> f64 {
        self.polar
            .curves
            .iter()
            .find(|c| c.tws == tws)
            .map(leg::time_limit_s)
            .unwrap_or(leg::LIMIT_MAX_S)
    }

    /// Every run, cell by cell in matrix order and each cell's controllers in report order.
    pub fn jobs(&self) -> Vec<(Cell, ControllerKind)> {
        self.matrix
            .cells()
            .into_iter()
            .flat_map(|c| self.controllers.iter().map(move |&k| (c, k)))
            .collect()
    }

    /// Runs every job on up to `threads` threads (results in `jobs()` order, whatever the
    /// scheduling), reporting the overall fraction done through `progress`.
    pub fn run(
        &self,
        params: &ParamStore,
        threads: usize,
        progress: &(dyn Fn(f64) + Sync),
    ) -> Vec<Outcome> {
        let jobs = self.jobs();
        map_in_parallel(
            &jobs,
            threads,
            |(cell, kind), report| {
                let limit = self.time_limit_s(cell.tws);
                run_cell(cell, *kind, &self.boat, limit, params, report)
            },
            progress,
        )
    }
}

/// A sweep of the Fujin boat at the default parameters, for tests.
#[cfg(test)]
pub(crate) fn test_sweep(
    kinds: &[ControllerKind],
    directions: usize,
    speeds: &[f64],
    gusts: Gusts,
) -> Sweep {
    let matrix = Matrix::new(directions, speeds, gusts).expect("a valid matrix");
    Sweep::new(kinds, matrix, Boat::fujin(), &crate::default_params()).expect("a valid sweep")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jobs_cover_every_cell_for_every_controller_in_order() {
        let kinds = [ControllerKind::Separated, ControllerKind::Collaborative];
        let sweep = test_sweep(&kinds, 4, &[4.0, 8.0], Gusts::Both);
        let jobs = sweep.jobs();
        assert_eq!(jobs.len(), 4 * 2 * 2 * 2);
        assert_eq!(jobs[0].1, ControllerKind::Separated);
        assert_eq!(jobs[1].1, ControllerKind::Collaborative);
        assert_eq!(jobs[0].0, jobs[1].0);
        assert_eq!(sweep.polar.curves.len(), 2);
        assert!((sweep.heel_max.to_degrees() - 15.0).abs() < 1e-6);
        assert!(sweep.time_limit_s(4.0) >= leg::LIMIT_MIN_S);
    }

    #[test]
    fn controllers_must_be_given_once_each() {
        let params = crate::default_params();
        let matrix = || Matrix::new(4, &[4.0], Gusts::Off).expect("valid");
        let err = |kinds: &[ControllerKind]| {
            Sweep::new(kinds, matrix(), Boat::fujin(), &params)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default()
        };
        assert!(err(&[]).contains("--controllers"));
        let twice = [ControllerKind::ArduPilot, ControllerKind::ArduPilot];
        assert!(err(&twice).contains("--controllers ardupilot: listed twice"));
    }

    #[test]
    fn a_small_sweep_runs_in_parallel_and_repeats() {
        let params = crate::default_params();
        // Wind from 0 (a dead beat: no tacking yet, so it runs to the limit) and from 180.
        let sweep = test_sweep(&[ControllerKind::ArduPilot], 2, &[6.0], Gusts::On);
        let a = sweep.run(&params, 2, &|_| {});
        let b = sweep.run(&params, 1, &|_| {});
        assert_eq!(a, b, "threads do not change the results");
        assert_eq!(a.len(), 2);
        assert!(a[1].metrics.completed(), "a run in 6 m/s arrives");
        assert_eq!(a[1].cell.wind_from_deg, 180.0);
    }
}
