//! What a run on the firmware leaves for people to read: a Markdown summary of one run, and
//! figures of one run or several overlaid (the track with the marks' circles; heel against
//! time). Pure: summaries in, text out.

use std::fmt::Write as _;

use crate::plot::{Circle, Figure, Panel, Series};

use super::run::FirmwareSummary;

/// The summary of one run as Markdown.
pub fn markdown(s: &FirmwareSummary, title: &str) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# {title}\n");
    let mission = if s.completed {
        "complete".to_string()
    } else {
        format!(
            "not complete ({})",
            s.stopped.as_deref().unwrap_or("stopped")
        )
    };
    let share = s
        .companion_share()
        .map(|f| format!("{:.1} % of the mission's control periods", f * 100.0))
        .unwrap_or_else(|| "none: ArduPilot sailed alone".into());
    let _ = writeln!(
        md,
        "- mission: {mission}\n- mission start on the flight controller's clock: {:.1} s (after its boot, the ground station's arming and the launch)\n- wall time: {:.2} s in all, {:.2} s of it for the mission\n- summed mean cross-track over the legs: {:.2} m\n- heel: max {:.2} deg, mean {:.2} deg\n- tacks {}, gybes {}\n- the companion's pulses: {share}",
        s.mission_start_s,
        s.wall_s,
        s.mission_wall_s,
        s.metrics.summed_xtrack(),
        s.metrics.max_heel_deg,
        s.metrics.mean_heel_deg,
        s.metrics.tacks,
        s.metrics.gybes,
    );
    let _ = writeln!(
        md,
        "\n| mark | reached (s from the mission's start) | leg's mean cross-track (m) |\n|---|---|---|"
    );
    for (k, t) in s.metrics.marks.iter().enumerate() {
        let xt = s.metrics.leg_mean_xtrack.get(k).copied().flatten();
        let _ = writeln!(
            md,
            "| {} | {} | {} |",
            k + 1,
            t.map_or("-".into(), |t| format!("{t:.1}")),
            xt.map_or("-".into(), |x| format!("{x:.2}"))
        );
    }
    if !s.texts.is_empty() {
        let _ = writeln!(md, "\n## The flight controller's messages\n");
        for (t, text) in &s.texts {
            let _ = writeln!(md, "- {t:.1} s: {text}");
        }
    }
    md
}

/// Colours for overlaid runs, in order.
const COLOURS: [&str; 6] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
];

/// The tracks of `runs` (label, summary) overlaid, east right and north up, with the
/// mission's legs and its marks' acceptance circles (`radius` m).
pub fn track_svg(runs: &[(&str, &FirmwareSummary)], title: &str, radius: f64) -> String {
    let mut panel =
        Panel::new("track (east right, north up)", "east (m)", "north (m)").equal_aspect();
    if let Some((_, first)) = runs.first() {
        let legs: Vec<(f64, f64)> = first.marks.iter().map(|p| (p.east, p.north)).collect();
        panel = panel.series(
            Series::line("mission legs", legs)
                .dashed()
                .with_colour("#999999"),
        );
        for (k, p) in first.marks.iter().enumerate().skip(1) {
            panel = panel.circle(Circle::new(p.east, p.north, radius).labelled(format!("{k}")));
        }
    }
    for (i, (label, s)) in runs.iter().enumerate() {
        let pts: Vec<(f64, f64)> = s.samples.iter().map(|p| (p.east, p.north)).collect();
        panel = panel.series(Series::line(*label, pts).with_colour(COLOURS[i % COLOURS.len()]));
    }
    Figure::new(title).panel(panel).size(720.0, 640.0).to_svg()
}

/// Heel against the mission's time for `runs` overlaid.
pub fn heel_svg(runs: &[(&str, &FirmwareSummary)], title: &str) -> String {
    let mut panel = Panel::new("heel", "time from the mission's start (s)", "heel (deg)");
    for (i, (label, s)) in runs.iter().enumerate() {
        let pts: Vec<(f64, f64)> = s
            .samples
            .iter()
            .map(|p| (p.t, p.heel.to_degrees()))
            .collect();
        panel = panel.series(Series::line(*label, pts).with_colour(COLOURS[i % COLOURS.len()]));
    }
    Figure::new(title).panel(panel).size(900.0, 360.0).to_svg()
}
