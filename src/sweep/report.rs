//! `SWEEP.md`: the settings, the per-controller summary, one side-by-side table per wind speed
//! and gust setting (directions down, controllers across), the model's polar in numbers beside
//! `polar.svg`, and the definitions of the metrics. The wall time comes in as an argument.

use std::fmt::Write as _;

use crate::control::{ControllerKind, MPC_QY_ROLL, MPC_T, MPC_TIME_MAX, SAIL_HEEL_MAX};
use crate::params::ParamStore;

use super::leg::{
    gust_seed, ACCEPTANCE_RADIUS_M, GUST_DIRECTION_STD_DEG, GUST_SPEED_FRACTION, GUST_TIME_SCALE_S,
    LEG_LENGTH_M, LIMIT_BEAT_FACTOR, LIMIT_MAX_S, LIMIT_MIN_S, START_SURGE_M_S,
};
use super::matrix::{format_deg, Cell};
use super::metrics::{RunMetrics, MANOEUVRE_HOLD_S, MANOEUVRE_HYSTERESIS};
use super::run::Outcome;
use super::summary::{common_cells, fixed, summarise, summary_table};
use super::Sweep;

/// How long the sweep took and on what.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallClock {
    /// Wall time of all the runs, s.
    pub seconds: f64,
    /// Threads the runs were spread over.
    pub threads: usize,
    /// Cores the machine reports.
    pub cores: usize,
}

/// `N runs (C cells x K controllers)`, singular where a count is one.
pub fn run_count(runs: usize, cells: usize, controllers: usize) -> String {
    let n =
        |count: usize, word: &str| format!("{count} {word}{}", if count == 1 { "" } else { "s" });
    format!(
        "{} ({} x {})",
        n(runs, "run"),
        n(cells, "cell"),
        n(controllers, "controller")
    )
}

fn list<T>(items: &[T], f: impl Fn(&T) -> String) -> String {
    items.iter().map(f).collect::<Vec<_>>().join(", ")
}

/// Which side a wind direction (relative to the leg) is on, for the tables.
fn direction_label(deg: f64) -> String {
    let a = deg.rem_euclid(360.0);
    let side = if a == 0.0 {
        " (dead upwind)"
    } else if a == 180.0 {
        " (dead run)"
    } else if a < 180.0 {
        " stbd"
    } else {
        " port"
    };
    format!("{}{side}", format_deg(deg))
}

/// One table entry: time (or distance left), mean / max |cross-track|, max heel, manoeuvres.
fn entry(m: &RunMetrics) -> String {
    let head = match m.arrival_s {
        Some(t) => format!("{t:.1} s"),
        None if m.capsized => format!("**capsized** at {:.0} s", m.duration_s),
        None => format!("**no**, {:.0} m left", m.distance_left_m),
    };
    let mut s = format!(
        "{head} · {} / {} m · {}°",
        fixed(m.mean_cross_track_m, 1),
        fixed(m.max_cross_track_m, 1),
        fixed(m.max_heel.to_degrees(), 1)
    );
    let plural = |n: u32, word: &str| format!("{n} {word}{}", if n == 1 { "" } else { "s" });
    if m.tacks > 0 {
        let _ = write!(s, " · {}", plural(m.tacks, "tack"));
    }
    if m.gybes > 0 {
        let _ = write!(s, " · {}", plural(m.gybes, "gybe"));
    }
    s
}

fn settings(md: &mut String, sweep: &Sweep, params: &ParamStore) {
    let m = &sweep.matrix;
    let changed = params.changed_from_defaults();
    let _ = writeln!(md, "## Settings\n");
    let _ = writeln!(
        md,
        "- Controllers: {}.",
        list(&sweep.controllers, |k| format!(
            "{} (`{}`)",
            k.label(),
            k.slug()
        ))
    );
    let _ = writeln!(
        md,
        "- True wind speeds: {} m/s. Directions: {} ({} deg), the direction the wind comes from \
         measured clockwise from the leg's direction: 0 is dead upwind, 180 a dead run, below 180 \
         the wind is on the starboard side. Gusts: {}.",
        list(&m.speeds, |v| v.to_string()),
        m.directions_deg.len(),
        list(&m.directions_deg, |d| format_deg(*d)),
        m.gusts.word()
    );
    let _ = writeln!(
        md,
        "- Course: one leg of {LEG_LENGTH_M} m north from the origin; the boat starts at the origin \
         heading along the leg at {START_SURGE_M_S} m/s, and arrives inside {ACCEPTANCE_RADIUS_M} m of \
         the waypoint (or on passing the line through it square to the leg, as on every mission)."
    );
    let _ = writeln!(
        md,
        "- Gusts: speed standard deviation {:.0} % of the mean, direction {GUST_DIRECTION_STD_DEG} deg, \
         typical duration {GUST_TIME_SCALE_S} s, from a seed fixed per cell (direction x 10 x 100000 + \
         speed x 100: e.g. {} for 45 deg at 4 m/s), so every controller meets the same gusts and \
         a re-run meets them again.",
        100.0 * GUST_SPEED_FRACTION,
        gust_seed(&Cell {
            wind_from_deg: 45.0,
            tws: 4.0,
            gusts: true
        })
    );
    let _ = writeln!(
        md,
        "- Time limit per cell: {LIMIT_BEAT_FACTOR} times the time the model's best-VMG beat takes \
         up the leg, within {LIMIT_MIN_S}-{LIMIT_MAX_S} s: {}.",
        list(&m.speeds, |v| format!(
            "{:.0} s at {v} m/s",
            sweep.time_limit_s(*v)
        ))
    );
    let _ = writeln!(
        md,
        "- Heel: SAIL_HEEL_MAX = {} deg (the ArduPilot-style law eases the sail above it; the \
         polar is held to it); MPC_QY_ROLL = {} (the MPCs' roll weight).",
        format_deg(params.read(&SAIL_HEEL_MAX)),
        params.read(&MPC_QY_ROLL)
    );
    let _ = writeln!(
        md,
        "- Model and loop: the Fujin boat (`boats/fujin.toml`), RK4 at 0.02 s, control period \
         MPC_T = {} s, logged at 10 Hz, the same pilot, guidance and controllers as `sailmpc \
         experiment`. MPC_TIME_MAX = {} ms is a wall-clock budget per solve: on a machine busy \
         enough to stall a thread that long a step falls back that would not on an idle one, so \
         a re-run can differ in a cell or two. Parameters: {}.\n",
        params.read(&MPC_T),
        params.read(&MPC_TIME_MAX),
        if changed.is_empty() {
            "all at their defaults".to_string()
        } else {
            format!("defaults except {}", changed.join(", "))
        }
    );
}

fn summary(md: &mut String, sweep: &Sweep, outcomes: &[Outcome]) {
    let common = common_cells(&sweep.controllers, outcomes);
    let _ = writeln!(md, "## Summary\n");
    md.push_str(&summary_table(
        &summarise(&sweep.controllers, outcomes),
        common.len(),
    ));
    let cells = sweep.matrix.cells();
    let none: Vec<&Cell> = cells
        .iter()
        .filter(|c| {
            !outcomes
                .iter()
                .any(|o| o.cell == **c && o.metrics.completed())
        })
        .collect();
    let _ = writeln!(
        md,
        "\nCells no controller completed: {} of {}.",
        none.len(),
        cells.len()
    );
    if let Some(widest) = none
        .iter()
        .map(|c| c.off_the_wind_deg())
        .max_by(f64::total_cmp)
    {
        let dirs: Vec<f64> = sweep
            .matrix
            .directions_deg
            .iter()
            .copied()
            .filter(|d| none.iter().any(|c| c.wind_from_deg == *d))
            .collect();
        let _ = writeln!(
            md,
            "Their wind directions: {} deg; {}.",
            list(&dirs, |d| format_deg(*d)),
            if widest == 0.0 {
                "every one of them a dead beat".to_string()
            } else {
                format!(
                    "the leg is at most {} deg off the wind in every one",
                    format_deg(widest)
                )
            }
        );
    }
    md.push('\n');
}

fn tables(md: &mut String, sweep: &Sweep, outcomes: &[Outcome]) {
    let _ = writeln!(
        md,
        "## Each cell\n\nEach entry: time to arrive (or **no** and the distance left at the time \
         limit, or **capsized**: heel reached 90 deg and the run ended) · mean / max |cross-track| \
         (m) · max |heel| · tacks and gybes, when any.\n"
    );
    let m = &sweep.matrix;
    for &gusts in m.gusts.settings() {
        for &tws in &m.speeds {
            let _ = writeln!(
                md,
                "### {tws} m/s, {} (time limit {:.0} s)\n",
                if gusts { "gusts" } else { "steady wind" },
                sweep.time_limit_s(tws)
            );
            let _ = writeln!(
                md,
                "| wind from (deg) | {} |",
                list(&sweep.controllers, |k| k.label().to_string()).replace(", ", " | ")
            );
            let _ = writeln!(md, "|---|{}", "---|".repeat(sweep.controllers.len()));
            for &d in &m.directions_deg {
                let cell = Cell {
                    wind_from_deg: d,
                    tws,
                    gusts,
                };
                let row: Vec<String> = sweep
                    .controllers
                    .iter()
                    .map(|k| find(outcomes, &cell, *k).map(entry).unwrap_or_default())
                    .collect();
                let _ = writeln!(md, "| {} | {} |", direction_label(d), row.join(" | "));
            }
            md.push('\n');
        }
    }
}

fn find<'a>(outcomes: &'a [Outcome], cell: &Cell, kind: ControllerKind) -> Option<&'a RunMetrics> {
    outcomes
        .iter()
        .find(|o| o.cell == *cell && o.controller == kind)
        .map(|o| &o.metrics)
}

fn polar(md: &mut String, sweep: &Sweep) {
    let _ = writeln!(
        md,
        "## The model's speed polar\n\n![speed polar](polar.svg)\n\n\
         Steady states of the model (sail at its optimum, eased where the heel would pass {} deg; \
         rudder holding the heading) every 2 deg of true wind angle; `polar.svg` draws them on both \
         tacks, dots at the best-VMG angles and rings for the mean speed over the ground of the \
         first controller's completed steady-wind cells (a run's mean includes its start at \
         {START_SURGE_M_S} m/s).\n",
        format_deg(sweep.heel_max.to_degrees())
    );
    let _ = writeln!(
        md,
        "| true wind (m/s) | beat angle (deg) | speed there (m/s) | VMG (m/s) | run angle (deg) | speed there (m/s) | VMG (m/s) | fastest (deg, m/s) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    for c in &sweep.polar.curves {
        let cols = |p: Option<crate::model::PolarPoint>| match p {
            Some(p) => format!(
                "{:.1} | {:.2} | {:.2}",
                p.twa.to_degrees(),
                c.speed(p.twa),
                p.vmg.abs()
            ),
            None => "- | - | -".into(),
        };
        let fastest = c
            .points
            .iter()
            .max_by(|a, b| a.speed.total_cmp(&b.speed))
            .map(|p| format!("{:.0}, {:.2}", p.twa.to_degrees(), p.speed))
            .unwrap_or_else(|| "-".into());
        let _ = writeln!(
            md,
            "| {} | {} | {} | {fastest} |",
            c.tws,
            cols(c.best_vmg(true)),
            cols(c.best_vmg(false))
        );
    }
    md.push('\n');
}

fn definitions(md: &mut String) {
    let _ = writeln!(
        md,
        "## Definitions\n\n\
         - **completed**: the waypoint reached within the time limit; **time**: simulated time of \
         arrival from the start, s.\n\
         - **|xtrack|**: the guidance's cross-track error from the leg, every 0.1 s of the run; \
         mean and max of its magnitude, m.\n\
         - **heel**: max |heel| over the run, deg.\n\
         - **tacks / gybes**: changes of the side the apparent wind comes from, across the bow / \
         across the stern, counted once the angle is more than {:.0} deg off the bow and stern \
         on the new side and stays there {MANOEUVRE_HOLD_S} s.\n\
         - **fallbacks**: control periods in which an MPC fell back to its baseline.\n\
         - The summary's times and mean |xtrack| are over the cells every controller completed, the \
         only cells where their times compare; its worst heel is over all runs.\n",
        MANOEUVRE_HYSTERESIS.to_degrees()
    );
}

/// The report. `clock` is the measured wall time of `outcomes`.
pub fn sweep_markdown(
    sweep: &Sweep,
    outcomes: &[Outcome],
    params: &ParamStore,
    clock: &WallClock,
) -> String {
    let mut md = String::new();
    let cells = sweep.matrix.cells().len();
    let _ = writeln!(
        md,
        "# Sweep: every controller on one leg, in wind from every side\n\n\
         Generated by `sailmpc sweep`: {} in {:.1} s of wall time on {} threads ({} cores). \
         Per-run numbers are in `sweep.csv`.\n",
        run_count(outcomes.len(), cells, sweep.controllers.len()),
        clock.seconds,
        clock.threads,
        clock.cores
    );
    settings(&mut md, sweep, params);
    summary(&mut md, sweep, outcomes);
    tables(&mut md, sweep, outcomes);
    polar(&mut md, sweep);
    definitions(&mut md);
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_and_labels() {
        let m = RunMetrics {
            arrival_s: Some(123.44),
            mean_cross_track_m: 0.44,
            max_cross_track_m: 2.06,
            max_heel: 0.1,
            fallbacks: 0,
            tacks: 1,
            gybes: 2,
            mean_speed_m_s: 2.0,
            distance_left_m: 8.0,
            duration_s: 123.4,
            capsized: false,
        };
        assert_eq!(entry(&m), "123.4 s · 0.4 / 2.1 m · 5.7° · 1 tack · 2 gybes");
        let stalled = RunMetrics {
            arrival_s: None,
            distance_left_m: 287.4,
            tacks: 0,
            gybes: 0,
            ..m
        };
        assert_eq!(entry(&stalled), "**no**, 287 m left · 0.4 / 2.1 m · 5.7°");
        assert_eq!(direction_label(0.0), "0 (dead upwind)");
        assert_eq!(direction_label(45.0), "45 stbd");
        assert_eq!(direction_label(315.0), "315 port");
        assert_eq!(direction_label(180.0), "180 (dead run)");
        assert_eq!(run_count(320, 80, 4), "320 runs (80 cells x 4 controllers)");
        assert_eq!(run_count(1, 1, 1), "1 run (1 cell x 1 controller)");
    }
}
