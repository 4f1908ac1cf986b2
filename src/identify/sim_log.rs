//! Logs made in process: the identification manoeuvre sailed on the emulator's model of any
//! boat file, with the sensor noise a real boat's log carries, and the conversion of a run's
//! time series into the fit's log.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::model::{wrap_2pi, Boat};
use crate::scenario::{simulate, Course, InitialState, Scenario, TimeSeries, Timing, WindSpec};

use crate::scenario::wind::WindSegment;

use super::log::{FitLog, LogSample};
use super::manoeuvre::{Manoeuvre, ManoeuvreConfig};

/// Standard deviations of the sensor noise added to a simulated log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorNoise {
    /// Compass heading, deg.
    pub heading_deg: f64,
    /// Heel, deg.
    pub heel_deg: f64,
    /// Yaw and roll rate, deg/s.
    pub rate_deg_s: f64,
    /// Surge and sway (from GPS velocity and heading), m/s.
    pub speed_m_s: f64,
    /// True wind speed, m/s.
    pub wind_speed_m_s: f64,
    /// True wind direction, deg.
    pub wind_from_deg: f64,
}

impl Default for SensorNoise {
    /// Typical small-boat sensors: an AHRS (0.5 deg heading, 0.3 deg heel, 0.3 deg/s rates),
    /// a GPS velocity of a few cm/s, and a vane and anemometer.
    fn default() -> Self {
        SensorNoise {
            heading_deg: 0.5,
            heel_deg: 0.3,
            rate_deg_s: 0.3,
            speed_m_s: 0.03,
            wind_speed_m_s: 0.2,
            wind_from_deg: 3.0,
        }
    }
}

/// The wind the manoeuvre is sailed in by default: from the west, 4.5 m/s for the first half
/// and 6.5 m/s for the second (two speeds separate the speed-dependent hull terms from the
/// sail's, which scale with the apparent wind).
pub fn manoeuvre_wind(cfg: &ManoeuvreConfig) -> WindSpec {
    WindSpec {
        segments: vec![
            WindSegment {
                start_s: 0.0,
                speed: 4.5,
                from_deg: 270.0,
            },
            WindSegment {
                start_s: (cfg.duration_s() / 2.0).round(),
                speed: 6.5,
                from_deg: 270.0,
            },
        ],
        ramp_s: 5.0,
        gusts: None,
    }
}

/// Sails the manoeuvre on `boat` (the emulator's, true, boat), steered by a law that knows
/// only `nominal` (for the sail trim), and returns the exact time series.
pub fn sail_manoeuvre(
    boat: &Boat,
    nominal: &Boat,
    cfg: &ManoeuvreConfig,
    wind: &WindSpec,
    progress: &mut dyn FnMut(f64),
) -> TimeSeries {
    let first = cfg.wind_angles_deg.first().copied().unwrap_or(90.0);
    let from = wind.segments.first().map(|s| s.from_deg).unwrap_or(270.0);
    let scenario = Scenario {
        name: "identification manoeuvre".into(),
        description: "rudder zig-zags and sail sweeps at several wind angles".into(),
        duration_s: cfg.duration_s(),
        boat: boat.clone(),
        initial: InitialState {
            heading_deg: wrap_2pi((from - first).to_radians()).to_degrees(),
            surge_m_s: 2.0,
            ..Default::default()
        },
        wind: wind.clone(),
        course: Course::default(),
        fixed_input: None,
        home: None,
        params: Vec::new(),
        wind_speed_sensor: true,
    };
    let mut law = Manoeuvre::new(cfg.clone(), nominal);
    simulate(
        &scenario,
        &wind.field(),
        Timing::default(),
        cfg.duration_s(),
        &mut law,
        progress,
    )
}

/// Adds seeded Gaussian sensor noise to the measured channels of `series` (state and wind;
/// the logged inputs are the commands, known exactly; the force columns stay the emulator's).
pub fn add_noise(series: &mut TimeSeries, noise: &SensorNoise, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut draw = |std: f64| match Normal::new(0.0, std.max(0.0)) {
        Ok(n) => n.sample(&mut rng),
        Err(_) => 0.0,
    };
    for s in &mut series.samples {
        let st = &mut s.state;
        st.heading = wrap_2pi(st.heading + draw(noise.heading_deg.to_radians()));
        st.heel += draw(noise.heel_deg.to_radians());
        st.yaw_rate += draw(noise.rate_deg_s.to_radians());
        st.roll_rate += draw(noise.rate_deg_s.to_radians());
        st.surge += draw(noise.speed_m_s);
        st.sway += draw(noise.speed_m_s);
        s.wind.speed = (s.wind.speed + draw(noise.wind_speed_m_s)).max(0.0);
        s.wind.from = wrap_2pi(s.wind.from + draw(noise.wind_from_deg.to_radians()));
    }
}

/// The fit's log of a run's time series.
pub fn from_series(series: &TimeSeries) -> FitLog {
    FitLog {
        samples: series
            .samples
            .iter()
            .map(|s| LogSample {
                t: s.t,
                state: s.state,
                input: s.input,
                wind: s.wind,
            })
            .collect(),
    }
}
