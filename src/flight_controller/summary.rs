//! What a run did ([`RunSummary`], one [`TrackPoint`] per control period) and what a finished
//! (or interrupted) run leaves behind: the track as CSV, a Markdown summary
//! (arrival times, cross-track, heel, speed-up, memory) and an SVG of the track with the
//! waypoints' acceptance circles.

use std::fmt::Write as _;
use std::io::{self, Write};

use serde::Serialize;

use crate::autopilot::{Autopilot, Event, Mode};
use crate::params::ParamStore;
use crate::plot::{Circle, Figure, Panel, Series};
use crate::protocol::mission::Mission;
use crate::scenario::Fixed;

use super::telemetry::Snapshot;

/// One control period of the track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// Vehicle time, s.
    pub t: f64,
    /// North of home, m.
    pub north: f64,
    /// East of home, m.
    pub east: f64,
    /// Heading, deg.
    pub heading_deg: f64,
    /// Heel, deg.
    pub heel_deg: f64,
    /// Surge, m/s.
    pub surge: f64,
    /// Sail, deg (NaN when not commanding).
    pub sail_deg: f64,
    /// Rudder, deg (NaN when not commanding).
    pub rudder_deg: f64,
    /// Cross-track error, m (NaN when not steering for a target).
    pub cross_track: f64,
    /// Mission item being sailed to.
    pub item: u16,
    /// Mode.
    pub mode: Mode,
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    /// Vehicle time at the end, s.
    pub sim_time_s: f64,
    /// Wall time of the run, s.
    pub wall_s: f64,
    /// Mission items reached with their vehicle times, s.
    pub arrivals: Vec<(u16, f64)>,
    /// Whether the mission completed.
    pub completed: bool,
    /// Periods the controller fell back to its baseline.
    pub fallbacks: u64,
    /// Control periods in which the companion's pulses were on the outputs (when this run
    /// plays the flight controller).
    pub companion_periods: u64,
    /// The track, one point per control period.
    pub track: Vec<TrackPoint>,
    /// Mission waypoints in the local frame (north, east, radius), for plots.
    pub waypoints: Vec<(f64, f64, f64)>,
    /// Peak resident memory of the process, kB (Linux), at the end.
    pub peak_rss_kb: Option<u64>,
}

impl RunSummary {
    /// Largest |cross-track error| while sailing the mission, m.
    pub fn max_cross_track(&self) -> f64 {
        self.track
            .iter()
            .filter(|p| p.mode == Mode::Auto && p.cross_track.is_finite())
            .map(|p| p.cross_track.abs())
            .fold(0.0, f64::max)
    }

    /// Largest |heel|, deg.
    pub fn max_heel(&self) -> f64 {
        self.track
            .iter()
            .map(|p| p.heel_deg.abs())
            .fold(0.0, f64::max)
    }

    /// Mean |heel|, deg.
    pub fn mean_heel(&self) -> f64 {
        let n = self.track.len().max(1) as f64;
        self.track.iter().map(|p| p.heel_deg.abs()).sum::<f64>() / n
    }

    /// Vehicle time per wall time.
    pub fn speedup(&self) -> f64 {
        self.sim_time_s / self.wall_s.max(1e-9)
    }
}

/// The Linux peak resident set size of this process, kB.
pub fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Adds a control period to the summary: arrivals, completion, the track point.
pub(super) fn record(
    summary: &mut RunSummary,
    ap: &Autopilot,
    snap: &Snapshot,
    events: &[Event],
    now_ms: u64,
) {
    let t = now_ms as f64 / 1000.0;
    for e in events {
        match e {
            Event::ItemReached(seq) => summary.arrivals.push((*seq, t)),
            Event::MissionComplete => summary.completed = true,
            _ => {}
        }
    }
    let (Some(s), Some((lat, lon)), Some(home)) = (snap.state, snap.lat_lon, ap.home()) else {
        return;
    };
    let (north, east) = home.to_local(lat, lon);
    summary.track.push(TrackPoint {
        t,
        north,
        east,
        heading_deg: s.heading.to_degrees(),
        heel_deg: s.heel.to_degrees(),
        surge: s.surge,
        sail_deg: snap.input.map(|u| u.sail.to_degrees()).unwrap_or(f64::NAN),
        rudder_deg: snap
            .input
            .map(|u| u.rudder.to_degrees())
            .unwrap_or(f64::NAN),
        cross_track: snap.nav.map(|n| n.cross_track).unwrap_or(f64::NAN),
        item: ap.current_item(),
        mode: ap.mode(),
    });
}

pub(super) fn waypoints(
    ap: &Autopilot,
    mission: &Mission,
    params: &ParamStore,
) -> Vec<(f64, f64, f64)> {
    let Some(home) = ap.home() else {
        return Vec::new();
    };
    let default = params.read(&crate::guidance::WP_RADIUS);
    mission
        .items
        .iter()
        .skip(1)
        .filter(|i| i.has_position())
        .map(|i| {
            let (n, e) = home.to_local_e7(i.x, i.y);
            (
                n,
                e,
                if i.param2 > 0.0 {
                    f64::from(i.param2)
                } else {
                    default
                },
            )
        })
        .collect()
}

/// One row of the track CSV: the field names are the header, their order the column order.
#[derive(Serialize)]
struct TrackRow {
    t_s: Fixed<2>,
    north_m: Fixed<3>,
    east_m: Fixed<3>,
    heading_deg: Fixed<2>,
    heel_deg: Fixed<2>,
    surge_m_s: Fixed<3>,
    sail_deg: Fixed<2>,
    rudder_deg: Fixed<2>,
    cross_track_m: Fixed<3>,
    item: u16,
    mode: &'static str,
}

/// Writes the track, one row per control period (the header with the first row).
pub fn write_track_csv<W: Write>(summary: &RunSummary, w: W) -> io::Result<()> {
    let mut csv = csv::Writer::from_writer(w);
    for p in &summary.track {
        csv.serialize(TrackRow {
            t_s: Fixed(p.t),
            north_m: Fixed(p.north),
            east_m: Fixed(p.east),
            heading_deg: Fixed(p.heading_deg),
            heel_deg: Fixed(p.heel_deg),
            surge_m_s: Fixed(p.surge),
            sail_deg: Fixed(p.sail_deg),
            rudder_deg: Fixed(p.rudder_deg),
            cross_track_m: Fixed(p.cross_track),
            item: p.item,
            mode: p.mode.name(),
        })
        .map_err(io::Error::other)?;
    }
    csv.flush()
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
