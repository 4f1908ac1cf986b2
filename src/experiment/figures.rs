//! SVG figures of the experiments, after the paper's figures 4-6, 8 and 11-14: roll, yaw,
//! sail and rudder, surge and lateral motion against time, and the four-point path with its
//! target circles. Pure: results in, (file name, SVG text) out.

use crate::model::wrap_pi;
use crate::plot::{Circle, Figure, Panel, Series};
use crate::scenario::{Sample, Scenario};

use super::metrics::lateral_distance;
use super::{FourPointResult, Run, SidewindResult};

fn line(run: &Run, f: impl Fn(&Sample) -> f64) -> Series {
    Series::line(
        run.controller.label(),
        run.series
            .samples
            .iter()
            .map(|s| (s.t, f(s)))
            .collect::<Vec<_>>(),
    )
}

fn time_panel(title: &str, y_label: &str, runs: &[&Run], f: &dyn Fn(&Sample) -> f64) -> Panel {
    runs.iter()
        .fold(Panel::new(title, "time (s)", y_label), |p, r| {
            p.series(line(r, f))
        })
}

/// Cumulative ∫|v| dt, sample by sample.
fn lateral_cumulative(run: &Run) -> Series {
    let mut total = 0.0;
    let mut prev: Option<&Sample> = None;
    let pts: Vec<(f64, f64)> = run
        .series
        .samples
        .iter()
        .map(|s| {
            if let Some(p) = prev {
                total += 0.5 * (p.state.sway.abs() + s.state.sway.abs()) * (s.t - p.t);
            }
            prev = Some(s);
            (s.t, total)
        })
        .collect();
    debug_assert!((total - lateral_distance(&run.series)).abs() < 1e-9);
    Series::line(run.controller.label(), pts)
}

fn with_phases(mut p: Panel, changes: &[f64], labels: &[String]) -> Panel {
    for (t, l) in changes.iter().zip(labels) {
        p = p.vline(*t, l.clone());
    }
    p
}

/// The side-wind figures.
pub fn sidewind_figures(scenario: &Scenario, results: &[SidewindResult]) -> Vec<(String, String)> {
    let runs: Vec<&Run> = results.iter().map(|r| &r.run).collect();
    let field = scenario.wind.field();
    let changes = field.changes();
    let labels: Vec<String> = changes
        .iter()
        .map(|&t| format!("{} m/s", field.at(t).speed))
        .collect();
    let phased = |p: Panel| with_phases(p, &changes, &labels);
    let heel = |s: &Sample| s.state.heel.to_degrees();
    let yaw_err = |s: &Sample| {
        s.notes
            .heading_ref
            .map(|r| wrap_pi(s.state.heading - r).to_degrees())
            .unwrap_or(f64::NAN)
    };
    let heading = |s: &Sample| s.state.heading.to_degrees();
    let roll = Figure::new("Side wind: roll angle (paper Fig. 4)").panel(phased(time_panel(
        "roll (negative = heeled to port, leeward)",
        "roll (deg)",
        &runs,
        &heel,
    )));
    let yaw = Figure::new("Side wind: yaw (paper Fig. 5)")
        .panel(phased(
            time_panel("heading", "heading (deg)", &runs, &heading).hline(90.0, "psi_d"),
        ))
        .panel(phased(
            time_panel("yaw error psi - psi_d", "yaw error (deg)", &runs, &yaw_err)
                .y_range(-20.0, 20.0),
        ));
    let inputs = Figure::new("Side wind: sail and rudder (paper Fig. 6)")
        .panel(phased(time_panel(
            "sail (boom) angle",
            "sail (deg)",
            &runs,
            &|s| s.input.sail.to_degrees(),
        )))
        .panel(phased(time_panel(
            "rudder angle",
            "rudder (deg)",
            &runs,
            &|s| s.input.rudder.to_degrees(),
        )));
    let speed = Figure::new("Side wind: surge and lateral motion (paper Figs. 7-8)")
        .panel(phased(time_panel("surge speed", "u (m/s)", &runs, &|s| {
            s.state.surge
        })))
        .panel(phased(time_panel(
            "lateral (sway) speed",
            "v (m/s)",
            &runs,
            &|s| s.state.sway,
        )))
        .panel(phased(runs.iter().fold(
            Panel::new("lateral displacement, integral of |v| dt", "time (s)", "m"),
            |p, r| p.series(lateral_cumulative(r)),
        )));
    vec![
        ("sidewind_roll.svg".into(), roll.to_svg()),
        ("sidewind_yaw.svg".into(), yaw.to_svg()),
        ("sidewind_inputs.svg".into(), inputs.to_svg()),
        ("sidewind_speed.svg".into(), speed.to_svg()),
    ]
}

/// The four-point figures.
pub fn four_point_figures(
    scenario: &Scenario,
    results: &[FourPointResult],
) -> Vec<(String, String)> {
    let runs: Vec<&Run> = results.iter().map(|r| &r.run).collect();
    let start = (scenario.initial.east_m, scenario.initial.north_m);
    let mut path =
        Panel::new("path (east right, north up)", "east (m)", "north (m)").equal_aspect();
    let mut track = vec![start];
    track.extend(scenario.course.waypoints.iter().map(|w| (w.east, w.north)));
    path = path.series(
        Series::line("planned legs", track)
            .dashed()
            .with_colour("#999999"),
    );
    for r in &runs {
        path = path.series(Series::line(
            r.controller.label(),
            r.series
                .samples
                .iter()
                .map(|s| (s.state.east, s.state.north))
                .collect::<Vec<_>>(),
        ));
    }
    for (w, name) in scenario
        .course
        .waypoints
        .iter()
        .zip(["I", "II", "III", "IV"])
    {
        path = path.circle(
            Circle::new(w.east, w.north, scenario.course.acceptance_radius_m).labelled(name),
        );
    }
    let wind = scenario.wind.field().at(0.0);
    let path_fig = Figure::new(format!(
        "Four points: path (paper Fig. 10), true wind from {:.0} deg at {:.0} m/s",
        wind.from.to_degrees(),
        wind.speed
    ))
    .panel(path)
    .size(640.0, 640.0);
    let speed = Figure::new("Four points: surge and lateral motion (paper Fig. 11)")
        .panel(time_panel("surge speed", "u (m/s)", &runs, &|s| {
            s.state.surge
        }))
        .panel(runs.iter().fold(
            Panel::new("lateral shift, integral of |v| dt", "time (s)", "m"),
            |p, r| p.series(lateral_cumulative(r)),
        ));
    let deviation =
        Figure::new("Four points: deviation from the legs (paper Fig. 12)").panel(time_panel(
            "cross-track error (positive = right of the leg)",
            "m",
            &runs,
            &|s| s.notes.cross_track.unwrap_or(f64::NAN),
        ));
    let roll = Figure::new("Four points: roll (paper Fig. 13)").panel(time_panel(
        "roll",
        "roll (deg)",
        &runs,
        &|s| s.state.heel.to_degrees(),
    ));
    let inputs = Figure::new("Four points: sail and rudder (paper Fig. 14)")
        .panel(time_panel("sail (boom) angle", "sail (deg)", &runs, &|s| {
            s.input.sail.to_degrees()
        }))
        .panel(time_panel("rudder angle", "rudder (deg)", &runs, &|s| {
            s.input.rudder.to_degrees()
        }));
    vec![
        ("four_point_path.svg".into(), path_fig.to_svg()),
        ("four_point_speed.svg".into(), speed.to_svg()),
        ("four_point_deviation.svg".into(), deviation.to_svg()),
        ("four_point_roll.svg".into(), roll.to_svg()),
        ("four_point_inputs.svg".into(), inputs.to_svg()),
    ]
}
