//! Line-of-sight guidance along one leg (Fossen): the heading that steers the boat back onto the
//! line from the previous waypoint to the next, `psi_d = pi_p - atan(e / Delta)`.

use crate::model::wrap_2pi;

/// A point in the local north-east frame, m.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Point {
    /// North, m.
    pub north: f64,
    /// East, m.
    pub east: f64,
}

impl Point {
    /// A point from north and east metres.
    pub fn new(north: f64, east: f64) -> Self {
        Point { north, east }
    }

    /// Distance to `other`, m.
    pub fn distance(&self, other: &Point) -> f64 {
        (other.north - self.north).hypot(other.east - self.east)
    }

    /// Compass bearing to `other`, rad in [0, 2 pi).
    pub fn bearing(&self, other: &Point) -> f64 {
        wrap_2pi((other.east - self.east).atan2(other.north - self.north))
    }
}

/// A straight leg from one point to the next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leg {
    /// Where the leg starts.
    pub from: Point,
    /// The waypoint it leads to.
    pub to: Point,
}

/// Where the boat is relative to a leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegPosition {
    /// Distance travelled along the leg from its start, m (negative before the start).
    pub along_track: f64,
    /// Signed cross-track error, m: positive when the boat is to the right (starboard side) of
    /// the track looking along it.
    pub cross_track: f64,
    /// The leg's direction, rad.
    pub course: f64,
    /// The leg's length, m.
    pub length: f64,
}

impl Leg {
    /// The boat's along- and cross-track position on this leg.
    pub fn locate(&self, p: &Point) -> LegPosition {
        let (dn, de) = (
            self.to.north - self.from.north,
            self.to.east - self.from.east,
        );
        let length = dn.hypot(de);
        let course = if length > 0.0 {
            wrap_2pi(de.atan2(dn))
        } else {
            0.0
        };
        let (c, s) = (course.cos(), course.sin());
        let (pn, pe) = (p.north - self.from.north, p.east - self.from.east);
        LegPosition {
            along_track: pn * c + pe * s,
            cross_track: -pn * s + pe * c,
            course,
            length,
        }
    }

    /// LOS heading for a boat at `p` with look-ahead distance `lookahead` m.
    pub fn los_heading(&self, p: &Point, lookahead: f64) -> f64 {
        self.los_heading_biased(p, lookahead, 0.0)
    }

    /// LOS heading steering as if the cross-track error were `bias_m` larger (integral LOS
    /// adds its integral here).
    pub fn los_heading_biased(&self, p: &Point, lookahead: f64, bias_m: f64) -> f64 {
        let pos = self.locate(p);
        if pos.length == 0.0 {
            return p.bearing(&self.to);
        }
        wrap_2pi(pos.course - ((pos.cross_track + bias_m) / lookahead).atan())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn east_leg() -> Leg {
        Leg {
            from: Point::new(0.0, 0.0),
            to: Point::new(0.0, 100.0),
        }
    }

    #[test]
    fn cross_track_is_positive_to_the_right_of_the_track() {
        // Sailing east, the right-hand side is south.
        let pos = east_leg().locate(&Point::new(-5.0, 30.0));
        assert!((pos.cross_track - 5.0).abs() < 1e-12 && (pos.along_track - 30.0).abs() < 1e-12);
        assert!((pos.course - FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn los_steers_back_toward_the_line() {
        let leg = east_leg();
        // South of an eastward track: steer left of east (toward north), and vice versa.
        let h = leg.los_heading(&Point::new(-10.0, 20.0), 20.0);
        assert!((h - (FRAC_PI_2 - 0.5f64.atan())).abs() < 1e-12);
        let h = leg.los_heading(&Point::new(10.0, 20.0), 20.0);
        assert!(h > FRAC_PI_2);
        assert!((leg.los_heading(&Point::new(0.0, 50.0), 20.0) - FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn los_across_north_wraps() {
        let leg = Leg {
            from: Point::new(0.0, 0.0),
            to: Point::new(100.0, 0.0),
        };
        // East of a northward track (right side): steer a little west of north, i.e. near 360.
        let h = leg.los_heading(&Point::new(10.0, 2.0), 20.0);
        assert!(h > 6.0 && h < std::f64::consts::TAU, "{h}");
    }
}
