//! A run's time series: one sample per logging interval with the state, the inputs, the wind
//! and every force group, written as CSV with fixed formatting so equal runs give equal files.

use std::io::{self, Write};

use crate::model::{Forces, GenForce, Input, State, TrueWind};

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

const HEADER: &str =
    "t_s,north_m,east_m,heading_deg,heel_deg,surge_m_s,sway_m_s,yaw_rate_deg_s,roll_rate_deg_s,\
sail_deg,rudder_deg,tws_m_s,twd_deg,aws_m_s,awa_deg,\
x_hull_n,y_hull_n,k_hull_nm,n_hull_nm,x_res_n,\
x_rudder_n,y_rudder_n,k_rudder_nm,n_rudder_nm,\
x_sail_n,y_sail_n,k_sail_nm,n_sail_nm,k_hydrostatic_nm,n_hydrostatic_nm,\
heading_ref_deg,cross_track_m,target,fallback";

impl TimeSeries {
    /// Writes the series as CSV (degrees for angles, SI otherwise; empty cells for absent notes).
    pub fn write_csv<W: Write>(&self, mut w: W) -> io::Result<()> {
        writeln!(w, "{HEADER}")?;
        for s in &self.samples {
            let st = &s.state;
            let f = &s.forces;
            let g = |x: &GenForce| format!("{:.3},{:.3},{:.3},{:.3}", x.x, x.y, x.k, x.n);
            let opt = |v: Option<f64>| v.map(|v| format!("{v:.4}")).unwrap_or_default();
            writeln!(
                w,
                "{:.3},{:.4},{:.4},{:.4},{:.4},{:.5},{:.5},{:.5},{:.5},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{},{:.3},{},{},{:.3},{:.3},{},{},{},{}",
                s.t,
                st.north,
                st.east,
                st.heading.to_degrees(),
                st.heel.to_degrees(),
                st.surge,
                st.sway,
                st.yaw_rate.to_degrees(),
                st.roll_rate.to_degrees(),
                s.input.sail.to_degrees(),
                s.input.rudder.to_degrees(),
                s.wind.speed,
                s.wind.from.to_degrees(),
                f.apparent_wind.speed,
                f.apparent_wind.angle.to_degrees(),
                g(&f.hull),
                f.resistance.x,
                g(&f.rudder),
                g(&f.sail),
                f.hydrostatic.k,
                f.hydrostatic.n,
                opt(s.notes.heading_ref.map(f64::to_degrees)),
                opt(s.notes.cross_track),
                s.notes.target.map(|t| t.to_string()).unwrap_or_default(),
                u8::from(s.notes.fallback),
            )?;
        }
        Ok(())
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
