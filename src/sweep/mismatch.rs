//! Model mismatch (`sailmpc sweep --mismatch 0.7,1.3`): the sweep's matrix sailed with the
//! emulator's boat scaled in one coefficient at a time (the scale factors of `identify`)
//! while every controller keeps the model it was given. Completion, worst heel and fallbacks
//! as the mismatch grows tell a user how far off a boat file may be before the MPC is worse
//! than the ArduPilot-style controller, which uses no model. Time limits come from the true
//! (scaled) boat's own polar, so a slower boat is not counted as a controller's failure.

use std::fmt::Write as _;

use serde::Serialize;

use crate::control::ControllerKind;
use crate::identify::{run_with_model, BaseBoat, Coefficient, ScaleError, Scales};
use crate::model::Boat;
use crate::params::ParamStore;
use crate::plot::{Figure, Panel, Series};
use crate::scenario::Fixed;

use super::leg;
use super::matrix::Cell;
use super::metrics::RunMetrics;
use super::parallel::map_in_parallel;
use super::Sweep;

/// One mismatched boat: a coefficient scaled (None: the model's own boat, the reference).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MismatchPoint {
    /// The coefficient scaled, or None for no mismatch.
    pub coefficient: Option<Coefficient>,
    /// Its scale on the emulator's boat (1 for the reference).
    pub scale: f64,
}

impl MismatchPoint {
    /// Label for tables.
    pub fn label(&self) -> String {
        match self.coefficient {
            Some(c) => format!("{} x{:.2}", c.slug(), self.scale),
            None => "no mismatch".into(),
        }
    }
}

/// One controller on one mismatched boat, over the whole matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MismatchOutcome {
    /// The mismatched boat.
    pub point: MismatchPoint,
    /// The controller.
    pub controller: ControllerKind,
    /// Cells sailed.
    pub cells: usize,
    /// Cells in which the waypoint was reached.
    pub completed: usize,
    /// Worst |heel| over the cells, rad (90 deg for a boat knocked flat).
    pub worst_heel: f64,
    /// Fallbacks to the baseline, summed over the cells.
    pub fallbacks: u64,
    /// Cells in which the boat was knocked flat.
    pub capsized: usize,
}

/// The reference and every coefficient at every scale.
pub fn mismatch_points(coefficients: &[Coefficient], scales: &[f64]) -> Vec<MismatchPoint> {
    let mut points = vec![MismatchPoint {
        coefficient: None,
        scale: 1.0,
    }];
    for &c in coefficients {
        for &s in scales {
            points.push(MismatchPoint {
                coefficient: Some(c),
                scale: s,
            });
        }
    }
    points
}

/// Sails `sweep`'s matrix for each point, the controllers on `sweep.boat`, the emulator on
/// `base` scaled; results per point in `points` order, controllers in report order.
pub fn run_mismatch(
    sweep: &Sweep,
    base: &BaseBoat,
    points: &[MismatchPoint],
    params: &ParamStore,
    threads: usize,
    progress: &(dyn Fn(f64) + Sync),
) -> Result<Vec<MismatchOutcome>, ScaleError> {
    // One planned sweep per true boat: its own polar gives its time limits.
    let truths: Vec<Sweep> = points
        .iter()
        .map(|p| {
            let mut scales = Scales::default();
            if let Some(c) = p.coefficient {
                scales.set(c, p.scale);
            }
            let boat = base.scaled(&scales)?;
            Ok(
                Sweep::new(&sweep.controllers, sweep.matrix.clone(), boat, params)
                    .unwrap_or_else(|_| sweep.clone()),
            )
        })
        .collect::<Result<_, ScaleError>>()?;
    let jobs: Vec<(usize, Cell, ControllerKind)> = truths
        .iter()
        .enumerate()
        .flat_map(|(i, t)| t.jobs().into_iter().map(move |(c, k)| (i, c, k)))
        .collect();
    let model: &Boat = &sweep.boat;
    let metrics = map_in_parallel(
        &jobs,
        threads,
        |(i, cell, kind), report| {
            let truth = &truths[*i];
            let scenario = leg::scenario(cell, &truth.boat, truth.time_limit_s(cell.tws));
            let run = run_with_model(&scenario, model, *kind, params, report);
            RunMetrics::compute(&run, leg::goal())
        },
        progress,
    );
    let mut out = Vec::new();
    for (i, p) in points.iter().enumerate() {
        for &k in &sweep.controllers {
            let mine: Vec<&RunMetrics> = jobs
                .iter()
                .zip(&metrics)
                .filter(|((j, _, kind), _)| *j == i && *kind == k)
                .map(|(_, m)| m)
                .collect();
            out.push(MismatchOutcome {
                point: *p,
                controller: k,
                cells: mine.len(),
                completed: mine.iter().filter(|m| m.completed()).count(),
                worst_heel: mine.iter().map(|m| heel_for_report(m)).fold(0.0, f64::max),
                fallbacks: mine.iter().map(|m| m.fallbacks).sum(),
                capsized: mine.iter().filter(|m| m.capsized).count(),
            });
        }
    }
    Ok(out)
}

/// A run's worst heel as the tables give it: a boat knocked flat counts as 90 deg (past that
/// the model's state runs off to huge or infinite heel, which says nothing more).
fn heel_for_report(m: &RunMetrics) -> f64 {
    if m.capsized || !m.max_heel.is_finite() {
        std::f64::consts::FRAC_PI_2
    } else {
        m.max_heel.min(std::f64::consts::FRAC_PI_2)
    }
}

/// One row of `mismatch.csv`: the field names are the header, their order the column order.
#[derive(Serialize)]
struct Row {
    coefficient: &'static str,
    scale: Fixed<3>,
    controller: &'static str,
    completed: usize,
    cells: usize,
    worst_heel_deg: Fixed<2>,
    fallbacks: u64,
    capsized: usize,
}

/// The outcomes as CSV, one row per point and controller, header first (with the first row:
/// no outcomes give an empty text).
pub fn mismatch_csv(outcomes: &[MismatchOutcome]) -> String {
    let mut csv = csv::Writer::from_writer(Vec::new());
    for o in outcomes {
        let row = Row {
            coefficient: o.point.coefficient.map(|c| c.slug()).unwrap_or("none"),
            scale: Fixed(o.point.scale),
            controller: o.controller.slug(),
            completed: o.completed,
            cells: o.cells,
            worst_heel_deg: Fixed(o.worst_heel.to_degrees()),
            fallbacks: o.fallbacks,
            capsized: o.capsized,
        };
        // Writing to memory cannot fail, and every field is a number or a fixed name.
        csv.serialize(row)
            .expect("a mismatch row serializes to memory");
    }
    let bytes = csv.into_inner().expect("flushing to memory cannot fail");
    String::from_utf8(bytes).expect("the csv writer writes the UTF-8 it is given")
}

/// Completed, cells, worst heel (deg), fallbacks and capsizes, joined by `sep` (the Markdown
/// table's cells).
fn counts(o: &MismatchOutcome, sep: &str) -> String {
    [
        o.completed.to_string(),
        o.cells.to_string(),
        format!("{:.2}", o.worst_heel.to_degrees()),
        o.fallbacks.to_string(),
        o.capsized.to_string(),
    ]
    .join(sep)
}

/// A Markdown table per controller: rows the points, with completion, worst heel, fallbacks.
pub fn mismatch_markdown(sweep: &Sweep, outcomes: &[MismatchOutcome]) -> String {
    let mut s = format!(
        "# Model mismatch\n\nThe emulator's boat scaled in one coefficient at a time (`identify`'s \
         scale factors), every controller on the unscaled {} model; {} cells each ({} directions, \
         speeds {:?} m/s, gusts {:?}).\n",
        sweep.boat.name,
        sweep.matrix.cells().len(),
        sweep.matrix.directions_deg.len(),
        sweep.matrix.speeds,
        sweep.matrix.gusts
    );
    for &k in &sweep.controllers {
        let _ = writeln!(
            s,
            "\n## {}\n\n| emulator's boat | completed | of cells | worst heel (deg) | fallbacks | capsized |\n|---|---|---|---|---|---|",
            k.label()
        );
        for o in outcomes.iter().filter(|o| o.controller == k) {
            let _ = writeln!(s, "| {} | {} |", o.point.label(), counts(o, " | "));
        }
    }
    s
}

/// Completion, worst heel and fallbacks against the mismatch (scale - 1, %), each controller's
/// worst case over the coefficients at that mismatch.
pub fn mismatch_figure(sweep: &Sweep, outcomes: &[MismatchOutcome]) -> String {
    let mut levels: Vec<f64> = outcomes.iter().map(|o| o.point.scale).collect();
    levels.sort_by(f64::total_cmp);
    levels.dedup();
    let worst = |k: ControllerKind, f: &dyn Fn(&[&MismatchOutcome]) -> f64| -> Vec<(f64, f64)> {
        levels
            .iter()
            .map(|&l| {
                let at: Vec<&MismatchOutcome> = outcomes
                    .iter()
                    .filter(|o| o.controller == k && o.point.scale == l)
                    .collect();
                (100.0 * (l - 1.0), f(&at))
            })
            .collect()
    };
    let mut completion = Panel::new(
        "Cells completed (worst coefficient)",
        "emulator's coefficient / model's - 1 (%)",
        "% of cells",
    );
    let mut heel = Panel::new(
        "Worst heel (worst coefficient)",
        "emulator's coefficient / model's - 1 (%)",
        "deg",
    );
    let mut fallbacks = Panel::new(
        "Fallbacks to the baseline (worst coefficient)",
        "emulator's coefficient / model's - 1 (%)",
        "control periods",
    );
    for &k in &sweep.controllers {
        let line = |f: &dyn Fn(&MismatchOutcome) -> f64, least: bool| {
            let pick = |at: &[&MismatchOutcome]| {
                let v = at.iter().map(|o| f(o));
                if least {
                    v.fold(f64::INFINITY, f64::min)
                } else {
                    v.fold(0.0, f64::max)
                }
            };
            Series::line(k.label(), worst(k, &pick)).with_markers()
        };
        completion = completion.series(line(
            &|o| 100.0 * o.completed as f64 / o.cells.max(1) as f64,
            true,
        ));
        heel = heel.series(line(&|o| o.worst_heel.to_degrees(), false));
        fallbacks = fallbacks.series(line(&|o| o.fallbacks as f64, false));
    }
    Figure::new("How wrong is too wrong: the emulator's boat scaled, the controllers' not")
        .panel(completion)
        .panel(heel)
        .panel(fallbacks)
        .columns(1)
        .size(760.0, 260.0)
        .to_svg()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_start_with_the_reference_and_a_capsize_counts_as_ninety_degrees() {
        let p = mismatch_points(&[Coefficient::Gm, Coefficient::Rudder], &[0.7, 1.3]);
        assert_eq!(p.len(), 5);
        assert_eq!(p[0].coefficient, None);
        assert_eq!(p[0].label(), "no mismatch");
        assert_eq!(p[4].label(), "rudder x1.30");
        let flat = RunMetrics {
            arrival_s: None,
            mean_cross_track_m: 0.0,
            max_cross_track_m: 0.0,
            max_heel: f64::INFINITY,
            fallbacks: 0,
            tacks: 0,
            gybes: 0,
            mean_speed_m_s: 0.0,
            distance_left_m: 100.0,
            duration_s: 10.0,
            capsized: true,
        };
        assert_eq!(heel_for_report(&flat).to_degrees(), 90.0);
        let upright = RunMetrics {
            max_heel: 0.3,
            capsized: false,
            ..flat
        };
        assert_eq!(heel_for_report(&upright), 0.3);
    }
}
