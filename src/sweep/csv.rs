//! `sweep.csv`: one row per (cell, controller) with every metric, in the sweep's job order and
//! with fixed formatting, so that the same sweep gives the same file. Degrees for angles,
//! SI otherwise; a time is empty when the waypoint was not reached.

use std::fmt::Write as _;

use super::run::Outcome;

/// The CSV header (also what the tests check for).
pub const HEADER: &str = "controller,wind_from_deg,tws_m_s,gusts,time_limit_s,completed,time_s,\
mean_xtrack_m,max_xtrack_m,max_heel_deg,fallbacks,tacks,gybes,mean_sog_m_s,distance_left_m,duration_s,\
capsized";

/// The whole CSV, header first.
pub fn sweep_csv(outcomes: &[Outcome]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "{HEADER}");
    for o in outcomes {
        let m = &o.metrics;
        let _ = writeln!(
            out,
            "{},{},{},{},{:.0},{},{},{:.3},{:.3},{:.3},{},{},{},{:.3},{:.2},{:.1},{}",
            o.controller.slug(),
            o.cell.wind_from_deg,
            o.cell.tws,
            u8::from(o.cell.gusts),
            o.time_limit_s,
            u8::from(m.completed()),
            m.arrival_s.map(|t| format!("{t:.1}")).unwrap_or_default(),
            m.mean_cross_track_m,
            m.max_cross_track_m,
            m.max_heel.to_degrees(),
            m.fallbacks,
            m.tacks,
            m.gybes,
            m.mean_speed_m_s,
            m.distance_left_m,
            m.duration_s,
            u8::from(m.capsized),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::ControllerKind;
    use crate::sweep::{Cell, RunMetrics};

    #[test]
    fn rows_have_the_headers_columns() {
        let metrics = RunMetrics {
            arrival_s: None,
            mean_cross_track_m: 0.5,
            max_cross_track_m: 1.5,
            max_heel: 0.1,
            fallbacks: 0,
            tacks: 2,
            gybes: 0,
            mean_speed_m_s: 1.0,
            distance_left_m: 250.0,
            duration_s: 600.0,
            capsized: false,
        };
        let o = |arrival_s| Outcome {
            cell: Cell {
                wind_from_deg: 45.0,
                tws: 4.0,
                gusts: true,
            },
            controller: ControllerKind::OffsetFree,
            time_limit_s: 600.0,
            metrics: RunMetrics {
                arrival_s,
                ..metrics
            },
        };
        let text = sweep_csv(&[o(None), o(Some(123.46))]);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        let n = HEADER.split(',').count();
        assert!(lines.iter().all(|l| l.split(',').count() == n), "{text}");
        assert!(lines[1].starts_with("offset-free,45,4,1,600,0,,0.500,1.500,5.730,0,2,0,"));
        assert!(lines[2].contains(",1,123.5,"), "{}", lines[2]);
    }
}
