//! The local north-east frame around a geographic origin (flat earth, as ArduPilot's own
//! location arithmetic): mission items and GPS fixes in latitude/longitude become metres for
//! guidance, and the emulator's metres become latitude/longitude for its GPS.

/// Mean equatorial Earth radius of WGS-84, m (ArduPilot's LOCATION_SCALING_FACTOR basis).
pub const EARTH_RADIUS_M: f64 = 6_378_137.0;

/// The geographic origin of the local north-east frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoOrigin {
    /// Latitude, rad.
    pub lat: f64,
    /// Longitude, rad.
    pub lon: f64,
}

impl GeoOrigin {
    /// An origin given in degrees (the edge: files and flags).
    pub fn from_degrees(lat_deg: f64, lon_deg: f64) -> Self {
        GeoOrigin {
            lat: lat_deg.to_radians(),
            lon: lon_deg.to_radians(),
        }
    }

    /// Latitude and longitude of a point `north`, `east` metres from the origin, rad.
    pub fn to_global(&self, north: f64, east: f64) -> (f64, f64) {
        let lat = self.lat + north / EARTH_RADIUS_M;
        // The east-west metre per radian shrinks with the cosine of the latitude.
        let lon = self.lon + east / (EARTH_RADIUS_M * self.lat.cos().max(1e-6));
        (lat, lon)
    }
}

/// An angle in rad as MAVLink's degE7, saturated to the i32 range.
pub fn to_deg_e7(rad: f64) -> i32 {
    (rad.to_degrees() * 1e7)
        .round()
        .clamp(i32::MIN as f64, i32::MAX as f64) as i32
}

impl GeoOrigin {
    /// North and east metres of a point at `lat`, `lon` (rad) from the origin.
    pub fn to_local(&self, lat: f64, lon: f64) -> (f64, f64) {
        let north = (lat - self.lat) * EARTH_RADIUS_M;
        let east =
            crate::model::wrap_pi(lon - self.lon) * EARTH_RADIUS_M * self.lat.cos().max(1e-6);
        (north, east)
    }

    /// North and east metres of a point given in degE7 (MAVLink's integers).
    pub fn to_local_e7(&self, lat_e7: i32, lon_e7: i32) -> (f64, f64) {
        self.to_local(
            (f64::from(lat_e7) / 1e7).to_radians(),
            (f64::from(lon_e7) / 1e7).to_radians(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_and_global_are_inverse() {
        let o = GeoOrigin::from_degrees(36.0664, 120.37);
        for (n, e) in [(0.0, 0.0), (100.0, -250.0), (-3000.0, 4000.0)] {
            let (lat, lon) = o.to_global(n, e);
            let (n2, e2) = o.to_local(lat, lon);
            assert!(
                (n - n2).abs() < 1e-6 && (e - e2).abs() < 1e-6,
                "{n} {e} -> {n2} {e2}"
            );
        }
        let (n, e) = o.to_local_e7(to_deg_e7(o.to_global(100.0, 0.0).0), to_deg_e7(o.lon));
        assert!(
            (n - 100.0).abs() < 0.02 && e.abs() < 0.02,
            "degE7 resolution is about 1 cm"
        );
    }
}
