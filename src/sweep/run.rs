//! Running one cell with one controller: the cell's scenario through `experiment::run`, the
//! same pilot, guidance, controller and simulation loop as the paper's experiments, reduced to
//! its metrics at once so that a sweep never holds more than one time series per thread.

use crate::control::ControllerKind;
use crate::experiment;
use crate::model::Boat;
use crate::params::ParamStore;

use super::leg;
use super::matrix::Cell;
use super::metrics::RunMetrics;

/// One run of the sweep: a cell, a controller and what it achieved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The cell.
    pub cell: Cell,
    /// The controller.
    pub controller: ControllerKind,
    /// The run's time limit, s.
    pub time_limit_s: f64,
    /// What it achieved.
    pub metrics: RunMetrics,
}

/// Sails `cell` with `kind` on `boat` for at most `time_limit_s`, reporting the fraction of
/// the limit simulated through `progress`.
pub fn run_cell(
    cell: &Cell,
    kind: ControllerKind,
    boat: &Boat,
    time_limit_s: f64,
    params: &ParamStore,
    progress: &mut dyn FnMut(f64),
) -> Outcome {
    let scenario = leg::scenario(cell, boat, time_limit_s);
    let run = experiment::run(&scenario, kind, params, progress);
    Outcome {
        cell: *cell,
        controller: kind,
        time_limit_s,
        metrics: RunMetrics::compute(&run, leg::goal()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_beam_reach_arrives_and_a_repeat_is_identical() {
        let params = crate::default_params();
        let cell = Cell {
            wind_from_deg: 90.0,
            tws: 4.0,
            gusts: true,
        };
        let boat = Boat::fujin();
        let mut last = 0.0;
        let a = run_cell(
            &cell,
            ControllerKind::ArduPilot,
            &boat,
            600.0,
            &params,
            &mut |f| last = f,
        );
        assert_eq!(last, 1.0);
        let t = a.metrics.arrival_s.expect("a beam reach in 4 m/s arrives");
        // 290 m at roughly the polar's 3 m/s on a beam reach.
        assert!(t > 60.0 && t < 300.0, "{t} s");
        assert!(a.metrics.max_heel > 0.0 && a.metrics.max_heel < 0.5);
        let b = run_cell(
            &cell,
            ControllerKind::ArduPilot,
            &boat,
            600.0,
            &params,
            &mut |_| {},
        );
        assert_eq!(a, b, "same cell, same gusts, same run");
    }
}
