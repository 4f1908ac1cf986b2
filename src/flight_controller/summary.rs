//! What a finished (or interrupted) run leaves behind: the track as CSV, a Markdown summary
//! (arrival times, cross-track, heel, speed-up, memory) and an SVG of the track with the
//! waypoints' acceptance circles.

use std::fmt::Write as _;
use std::io::{self, Write};

use crate::plot::{Circle, Figure, Panel, Series};

use super::run::RunSummary;

/// Writes the track, one row per control period.
pub fn write_track_csv<W: Write>(summary: &RunSummary, mut w: W) -> io::Result<()> {
    writeln!(w, "t_s,north_m,east_m,heading_deg,heel_deg,surge_m_s,sail_deg,rudder_deg,cross_track_m,item,mode")?;
    for p in &summary.track {
        writeln!(
            w,
            "{:.2},{:.3},{:.3},{:.2},{:.2},{:.3},{:.2},{:.2},{:.3},{},{}",
            p.t,
            p.north,
            p.east,
            p.heading_deg,
            p.heel_deg,
            p.surge,
            p.sail_deg,
            p.rudder_deg,
            p.cross_track,
            p.item,
            p.mode.name()
        )?;
    }
    Ok(())
}

/// The summary as Markdown.
pub fn markdown(summary: &RunSummary, title: &str) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# {title}\n");
    let _ = writeln!(
        md,
        "- mission: {}\n- simulated time: {:.1} s in {:.2} s of wall time ({:.0}x real time)\n- largest cross-track error while in AUTO: {:.2} m\n- heel: max {:.2} deg, mean {:.2} deg\n- controller fallbacks: {}",
        if summary.completed { "complete" } else { "not complete" },
        summary.sim_time_s,
        summary.wall_s,
        summary.speedup(),
        summary.max_cross_track(),
        summary.max_heel(),
        summary.mean_heel(),
        summary.fallbacks
    );
    if let Some(kb) = summary.peak_rss_kb {
        let _ = writeln!(
            md,
            "- peak resident memory of the process: {:.1} MB",
            kb as f64 / 1024.0
        );
    }
    let _ = writeln!(md, "\n| item | arrival (s) |\n|---|---|");
    for (seq, t) in &summary.arrivals {
        let _ = writeln!(md, "| {seq} | {t:.1} |");
    }
    md
}

/// The track with its waypoints, east right and north up, equal scales.
pub fn track_svg(summary: &RunSummary, title: &str) -> String {
    let mut panel =
        Panel::new("track (east right, north up)", "east (m)", "north (m)").equal_aspect();
    let mut legs = vec![(0.0, 0.0)];
    legs.extend(summary.waypoints.iter().map(|w| (w.1, w.0)));
    panel = panel.series(
        Series::line("mission legs", legs)
            .dashed()
            .with_colour("#999999"),
    );
    panel = panel.series(Series::line(
        "boat",
        summary
            .track
            .iter()
            .map(|p| (p.east, p.north))
            .collect::<Vec<_>>(),
    ));
    for (i, w) in summary.waypoints.iter().enumerate() {
        panel = panel.circle(Circle::new(w.1, w.0, w.2).labelled(format!("{}", i + 1)));
    }
    Figure::new(title).panel(panel).size(640.0, 640.0).to_svg()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::autopilot::Mode;
    use crate::flight_controller::run::TrackPoint;

    fn summary() -> RunSummary {
        let p = |t: f64, xt: f64| TrackPoint {
            t,
            north: t,
            east: 0.0,
            heading_deg: 0.0,
            heel_deg: -t / 10.0,
            surge: 2.0,
            sail_deg: 20.0,
            rudder_deg: 0.0,
            cross_track: xt,
            item: 1,
            mode: Mode::Auto,
        };
        RunSummary {
            sim_time_s: 30.0,
            wall_s: 0.1,
            arrivals: vec![(1, 25.0)],
            completed: true,
            track: vec![p(0.0, 1.0), p(10.0, -3.5), p(20.0, 2.0)],
            waypoints: vec![(30.0, 0.0, 10.0)],
            ..Default::default()
        }
    }

    #[test]
    fn the_summary_states_the_measured_numbers() {
        let s = summary();
        assert!((s.max_cross_track() - 3.5).abs() < 1e-12 && (s.max_heel() - 2.0).abs() < 1e-12);
        let md = markdown(&s, "run");
        assert!(
            md.contains("300x real time") && md.contains("3.50 m") && md.contains("| 1 | 25.0 |"),
            "{md}"
        );
        let mut csv = Vec::new();
        write_track_csv(&s, &mut csv).expect("memory");
        assert_eq!(String::from_utf8_lossy(&csv).lines().count(), 4);
        assert!(track_svg(&s, "run").contains("<svg"));
    }
}
