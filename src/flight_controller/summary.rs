//! What a run did ([`RunSummary`], one [`TrackPoint`] per control period) and what a finished
//! (or interrupted) run leaves behind: the track as CSV ([`TrackCsv`], written as the run goes,
//! under LOG_FILE_MAX_MB), a Markdown summary (how the mission ended, arrival times,
//! cross-track, heel, speed-up, memory, the logs that reached their bound) and an SVG of the
//! track with the waypoints' acceptance circles.
//!
//! Nothing here grows with the run's length but the CSV on disk, and that has its bound: the
//! figures are running ones, the plot keeps at most [`PLOT_POINTS`] points (every one of a
//! short run, an evenly thinned set of a long one), the arrivals at most [`ARRIVALS_MAX`].

use std::fmt::Write as _;
use std::io;
use std::path::Path;

use serde::Serialize;

use crate::autopilot::{Autopilot, Event, Mode};
use crate::link::{CappedFile, Full};
use crate::params::ParamStore;
use crate::plot::{Circle, Figure, Panel, Series};
use crate::protocol::mission::Mission;
use crate::scenario::Fixed;

use super::outcome::{NotComplete, Stop};
use super::telemetry::Snapshot;

/// Most points the plot's track keeps; past it every other one is dropped, and from then on
/// only every second (fourth, ...) period is kept.
pub const PLOT_POINTS: usize = 20_000;
/// Most arrivals a summary lists (a mission that loops for ever reaches marks for ever).
pub const ARRIVALS_MAX: usize = 1_000;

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
    /// Mission items reached with their vehicle times, s (the first [`ARRIVALS_MAX`]).
    pub arrivals: Vec<(u16, f64)>,
    /// Arrivals past the first [`ARRIVALS_MAX`], not listed.
    pub arrivals_unlisted: u64,
    /// Whether the mission completed.
    pub completed: bool,
    /// What ended the run.
    pub stop: Stop,
    /// Where a mission not complete was and why (set when the run ends).
    pub not_complete: Option<NotComplete>,
    /// Periods the controller fell back to its baseline.
    pub fallbacks: u64,
    /// Control periods in which the companion's pulses were on the outputs (when this run
    /// plays the flight controller).
    pub companion_periods: u64,
    /// Control periods recorded, one track point each.
    pub periods: u64,
    /// The track for the plot: every period's point, or past [`PLOT_POINTS`] an evenly
    /// thinned set (every `plot_stride`-th period).
    pub track: Vec<TrackPoint>,
    pub(super) plot_stride: u64,
    pub(super) stats: TrackStats,
    /// Mission waypoints in the local frame (north, east, radius), for plots.
    pub waypoints: Vec<(f64, f64, f64)>,
    /// Peak resident memory of the process, kB (Linux), at the end.
    pub peak_rss_kb: Option<u64>,
    /// Output files that reached LOG_FILE_MAX_MB and stopped growing.
    pub truncated: Vec<Full>,
}

/// The track's figures, kept as the points come.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct TrackStats {
    max_cross_track: f64,
    max_heel: f64,
    heel_sum: f64,
}

impl RunSummary {
    /// Adds one control period's point: the figures, and the plot's track.
    pub fn push(&mut self, p: TrackPoint) {
        if p.mode == Mode::Auto && p.cross_track.is_finite() {
            self.stats.max_cross_track = self.stats.max_cross_track.max(p.cross_track.abs());
        }
        self.stats.max_heel = self.stats.max_heel.max(p.heel_deg.abs());
        self.stats.heel_sum += p.heel_deg.abs();
        let stride = self.plot_stride.max(1);
        if self.periods.is_multiple_of(stride) {
            self.track.push(p);
            if self.track.len() >= PLOT_POINTS {
                let mut k = 0;
                self.track.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
                self.plot_stride = stride * 2;
            }
        }
        self.periods += 1;
    }

    /// Largest |cross-track error| while sailing the mission, m.
    pub fn max_cross_track(&self) -> f64 {
        self.stats.max_cross_track
    }

    /// Largest |heel|, deg.
    pub fn max_heel(&self) -> f64 {
        self.stats.max_heel
    }

    /// Mean |heel|, deg.
    pub fn mean_heel(&self) -> f64 {
        self.stats.heel_sum / self.periods.max(1) as f64
    }

    /// Vehicle time per wall time.
    pub fn speedup(&self) -> f64 {
        self.sim_time_s / self.wall_s.max(1e-9)
    }

    /// How the mission ended, in a few words: "mission complete", or "mission not complete
    /// (on item 2 of 4 at 600.0 s; in irons since 512.5 s; time limit reached)".
    pub fn outcome(&self) -> String {
        match &self.not_complete {
            Some(n) => format!("mission not complete ({})", n.details()),
            None if self.completed => "mission complete".into(),
            None => "mission not complete".into(),
        }
    }

    /// The logs that reached their bound, for a summary line ("" when none).
    pub fn truncated_text(&self) -> String {
        if self.truncated.is_empty() {
            return String::new();
        }
        let files: Vec<String> = self.truncated.iter().map(Full::summary).collect();
        format!("logs truncated (LOG_FILE_MAX_MB): {}", files.join(", "))
    }
}

/// The Linux peak resident set size of this process, kB.
pub fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Adds a control period's events to the summary (arrivals, completion); returns its track
/// point, which the caller files with [`RunSummary::push`] once the period's outputs are known.
pub(super) fn record(
    summary: &mut RunSummary,
    ap: &Autopilot,
    snap: &Snapshot,
    events: &[Event],
    now_ms: u64,
) -> Option<TrackPoint> {
    let t = now_ms as f64 / 1000.0;
    for e in events {
        match e {
            Event::ItemReached(seq) if summary.arrivals.len() < ARRIVALS_MAX => {
                summary.arrivals.push((*seq, t))
            }
            Event::ItemReached(_) => summary.arrivals_unlisted += 1,
            Event::MissionComplete => summary.completed = true,
            _ => {}
        }
    }
    let (Some(s), Some((lat, lon)), Some(home)) = (snap.state, snap.lat_lon, ap.home()) else {
        return None;
    };
    let (north, east) = home.to_local(lat, lon);
    Some(TrackPoint {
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
    })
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

/// The track CSV, one row per control period (the header with the first row), written as the
/// run goes: a run stopped any way leaves the rows it wrote, and at most LOG_FILE_MAX_MB of them.
pub struct TrackCsv {
    out: CappedFile,
    header_written: bool,
}

impl TrackCsv {
    /// Creates (truncates) `path` to hold at most `max_bytes`.
    pub fn create(path: &Path, max_bytes: u64) -> io::Result<TrackCsv> {
        Ok(TrackCsv {
            out: CappedFile::create(path, max_bytes)?,
            header_written: false,
        })
    }

    /// Appends the row of `p`, whole or not at all.
    pub fn row(&mut self, p: &TrackPoint) -> io::Result<()> {
        let mut csv = csv::WriterBuilder::new()
            .has_headers(!self.header_written)
            .from_writer(Vec::with_capacity(128));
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
        let bytes = csv
            .into_inner()
            .map_err(|e| io::Error::other(e.to_string()))?;
        self.out.record(&bytes)?;
        self.header_written = true;
        Ok(())
    }

    /// The file, the first time this is asked after it filled.
    pub fn take_full(&mut self) -> Option<Full> {
        self.out.take_full()
    }

    /// Pushes buffered rows to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

/// The summary as Markdown.
pub fn markdown(summary: &RunSummary, title: &str) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# {title}\n");
    let mission = match &summary.not_complete {
        Some(n) => format!("not complete: {}", n.details()),
        None if summary.completed => "complete".into(),
        None => "not complete".into(),
    };
    let _ = writeln!(
        md,
        "- mission: {mission}\n- simulated time: {:.1} s in {:.2} s of wall time ({:.0}x real time)\n- largest cross-track error while in AUTO: {:.2} m\n- heel: max {:.2} deg, mean {:.2} deg\n- controller fallbacks: {}",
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
    for f in &summary.truncated {
        let _ = writeln!(
            md,
            "- **log truncated**: {} stopped growing at LOG_FILE_MAX_MB = {} MB; what it holds is the run's start",
            f.name(),
            f.max_mb_text()
        );
    }
    let _ = writeln!(md, "\n| item | arrival (s) |\n|---|---|");
    for (seq, t) in &summary.arrivals {
        let _ = writeln!(md, "| {seq} | {t:.1} |");
    }
    if summary.arrivals_unlisted > 0 {
        let _ = writeln!(
            md,
            "\n{} later arrivals not listed.",
            summary.arrivals_unlisted
        );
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

    fn point(t: f64, xt: f64) -> TrackPoint {
        TrackPoint {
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
        }
    }

    fn summary() -> RunSummary {
        let mut s = RunSummary {
            sim_time_s: 30.0,
            wall_s: 0.1,
            arrivals: vec![(1, 25.0)],
            completed: true,
            waypoints: vec![(30.0, 0.0, 10.0)],
            ..Default::default()
        };
        for p in [point(0.0, 1.0), point(10.0, -3.5), point(20.0, 2.0)] {
            s.push(p);
        }
        s
    }

    #[test]
    fn the_summary_states_the_measured_numbers() {
        let s = summary();
        assert!((s.max_cross_track() - 3.5).abs() < 1e-12 && (s.max_heel() - 2.0).abs() < 1e-12);
        assert!((s.mean_heel() - 1.0).abs() < 1e-12);
        let md = markdown(&s, "run");
        assert!(
            md.contains("300x real time") && md.contains("3.50 m") && md.contains("| 1 | 25.0 |"),
            "{md}"
        );
        assert!(
            md.contains("- mission: complete") && !md.contains("truncated"),
            "{md}"
        );
        let path = std::env::temp_dir().join(format!("sailmpc-track-{}.csv", std::process::id()));
        let mut csv = TrackCsv::create(&path, u64::MAX).expect("create");
        for p in &s.track {
            csv.row(p).expect("row");
        }
        csv.flush().expect("flush");
        let text = std::fs::read_to_string(&path).expect("read back");
        assert_eq!(text.lines().count(), 4, "{text}");
        assert!(text.starts_with("t_s,north_m,"), "{text}");
        let _ = std::fs::remove_file(&path);
        assert!(track_svg(&s, "run").contains("<svg"));
    }

    #[test]
    fn a_long_run_keeps_its_figures_and_a_bounded_plot() {
        let mut s = RunSummary::default();
        let n = 5 * PLOT_POINTS as u64 + 7;
        for k in 0..n {
            s.push(point(k as f64 * 0.5, if k == 3 { 9.0 } else { 0.1 }));
        }
        assert_eq!(s.periods, n);
        assert!(s.track.len() < PLOT_POINTS && s.track.len() > PLOT_POINTS / 4);
        assert_eq!(
            s.max_cross_track(),
            9.0,
            "a figure from a point the plot dropped"
        );
        // Evenly thinned: equal steps from the start to near the end.
        let dt = s.track[1].t - s.track[0].t;
        assert!(s
            .track
            .windows(2)
            .all(|w| (w[1].t - w[0].t - dt).abs() < 1e-9));
        assert!(s.track.last().expect("points").t > (n as f64 * 0.5) - 2.0 * dt);
    }

    #[test]
    fn the_track_csv_keeps_whole_rows_under_its_bound() {
        let path =
            std::env::temp_dir().join(format!("sailmpc-track-cap-{}.csv", std::process::id()));
        let mut csv = TrackCsv::create(&path, 1000).expect("create");
        let mut full = None;
        for k in 0..100 {
            csv.row(&point(f64::from(k), 0.5)).expect("row");
            if let Some(f) = csv.take_full() {
                assert!(full.is_none(), "told once");
                full = Some(f);
            }
        }
        assert!(full.is_some(), "1000 bytes hold fewer than 100 rows");
        csv.flush().expect("flush");
        let text = std::fs::read_to_string(&path).expect("read back");
        assert!(text.len() <= 1000 && text.ends_with('\n'), "{}", text.len());
        let cols = text.lines().next().expect("header").split(',').count();
        assert!(text.lines().all(|l| l.split(',').count() == cols), "{text}");
        let _ = std::fs::remove_file(&path);
    }
}
