//! What the emulated flight controller measures: the model's true values plus seeded Gaussian
//! noise (one ChaCha stream, so a seed and a message schedule give the same numbers every run),
//! and the local north/east position turned into latitude/longitude around home with the
//! flat-earth approximation ArduPilot itself uses for short distances.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::model::{wrap_pi, ApparentWind};

/// Standard deviations of the measurement noise (SI, radians).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Noise {
    /// Roll (and pitch), rad.
    pub attitude: f64,
    /// Heading, rad.
    pub heading: f64,
    /// Horizontal position, m.
    pub position: f64,
    /// Wind speed, m/s.
    pub wind_speed: f64,
    /// Wind direction, rad.
    pub wind_direction: f64,
}

/// The noise source.
#[derive(Debug, Clone)]
pub struct Sensors {
    rng: ChaCha8Rng,
    /// Noise levels in force.
    pub noise: Noise,
}

impl Sensors {
    /// Sensors with `noise`, drawing from a generator seeded with `seed`.
    pub fn new(seed: u64, noise: Noise) -> Self {
        Sensors {
            rng: ChaCha8Rng::seed_from_u64(seed),
            noise,
        }
    }

    /// A zero-mean Gaussian sample of standard deviation `std` (rand_distr's ziggurat
    /// sampler, scaled as its `Normal` does; scaling here needs no check that `std` is valid).
    ///
    /// Drawn even when `std` is 0, so changing one noise level does not reshuffle the others.
    pub fn gaussian(&mut self, std: f64) -> f64 {
        let z: f64 = self.rng.sample(StandardNormal);
        std * z
    }

    /// The wind vane's reading of `aw`: speed and angle each with their noise (speed drawn
    /// first), the speed never below 0, the angle wrapped to (-pi, pi].
    pub fn apparent_wind(&mut self, aw: ApparentWind) -> ApparentWind {
        let speed = (aw.speed + self.gaussian(self.noise.wind_speed)).max(0.0);
        let angle = wrap_pi(aw.angle + self.gaussian(self.noise.wind_direction));
        ApparentWind { speed, angle }
    }
}

pub use crate::guidance::geo::{to_deg_e7, GeoOrigin, EARTH_RADIUS_M};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_noise() {
        let noise = Noise::default();
        let mut a = Sensors::new(7, noise);
        let mut b = Sensors::new(7, noise);
        let mut c = Sensors::new(8, noise);
        let xa: Vec<f64> = (0..5).map(|_| a.gaussian(1.0)).collect();
        let xb: Vec<f64> = (0..5).map(|_| b.gaussian(1.0)).collect();
        let xc: Vec<f64> = (0..5).map(|_| c.gaussian(1.0)).collect();
        assert_eq!(xa, xb);
        assert_ne!(xa, xc);
        assert_eq!(a.gaussian(0.0), 0.0);
    }

    #[test]
    fn noise_has_the_asked_spread() {
        let mut s = Sensors::new(1, Noise::default());
        let n = 20_000;
        let x: Vec<f64> = (0..n).map(|_| s.gaussian(2.0)).collect();
        let mean = x.iter().sum::<f64>() / n as f64;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.05, "{mean}");
        assert!((var.sqrt() - 2.0).abs() < 0.05, "{}", var.sqrt());
    }

    #[test]
    fn flat_earth_around_home() {
        let home = GeoOrigin::from_degrees(60.0, 10.0);
        let (lat, lon) = home.to_global(1000.0, 1000.0);
        // 1 km north is 1/111.32 deg of latitude; east, twice that at 60 deg.
        assert!((lat.to_degrees() - 60.0 - 0.008_983).abs() < 1e-5);
        assert!((lon.to_degrees() - 10.0 - 0.017_966).abs() < 1e-5);
        assert_eq!(to_deg_e7(home.lat), 600_000_000);
    }
}
