//! Every force and moment of the model (docs/model.md), grouped as the model builds them: hull
//! lift/drag with damping, residuary resistance, rudder, sail, hydrostatic restoring moment and
//! still-water damping. Each group is returned separately so that logs and tests can check the
//! balances (hull and rudder side force against the sail's, for instance).
//!
//! Sign choices (pinned by tests here and in `tests/physics.rs`):
//! - Rudder angle of attack `a_R = delta_r + gamma_R beta`, beta = atan2(v, u). The paper writes
//!   `a_R = delta + beta`; the opposite sign, `delta_r - gamma_R beta`, would make a drifting
//!   boat's rudder push it further sideways. With `+`, a centred rudder on a boat drifting to
//!   starboard makes a side force to port (it resists the drift), as a keel-like foil must.
//! - Sail side force and heeling moment point to leeward (`side = sign(awa)`), the centre of
//!   effort is above the CG (z_ce < 0), so the boat heels to leeward.

use super::boat::Boat;
use super::wind::{apparent_wind, ApparentWind, TrueWind};
use super::{Input, State};

/// A generalised force in the horizontal body frame: surge X, sway Y (N), roll K, yaw N (N m).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GenForce {
    /// Surge force, N, forward positive.
    pub x: f64,
    /// Sway force, N, starboard positive.
    pub y: f64,
    /// Roll moment, N m, starboard side down positive.
    pub k: f64,
    /// Yaw moment, N m, clockwise (bow to starboard) positive.
    pub n: f64,
}

impl GenForce {
    fn add(self, o: GenForce) -> GenForce {
        GenForce {
            x: self.x + o.x,
            y: self.y + o.y,
            k: self.k + o.k,
            n: self.n + o.n,
        }
    }
}

/// The force groups acting on the boat at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Forces {
    /// Hull lift and drag with the rate damping terms.
    pub hull: GenForce,
    /// Residuary (wave and friction) resistance.
    pub resistance: GenForce,
    /// Rudder.
    pub rudder: GenForce,
    /// Sail.
    pub sail: GenForce,
    /// Hydrostatic restoring moment and still-water damping.
    pub hydrostatic: GenForce,
    /// The apparent wind the sail saw.
    pub apparent_wind: ApparentWind,
}

impl Forces {
    /// Sum of every group.
    pub fn total(&self) -> GenForce {
        self.hull
            .add(self.resistance)
            .add(self.rudder)
            .add(self.sail)
            .add(self.hydrostatic)
    }
}

/// All forces at `state` with `input` (clamped to the boat's limits) in `wind`.
pub fn forces(boat: &Boat, state: &State, input: &Input, wind: &TrueWind) -> Forces {
    let input = input.clamped(boat);
    let aw = apparent_wind(state, wind);
    Forces {
        hull: hull(boat, state),
        resistance: resistance(boat, state),
        rudder: rudder(boat, state, input.rudder),
        sail: sail(boat, state, input.sail, &aw),
        hydrostatic: hydrostatic(boat, state),
        apparent_wind: aw,
    }
}

/// Hull lift/drag (paper eq. 3) plus the rate damping terms the paper omits.
fn hull(boat: &Boat, s: &State) -> GenForce {
    let c = &boat.hull_coefficients;
    let d = &boat.damping;
    let rho = boat.environment.rho_water;
    let (l, dr) = (boat.hull.length, boat.hull.draft);
    let vb = s.surge.hypot(s.sway);
    let vp_max = c.max_drift_deg.to_radians().sin();
    let vp = if vb > 0.0 {
        (s.sway / vb).clamp(-vp_max, vp_max)
    } else {
        0.0
    };
    let phi = s.heel;
    let q = 0.5 * rho * vb * vb * l * dr;
    let (vp2, phi2) = (vp * vp, phi * phi);
    let side = |a: f64, b: f64, e: f64, f: f64, g: f64| {
        a * vp + b * phi + e * vp * phi2 + f * vp2 * phi + g * vp2 * vp
    };
    GenForce {
        x: (c.x_vv * vp2 + c.x_phiphi * phi2 + c.x_vvvv * vp2 * vp2) * q
            + d.x_vr * s.sway * s.yaw_rate * 0.5 * rho * l * l * dr,
        y: side(c.y_v, c.y_phi, c.y_vphiphi, c.y_vvphi, c.y_vvv) * q
            + (d.y_rp * s.roll_rate + d.y_rr * s.yaw_rate) * 0.5 * rho * l * l * dr * vb,
        k: side(c.k_v, c.k_phi, c.k_vphiphi, c.k_vvphi, c.k_vvv) * q * dr
            + d.k_rp * s.roll_rate * 0.5 * rho * l * l * dr * dr * vb,
        n: side(c.n_v, c.n_phi, c.n_vphiphi, c.n_vvphi, c.n_vvv) * q * l
            + d.n_rr * s.yaw_rate * 0.5 * rho * l * l * l * dr * vb,
    }
}

/// Residuary resistance: C_T(Fn) on 0.5 rho_w V_B^2 L D, always against the surge velocity.
fn resistance(boat: &Boat, s: &State) -> GenForce {
    let g = boat.environment.gravity;
    let l = boat.hull.length;
    let fn_ = (s.surge.abs() / (g * l).sqrt()).min(boat.resistance.fn_max);
    let ct = boat
        .resistance
        .ct_polynomial
        .iter()
        .fold(0.0, |acc, c| acc * fn_ + c);
    let vb2 = s.surge * s.surge + s.sway * s.sway;
    let q = 0.5 * boat.environment.rho_water * vb2 * l * boat.hull.draft;
    let against = if s.surge > 0.0 {
        -1.0
    } else if s.surge < 0.0 {
        1.0
    } else {
        0.0
    };
    GenForce {
        x: against * ct * q,
        ..Default::default()
    }
}

/// Rudder forces (paper eq. 4) with flow straightening.
///
/// Ahead, `sin(a_R) = sin(delta_r + gamma_R beta)` exactly as the paper. The angle of attack is
/// computed as the cross product of the rudder chord and the (straightened) inflow, which is the
/// same thing ahead and stays right when the boat goes astern (in irons, after a failed tack):
/// then the flow meets the trailing edge and the side force reverses.
fn rudder(boat: &Boat, s: &State, delta: f64) -> GenForce {
    let r = &boat.rudder;
    let vb2 = s.surge * s.surge + s.sway * s.sway;
    if vb2 == 0.0 {
        return GenForce::default();
    }
    let q = 0.5 * boat.environment.rho_water * vb2 * boat.hull.length * boat.hull.draft;
    // Drift angle measured from the axis the water flows along (bow-to-stern or stern-to-bow).
    let beta = s.sway.atan2(s.surge.abs());
    let gamma_r =
        (r.flow_straightening_per_deg * beta.to_degrees().abs()).min(r.flow_straightening_max);
    // Straightened inflow: the same axial speed, drift reduced to gamma_R beta.
    let v_eff = s.surge.abs() * (gamma_r * beta).tan();
    let w = s.surge.hypot(v_eff);
    let sin_a = if w > 0.0 {
        (v_eff * delta.cos() + s.surge * delta.sin()) / w
    } else {
        0.0
    };
    let cos_d = delta.cos();
    let cos_phi = s.heel.cos();
    GenForce {
        x: r.c_xd * sin_a * delta.sin() * q,
        y: r.c_yd * sin_a * cos_d * cos_phi * q,
        k: r.c_kd * sin_a * cos_d * q * boat.hull.draft,
        n: r.c_nd * sin_a * cos_d * cos_phi * q * boat.hull.length,
    }
}

/// Sail forces (paper eqs. 6-7), the boom always to leeward.
fn sail(boat: &Boat, s: &State, sail: f64, aw: &ApparentWind) -> GenForce {
    let gamma = aw.angle.abs();
    let (cx, cy) = boat.sail_coefficients(gamma, sail);
    let qa = 0.5 * boat.environment.rho_air * aw.speed * aw.speed * boat.sail.area;
    // Leeward is to port (negative y) when the wind comes over starboard (positive awa).
    let side = if aw.angle >= 0.0 { 1.0 } else { -1.0 };
    let (sin_phi, cos_phi) = s.heel.sin_cos();
    let x = cx * cos_phi * cos_phi * qa;
    let y = -side * cy * cos_phi * cos_phi * qa;
    GenForce {
        x,
        y,
        k: -boat.sail.z_ce * (-side * cy * qa) * cos_phi,
        n: boat.sail.x_ce * y + boat.sail.z_ce * sin_phi * x,
    }
}

/// Restoring moment of initial stability and the still-water roll/yaw damping.
fn hydrostatic(boat: &Boat, s: &State) -> GenForce {
    let righting = -boat.hull.mass * boat.environment.gravity * boat.hull.gm * s.heel.sin();
    GenForce {
        k: righting - boat.damping.roll_still_water * s.roll_rate,
        n: -boat.damping.yaw_still_water * s.yaw_rate,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ahead(speed: f64) -> State {
        State {
            surge: speed,
            ..Default::default()
        }
    }

    #[test]
    fn residuary_resistance_matches_the_check_values() {
        let boat = Boat::fujin();
        let r2 = -resistance(&boat, &ahead(2.0)).x;
        let r3 = -resistance(&boat, &ahead(3.0)).x;
        // docs/model.md, reference values: about 230 N at 2 m/s and 590 N at 3 m/s (227 and 585 by its own numbers).
        assert!((r2 - 227.0).abs() < 5.0, "{r2}");
        assert!((r3 - 585.0).abs() < 10.0, "{r3}");
        assert!(
            resistance(&boat, &ahead(-2.0)).x > 0.0,
            "astern resistance acts forward"
        );
    }

    #[test]
    fn positive_rudder_turns_the_bow_to_starboard() {
        let boat = Boat::fujin();
        let f = rudder(&boat, &ahead(2.0), 10f64.to_radians());
        assert!(f.n > 0.0 && f.y < 0.0, "{f:?}");
    }

    #[test]
    fn rudder_ahead_is_the_papers_formula() {
        let boat = Boat::fujin();
        let s = State {
            surge: 2.0,
            sway: 0.3,
            ..Default::default()
        };
        let delta = 5f64.to_radians();
        let beta = 0.3f64.atan2(2.0);
        let gamma = (0.057 * beta.to_degrees()).min(0.8);
        let q = 0.5 * 1025.0 * (4.0 + 0.09) * 8.8 * 2.02;
        let expected = -0.180 * (delta + gamma * beta).sin() * delta.cos() * q;
        assert!((rudder(&boat, &s, delta).y - expected).abs() < 1e-6 * q);
    }

    #[test]
    fn rudder_astern_reverses() {
        let boat = Boat::fujin();
        let delta = 10f64.to_radians();
        let ahead = rudder(
            &boat,
            &State {
                surge: 1.0,
                ..Default::default()
            },
            delta,
        );
        let astern = rudder(
            &boat,
            &State {
                surge: -1.0,
                ..Default::default()
            },
            delta,
        );
        assert!((ahead.y + astern.y).abs() < 1e-9 && (ahead.n + astern.n).abs() < 1e-9);
        assert!(astern.x > 0.0, "rudder drag opposes astern motion");
    }

    #[test]
    fn hull_side_force_opposes_drift_at_any_angle() {
        let boat = Boat::fujin();
        for drift_deg in [2.0, 10.0, 20.0, 45.0, 90.0, 135.0] {
            let b: f64 = f64::to_radians(drift_deg);
            let s = State {
                surge: b.cos(),
                sway: b.sin(),
                ..Default::default()
            };
            assert!(hull(&boat, &s).y < 0.0, "drift {drift_deg} deg");
        }
    }

    #[test]
    fn resistance_never_becomes_thrust() {
        let boat = Boat::fujin();
        for v in [0.5, 2.0, 5.0, 8.0, 12.0] {
            assert!(resistance(&boat, &ahead(v)).x < 0.0, "{v} m/s");
        }
    }

    #[test]
    fn centred_rudder_resists_drift() {
        let boat = Boat::fujin();
        let s = State {
            surge: 2.0,
            sway: 0.2,
            ..Default::default()
        };
        assert!(rudder(&boat, &s, 0.0).y < 0.0);
    }

    #[test]
    fn sail_force_equals_the_table_formula() {
        let boat = Boat::fujin();
        // (awa deg, sail deg): table points of the angle of attack, so Cl and Cd are exact.
        for (awa_deg, sail_deg, cl, cd) in [
            (90.0, 60.0, 1.15, 0.35),
            (45.0, 20.0, 0.94, 0.26),
            (-120.0, 80.0, 1.28, 0.54),
        ] {
            let awa = f64::to_radians(awa_deg);
            let aw = ApparentWind {
                speed: 6.0,
                angle: awa,
            };
            let s = State {
                heel: 0.1,
                ..Default::default()
            };
            let f = sail(&boat, &s, f64::to_radians(sail_deg), &aw);
            let g = awa.abs();
            let qa = 0.5 * 1.205 * 36.0 * 59.3;
            let cx = cl * g.sin() - cd * g.cos();
            let cy = cl * g.cos() + cd * g.sin();
            let side = awa.signum();
            let c2 = 0.1f64.cos().powi(2);
            assert!((f.x - cx * c2 * qa).abs() < 1e-6, "X at awa {awa_deg}");
            assert!(
                (f.y + side * cy * c2 * qa).abs() < 1e-6,
                "Y at awa {awa_deg}"
            );
            assert!(
                (f.k - 6.13 * (-side * cy * qa) * 0.1f64.cos()).abs() < 1e-6,
                "K at awa {awa_deg}"
            );
            let n = 0.67 * f.y - 6.13 * 0.1f64.sin() * f.x;
            assert!((f.n - n).abs() < 1e-6, "N at awa {awa_deg}");
        }
    }

    #[test]
    fn sail_heels_and_pushes_to_leeward() {
        let boat = Boat::fujin();
        let aw = ApparentWind {
            speed: 6.0,
            angle: f64::to_radians(60.0),
        };
        let f = sail(&boat, &State::default(), f64::to_radians(25.0), &aw);
        assert!(f.x > 0.0 && f.y < 0.0 && f.k < 0.0, "{f:?}");
    }

    #[test]
    fn righting_moment_opposes_heel() {
        let boat = Boat::fujin();
        let s = State {
            heel: 0.2,
            ..Default::default()
        };
        let k = hydrostatic(&boat, &s).k;
        assert!((k + 4410.0 * 9.81 * 1.45 * 0.2f64.sin()).abs() < 1e-6);
    }
}
