//! The JSON physics' truth samples as a CSV track (`sailmpc physics --json --track FILE`): the
//! boat's true state, the servos' actual angles and the wind, degrees at this edge, one row per
//! sample.

use std::io::{self, Write};

use serde::Serialize;

use crate::model::wrap_2pi;
use crate::scenario::Fixed;

use super::physics::TruthSample;

/// One row: the field names are the header, their order the column order.
#[derive(Serialize)]
struct Row {
    t_s: Fixed<3>,
    north_m: Fixed<3>,
    east_m: Fixed<3>,
    heading_deg: Fixed<2>,
    heel_deg: Fixed<2>,
    surge_m_s: Fixed<3>,
    sway_m_s: Fixed<3>,
    yaw_rate_deg_s: Fixed<3>,
    roll_rate_deg_s: Fixed<3>,
    rudder_deg: Fixed<2>,
    sail_deg: Fixed<2>,
    wind_speed_m_s: Fixed<2>,
    wind_from_deg: Fixed<1>,
    apparent_speed_m_s: Fixed<2>,
    apparent_angle_deg: Fixed<1>,
    phase: &'static str,
}

/// Writes truth samples as CSV rows (the header with the first).
pub struct TrackWriter<W: Write> {
    csv: csv::Writer<W>,
}

impl<W: Write> TrackWriter<W> {
    /// A writer into `w`.
    pub fn new(w: W) -> Self {
        TrackWriter {
            csv: csv::Writer::from_writer(w),
        }
    }

    /// One row.
    pub fn write(&mut self, s: &TruthSample) -> io::Result<()> {
        let st = &s.state;
        self.csv
            .serialize(Row {
                t_s: Fixed(s.t_s),
                north_m: Fixed(st.north),
                east_m: Fixed(st.east),
                heading_deg: Fixed(wrap_2pi(st.heading).to_degrees()),
                heel_deg: Fixed(st.heel.to_degrees()),
                surge_m_s: Fixed(st.surge),
                sway_m_s: Fixed(st.sway),
                yaw_rate_deg_s: Fixed(st.yaw_rate.to_degrees()),
                roll_rate_deg_s: Fixed(st.roll_rate.to_degrees()),
                rudder_deg: Fixed(s.rudder.to_degrees()),
                sail_deg: Fixed(s.sail.to_degrees()),
                wind_speed_m_s: Fixed(s.wind.speed),
                wind_from_deg: Fixed(wrap_2pi(s.wind.from).to_degrees()),
                apparent_speed_m_s: Fixed(s.vane.speed),
                apparent_angle_deg: Fixed(s.vane.angle.to_degrees()),
                phase: s.phase.name(),
            })
            .map_err(io::Error::other)
    }

    /// Flushes what is written.
    pub fn flush(&mut self) -> io::Result<()> {
        self.csv.flush()
    }

    /// The writer underneath, flushed.
    pub fn into_inner(self) -> io::Result<W> {
        self.csv
            .into_inner()
            .map_err(|e| io::Error::other(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ApparentWind, State, TrueWind};
    use crate::physics::json::Phase;

    #[test]
    fn a_row_in_degrees_under_its_header() {
        let mut out = Vec::new();
        let mut w = TrackWriter::new(&mut out);
        w.write(&TruthSample {
            t_s: 12.345,
            frame_count: 7,
            phase: Phase::Launch,
            state: State {
                north: -7.07,
                east: 7.07,
                heading: 315f64.to_radians(),
                surge: 1.5,
                ..Default::default()
            },
            rudder: 17.5f64.to_radians(),
            sail: 90f64.to_radians(),
            wind: TrueWind::from_degrees(3.0, 270.0),
            vane: ApparentWind {
                speed: 3.2,
                angle: -40f64.to_radians(),
            },
        })
        .expect("written");
        w.flush().expect("flushed");
        drop(w);
        let text = String::from_utf8(out).expect("utf-8");
        let mut lines = text.lines();
        assert_eq!(
            lines.next(),
            Some(
                "t_s,north_m,east_m,heading_deg,heel_deg,surge_m_s,sway_m_s,yaw_rate_deg_s,\
                 roll_rate_deg_s,rudder_deg,sail_deg,wind_speed_m_s,wind_from_deg,\
                 apparent_speed_m_s,apparent_angle_deg,phase"
            )
        );
        assert_eq!(
            lines.next(),
            Some(
                "12.345,-7.070,7.070,315.00,0.00,1.500,0.000,0.000,0.000,17.50,90.00,3.00,270.0,\
                 3.20,-40.0,launch"
            )
        );
    }
}
