//! A run's time series: one sample per logging interval with the state, the inputs, the wind
//! and every force group, written as CSV with fixed formatting so equal runs give equal files.

use std::io::{self, Write};

use serde::{Serialize, Serializer};

use crate::model::{Forces, Input, State, TrueWind};

/// What a controller reports beside its input, for the log.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Annotations {
    /// Heading the guidance asked for, rad.
    pub heading_ref: Option<f64>,
    /// Signed cross-track error from the current leg, m (positive = right of the track).
    pub cross_track: Option<f64>,
    /// Index of the waypoint being sailed to.
    pub target: Option<usize>,
    /// True when the controller fell back to its baseline this period.
    pub fallback: bool,
}

/// One logged instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Simulated time, s.
    pub t: f64,
    /// Boat state.
    pub state: State,
    /// Applied input (after clamping).
    pub input: Input,
    /// True wind.
    pub wind: TrueWind,
    /// Force groups (and the apparent wind).
    pub forces: Forces,
    /// Controller annotations.
    pub notes: Annotations,
}

/// A run's samples in time order.
#[derive(Debug, Clone, Default)]
pub struct TimeSeries {
    /// The samples.
    pub samples: Vec<Sample>,
}

/// A number written with `DECIMALS` digits after the point, as the CSVs have always been:
/// the `csv` crate alone would write the shortest round-trip text, which changes the files.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fixed<const DECIMALS: usize>(pub f64);

impl<const DECIMALS: usize> Serialize for Fixed<DECIMALS> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(&format_args!("{:.*}", DECIMALS, self.0))
    }
}

/// A number written as `{}` prints it (`45`, not the `45.0` of the `csv` crate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plain(pub f64);

impl Serialize for Plain {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(&self.0)
    }
}

/// One CSV row: the field names are the header, their order the column order.
#[derive(Serialize)]
struct Row {
    t_s: Fixed<3>,
    north_m: Fixed<4>,
    east_m: Fixed<4>,
    heading_deg: Fixed<4>,
    heel_deg: Fixed<4>,
    surge_m_s: Fixed<5>,
    sway_m_s: Fixed<5>,
    yaw_rate_deg_s: Fixed<5>,
    roll_rate_deg_s: Fixed<5>,
    sail_deg: Fixed<4>,
    rudder_deg: Fixed<4>,
    tws_m_s: Fixed<4>,
    twd_deg: Fixed<4>,
    aws_m_s: Fixed<4>,
    awa_deg: Fixed<4>,
    x_hull_n: Fixed<3>,
    y_hull_n: Fixed<3>,
    k_hull_nm: Fixed<3>,
    n_hull_nm: Fixed<3>,
    x_res_n: Fixed<3>,
    x_rudder_n: Fixed<3>,
    y_rudder_n: Fixed<3>,
    k_rudder_nm: Fixed<3>,
    n_rudder_nm: Fixed<3>,
    x_sail_n: Fixed<3>,
    y_sail_n: Fixed<3>,
    k_sail_nm: Fixed<3>,
    n_sail_nm: Fixed<3>,
    k_hydrostatic_nm: Fixed<3>,
    n_hydrostatic_nm: Fixed<3>,
    heading_ref_deg: Option<Fixed<4>>,
    cross_track_m: Option<Fixed<4>>,
    target: Option<usize>,
    fallback: u8,
}

impl From<&Sample> for Row {
    fn from(s: &Sample) -> Self {
        let (st, f) = (&s.state, &s.forces);
        Row {
            t_s: Fixed(s.t),
            north_m: Fixed(st.north),
            east_m: Fixed(st.east),
            heading_deg: Fixed(st.heading.to_degrees()),
            heel_deg: Fixed(st.heel.to_degrees()),
            surge_m_s: Fixed(st.surge),
            sway_m_s: Fixed(st.sway),
            yaw_rate_deg_s: Fixed(st.yaw_rate.to_degrees()),
            roll_rate_deg_s: Fixed(st.roll_rate.to_degrees()),
            sail_deg: Fixed(s.input.sail.to_degrees()),
            rudder_deg: Fixed(s.input.rudder.to_degrees()),
            tws_m_s: Fixed(s.wind.speed),
            twd_deg: Fixed(s.wind.from.to_degrees()),
            aws_m_s: Fixed(f.apparent_wind.speed),
            awa_deg: Fixed(f.apparent_wind.angle.to_degrees()),
            x_hull_n: Fixed(f.hull.x),
            y_hull_n: Fixed(f.hull.y),
            k_hull_nm: Fixed(f.hull.k),
            n_hull_nm: Fixed(f.hull.n),
            x_res_n: Fixed(f.resistance.x),
            x_rudder_n: Fixed(f.rudder.x),
            y_rudder_n: Fixed(f.rudder.y),
            k_rudder_nm: Fixed(f.rudder.k),
            n_rudder_nm: Fixed(f.rudder.n),
            x_sail_n: Fixed(f.sail.x),
            y_sail_n: Fixed(f.sail.y),
            k_sail_nm: Fixed(f.sail.k),
            n_sail_nm: Fixed(f.sail.n),
            k_hydrostatic_nm: Fixed(f.hydrostatic.k),
            n_hydrostatic_nm: Fixed(f.hydrostatic.n),
            heading_ref_deg: s.notes.heading_ref.map(|h| Fixed(h.to_degrees())),
            cross_track_m: s.notes.cross_track.map(Fixed),
            target: s.notes.target,
            fallback: u8::from(s.notes.fallback),
        }
    }
}

impl TimeSeries {
    /// Writes the series as CSV (degrees for angles, SI otherwise; empty cells for absent notes).
    pub fn write_csv<W: Write>(&self, w: W) -> io::Result<()> {
        let mut csv = csv::Writer::from_writer(w);
        for sample in &self.samples {
            csv.serialize(Row::from(sample))?;
        }
        csv.flush()
    }

    /// The samples with `t` in [from, to).
    pub fn window(&self, from: f64, to: f64) -> impl Iterator<Item = &Sample> {
        self.samples.iter().filter(move |s| s.t >= from && s.t < to)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_rows_have_the_same_number_of_columns() {
        let s = Sample {
            t: 0.0,
            state: State::default(),
            input: Input::default(),
            wind: TrueWind::default(),
            forces: Forces::default(),
            notes: Annotations {
                heading_ref: Some(1.0),
                cross_track: None,
                target: Some(2),
                fallback: true,
            },
        };
        let mut out = Vec::new();
        TimeSeries {
            samples: vec![s, s],
        }
        .write_csv(&mut out)
        .expect("write to memory");
        let text = String::from_utf8(out).expect("utf8");
        let cols: Vec<usize> = text.lines().map(|l| l.split(',').count()).collect();
        assert_eq!(cols.len(), 3);
        assert!(cols.iter().all(|&c| c == cols[0]), "{cols:?}");
    }
}
