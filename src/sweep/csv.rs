//! `sweep.csv`: one row per (cell, controller) with every metric, in the sweep's job order and
//! with fixed formatting, so that the same sweep gives the same file. Degrees for angles,
//! SI otherwise; a time is empty when the waypoint was not reached.

use serde::Serialize;

use super::run::Outcome;
use crate::scenario::{Fixed, Plain};

/// One row: the field names are the header, their order the column order.
#[derive(Serialize)]
struct Row {
    controller: &'static str,
    wind_from_deg: Plain,
    tws_m_s: Plain,
    gusts: u8,
    time_limit_s: Fixed<0>,
    completed: u8,
    time_s: Option<Fixed<1>>,
    mean_xtrack_m: Fixed<3>,
    max_xtrack_m: Fixed<3>,
    max_heel_deg: Fixed<3>,
    fallbacks: u64,
    tacks: u32,
    gybes: u32,
    mean_sog_m_s: Fixed<3>,
    distance_left_m: Fixed<2>,
    duration_s: Fixed<1>,
    capsized: u8,
}

impl From<&Outcome> for Row {
    fn from(o: &Outcome) -> Self {
        let m = &o.metrics;
        Row {
            controller: o.controller.slug(),
            wind_from_deg: Plain(o.cell.wind_from_deg),
            tws_m_s: Plain(o.cell.tws),
            gusts: u8::from(o.cell.gusts),
            time_limit_s: Fixed(o.time_limit_s),
            completed: u8::from(m.completed()),
            time_s: m.arrival_s.map(Fixed),
            mean_xtrack_m: Fixed(m.mean_cross_track_m),
            max_xtrack_m: Fixed(m.max_cross_track_m),
            max_heel_deg: Fixed(m.max_heel.to_degrees()),
            fallbacks: m.fallbacks,
            tacks: m.tacks,
            gybes: m.gybes,
            mean_sog_m_s: Fixed(m.mean_speed_m_s),
            distance_left_m: Fixed(m.distance_left_m),
            duration_s: Fixed(m.duration_s),
            capsized: u8::from(m.capsized),
        }
    }
}

/// The whole CSV, header first (the header comes with the first row, so no outcomes give an
/// empty text).
pub fn sweep_csv(outcomes: &[Outcome]) -> String {
    let mut csv = csv::Writer::from_writer(Vec::new());
    for outcome in outcomes {
        // Writing to memory cannot fail, and every field is a number or a fixed name.
        csv.serialize(Row::from(outcome))
            .expect("a sweep row serializes to memory");
    }
    let bytes = csv.into_inner().expect("flushing to memory cannot fail");
    String::from_utf8(bytes).expect("the csv writer writes the UTF-8 it is given")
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
        assert_eq!(
            lines[0],
            "controller,wind_from_deg,tws_m_s,gusts,time_limit_s,completed,time_s,\
mean_xtrack_m,max_xtrack_m,max_heel_deg,fallbacks,tacks,gybes,mean_sog_m_s,distance_left_m,\
duration_s,capsized"
        );
        let n = lines[0].split(',').count();
        assert!(lines.iter().all(|l| l.split(',').count() == n), "{text}");
        assert!(lines[1].starts_with("offset-free,45,4,1,600,0,,0.500,1.500,5.730,0,2,0,"));
        assert!(lines[2].contains(",1,123.5,"), "{}", lines[2]);
    }
}
