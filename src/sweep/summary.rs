//! One line per controller over the whole sweep: how many cells it completed (steady and
//! gusty), its time and cross-track on the cells every controller completed (the only fair
//! comparison of times), and its worst heel and where. The report and the command line's
//! closing table both print this.

use std::fmt::Write as _;

use crate::control::ControllerKind;
use crate::experiment::mean;

use super::matrix::{format_deg, Cell};
use super::run::Outcome;

/// A controller's totals over a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerSummary {
    /// The controller.
    pub controller: ControllerKind,
    /// Runs, and how many reached the waypoint.
    pub runs: usize,
    /// Runs that reached the waypoint.
    pub completed: usize,
    /// Steady-wind runs, and how many of them completed.
    pub steady: (usize, usize),
    /// Gusty runs, and how many of them completed.
    pub gusty: (usize, usize),
    /// Mean arrival time over the cells every controller completed, s (NaN if none).
    pub mean_time_common_s: f64,
    /// Mean of the runs' mean |cross-track| over those cells, m.
    pub mean_cross_track_common_m: f64,
    /// Largest |cross-track| in any completed run, m.
    pub max_cross_track_m: f64,
    /// Largest |heel| in any run, rad, and the cell it was in.
    pub worst_heel: (f64, Option<Cell>),
    /// Fallback periods over all runs.
    pub fallbacks: u64,
}

impl ControllerSummary {
    /// Completed runs as a fraction of all runs.
    pub fn completion_rate(&self) -> f64 {
        if self.runs == 0 {
            0.0
        } else {
            self.completed as f64 / self.runs as f64
        }
    }
}

/// The cells (in matrix order) that every one of `controllers` completed.
pub fn common_cells(controllers: &[ControllerKind], outcomes: &[Outcome]) -> Vec<Cell> {
    let mut cells: Vec<Cell> = Vec::new();
    for o in outcomes {
        if !cells.contains(&o.cell) {
            cells.push(o.cell);
        }
    }
    cells.retain(|c| {
        controllers.iter().all(|k| {
            outcomes
                .iter()
                .any(|o| o.cell == *c && o.controller == *k && o.metrics.completed())
        })
    });
    cells
}

/// One summary per controller, in the order of `controllers`.
pub fn summarise(controllers: &[ControllerKind], outcomes: &[Outcome]) -> Vec<ControllerSummary> {
    let common = common_cells(controllers, outcomes);
    controllers
        .iter()
        .map(|&k| {
            let mine: Vec<&Outcome> = outcomes.iter().filter(|o| o.controller == k).collect();
            let count = |gusts: bool| {
                let of: Vec<&&Outcome> = mine.iter().filter(|o| o.cell.gusts == gusts).collect();
                let done = of.iter().filter(|o| o.metrics.completed()).count();
                (of.len(), done)
            };
            let on_common: Vec<&&Outcome> =
                mine.iter().filter(|o| common.contains(&o.cell)).collect();
            let worst = mine
                .iter()
                .max_by(|a, b| a.metrics.max_heel.total_cmp(&b.metrics.max_heel));
            ControllerSummary {
                controller: k,
                runs: mine.len(),
                completed: mine.iter().filter(|o| o.metrics.completed()).count(),
                steady: count(false),
                gusty: count(true),
                mean_time_common_s: mean(on_common.iter().filter_map(|o| o.metrics.arrival_s)),
                mean_cross_track_common_m: mean(
                    on_common.iter().map(|o| o.metrics.mean_cross_track_m),
                ),
                max_cross_track_m: mine
                    .iter()
                    .filter(|o| o.metrics.completed())
                    .map(|o| o.metrics.max_cross_track_m)
                    .fold(0.0, f64::max),
                worst_heel: worst
                    .map(|o| (o.metrics.max_heel, Some(o.cell)))
                    .unwrap_or((0.0, None)),
                fallbacks: mine.iter().map(|o| o.metrics.fallbacks).sum(),
            }
        })
        .collect()
}

/// Formats a number with `decimals`, or `-` when it is not finite.
pub fn fixed(v: f64, decimals: usize) -> String {
    if v.is_finite() {
        format!("{v:.decimals$}")
    } else {
        "-".into()
    }
}

/// The summaries as a Markdown table (readable as plain text too).
pub fn summary_table(summaries: &[ControllerSummary], common_cells: usize) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "| controller | completed | rate | steady | gusty | mean time on the {common_cells} cells all completed (s) | mean \\|xtrack\\| there (m) | max \\|xtrack\\|, completed runs (m) | worst heel (deg) | in | fallbacks |"
    );
    let _ = writeln!(t, "|---|---|---|---|---|---|---|---|---|---|---|");
    for s in summaries {
        let where_ = s
            .worst_heel
            .1
            .map(|c| {
                format!(
                    "{} deg, {} m/s{}",
                    format_deg(c.wind_from_deg),
                    c.tws,
                    if c.gusts { ", gusts" } else { "" }
                )
            })
            .unwrap_or_else(|| "-".into());
        let _ = writeln!(
            t,
            "| {} | {} / {} | {:.0} % | {} / {} | {} / {} | {} | {} | {} | {} | {where_} | {} |",
            s.controller.label(),
            s.completed,
            s.runs,
            100.0 * s.completion_rate(),
            s.steady.1,
            s.steady.0,
            s.gusty.1,
            s.gusty.0,
            fixed(s.mean_time_common_s, 1),
            fixed(s.mean_cross_track_common_m, 2),
            fixed(s.max_cross_track_m, 2),
            if s.worst_heel.0 >= std::f64::consts::FRAC_PI_2 || !s.worst_heel.0.is_finite() {
                "capsized".to_string()
            } else {
                fixed(s.worst_heel.0.to_degrees(), 1)
            },
            s.fallbacks,
        );
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::RunMetrics;

    fn outcome(dir: f64, gusts: bool, kind: ControllerKind, arrival: Option<f64>) -> Outcome {
        Outcome {
            cell: Cell {
                wind_from_deg: dir,
                tws: 4.0,
                gusts,
            },
            controller: kind,
            time_limit_s: 600.0,
            metrics: RunMetrics {
                arrival_s: arrival,
                mean_cross_track_m: 1.0,
                max_cross_track_m: dir / 10.0,
                max_heel: (dir / 20.0).to_radians(),
                fallbacks: 1,
                tacks: 0,
                gybes: 0,
                mean_speed_m_s: 2.0,
                distance_left_m: 0.0,
                duration_s: 100.0,
                capsized: false,
            },
        }
    }

    #[test]
    fn rates_and_common_cells() {
        use ControllerKind::{ArduPilot as A, Collaborative as C};
        let outcomes = vec![
            outcome(0.0, false, C, None),
            outcome(0.0, false, A, None),
            outcome(90.0, false, C, Some(100.0)),
            outcome(90.0, false, A, Some(120.0)),
            outcome(180.0, true, C, Some(200.0)),
            outcome(180.0, true, A, None),
        ];
        let common = common_cells(&[C, A], &outcomes);
        assert_eq!(common.len(), 1);
        assert_eq!(common[0].wind_from_deg, 90.0);
        let s = summarise(&[C, A], &outcomes);
        assert_eq!((s[0].completed, s[0].runs), (2, 3));
        assert_eq!((s[1].completed, s[1].runs), (1, 3));
        assert_eq!(s[0].steady, (2, 1));
        assert_eq!(s[0].gusty, (1, 1));
        assert_eq!(s[1].gusty, (1, 0));
        // Times only over the cell both completed.
        assert_eq!(s[0].mean_time_common_s, 100.0);
        assert_eq!(s[1].mean_time_common_s, 120.0);
        // Worst heel from any run, with its cell; cross-track from completed runs only.
        assert!((s[1].worst_heel.0.to_degrees() - 9.0).abs() < 1e-9);
        assert_eq!(s[1].worst_heel.1.map(|c| c.gusts), Some(true));
        assert_eq!(s[1].max_cross_track_m, 9.0);
        assert_eq!(s[0].fallbacks, 3);
        assert!((s[0].completion_rate() - 2.0 / 3.0).abs() < 1e-12);
        let table = summary_table(&s, common.len());
        assert_eq!(table.lines().count(), 4);
        assert!(
            table.contains("| ArduPilot-style | 1 / 3 | 33 % |"),
            "{table}"
        );
    }
}
