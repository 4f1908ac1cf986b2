//! The identification manoeuvre: a control law that makes a log worth fitting. At each of a
//! few true wind angles it settles on the heading, sails a rudder zig-zag (the classic 10/10
//! test of ship manoeuvring: full rudder one way until the heading is 10 deg off, then the
//! other way) and a sail sweep (steps of the boom around the best trim while a heading hold
//! keeps the course), then turns to the next angle. Turning between angles goes the downwind
//! way (gybes, never through the wind), so the boat never stops in irons.
//!
//! The heel limit is held all the time: as the heel nears it (or is about to, at its roll
//! rate) the sail is eased (a larger boom angle spills wind) in proportion to the excess,
//! whatever the phase asks for.

use crate::model::{apparent_wind, wrap_2pi, wrap_pi, Boat, Input, State, TrueWind};
use crate::scenario::{Annotations, ControlLaw};

/// What the manoeuvre sails.
#[derive(Debug, Clone, PartialEq)]
pub struct ManoeuvreConfig {
    /// True wind angles to sail, deg, from the bow, positive = wind over starboard, in the order
    /// sailed (keep the sign changes at the downwind end: 150 then -150, not 60 then -60).
    pub wind_angles_deg: Vec<f64>,
    /// Time to settle on each angle before the zig-zag, s.
    pub settle_s: f64,
    /// Length of the zig-zag, s.
    pub zigzag_s: f64,
    /// Length of the sail sweep, s.
    pub sweep_s: f64,
    /// Zig-zag rudder angle, deg.
    pub zigzag_rudder_deg: f64,
    /// Heading change that reverses the zig-zag rudder, deg.
    pub zigzag_heading_deg: f64,
    /// Boom offsets from the best trim, deg, held in turn through the sweep.
    pub sweep_offsets_deg: Vec<f64>,
    /// Heel above which the sail is eased, deg.
    pub heel_limit_deg: f64,
}

impl Default for ManoeuvreConfig {
    fn default() -> Self {
        ManoeuvreConfig {
            wind_angles_deg: vec![60.0, 90.0, 120.0, 150.0, -150.0, -120.0, -90.0, -60.0],
            settle_s: 15.0,
            zigzag_s: 30.0,
            sweep_s: 30.0,
            zigzag_rudder_deg: 15.0,
            zigzag_heading_deg: 10.0,
            sweep_offsets_deg: vec![-10.0, 15.0, 30.0, 5.0, 20.0, -5.0],
            heel_limit_deg: 20.0,
        }
    }
}

impl ManoeuvreConfig {
    /// Time spent at one wind angle, s.
    pub fn leg_s(&self) -> f64 {
        self.settle_s + self.zigzag_s + self.sweep_s
    }

    /// Total duration, s.
    pub fn duration_s(&self) -> f64 {
        self.leg_s() * self.wind_angles_deg.len() as f64
    }
}

/// The manoeuvre as a control law (it knows only the nominal boat, for the sail trim).
pub struct Manoeuvre {
    cfg: ManoeuvreConfig,
    boat: Boat,
    /// Zig-zag state: the rudder's current side and the heading the zig-zag is centred on.
    zigzag: Option<(f64, f64)>,
    leg: usize,
}

/// Heading-hold gains: rudder per heading error and per yaw rate (the boat's own yaw response
/// is slow, a few seconds, so a PD holds it well without integral action).
const KP: f64 = 1.2;
const KD: f64 = 4.0;
/// Largest rudder the heading hold uses, rad.
const HOLD_RUDDER_MAX: f64 = 0.35;
/// Sail eased per unit of excess heel (deg of boom per deg of heel).
const EASE_PER_HEEL: f64 = 6.0;
/// Easing starts this far below the limit, deg: the roll overshoots by a few degrees within
/// one roll period after a sail step, before any easing can take effect.
const EASE_MARGIN_DEG: f64 = 3.0;
/// The easing looks this far ahead along the roll rate, s: a boat with little roll damping
/// overshoots the margin (hidden_1, roll damping x0.68, reached 20.4 deg with a 20 deg limit
/// on the heel alone).
const EASE_LEAD_S: f64 = 0.5;

impl Manoeuvre {
    /// The manoeuvre for a boat believed to be `boat`.
    pub fn new(cfg: ManoeuvreConfig, boat: &Boat) -> Self {
        Manoeuvre {
            cfg,
            boat: boat.clone(),
            zigzag: None,
            leg: usize::MAX,
        }
    }

    fn hold(&self, target: f64, state: &State) -> f64 {
        (KP * wrap_pi(target - state.heading) - KD * state.yaw_rate)
            .clamp(-HOLD_RUDDER_MAX, HOLD_RUDDER_MAX)
    }
}

impl ControlLaw for Manoeuvre {
    fn control(&mut self, t: f64, state: &State, wind: &TrueWind) -> (Input, Annotations) {
        let leg_s = self.cfg.leg_s();
        let n = self.cfg.wind_angles_deg.len().max(1);
        let leg = ((t / leg_s).floor() as usize).min(n - 1);
        if leg != self.leg {
            self.leg = leg;
            self.zigzag = None;
        }
        let twa = self
            .cfg
            .wind_angles_deg
            .get(leg)
            .copied()
            .unwrap_or(90.0)
            .to_radians();
        let target = wrap_2pi(wind.from - twa);
        let in_leg = t - leg as f64 * leg_s;
        let trim = self
            .boat
            .optimal_sail(apparent_wind(state, wind).angle)
            .to_degrees();
        let (mut sail_deg, rudder) = if in_leg < self.cfg.settle_s {
            (trim, self.hold(target, state))
        } else if in_leg < self.cfg.settle_s + self.cfg.zigzag_s {
            let (side, centre) = *self.zigzag.get_or_insert((1.0, state.heading));
            let off = wrap_pi(state.heading - centre).to_degrees();
            let side = if side > 0.0 && off > self.cfg.zigzag_heading_deg {
                -1.0
            } else if side < 0.0 && off < -self.cfg.zigzag_heading_deg {
                1.0
            } else {
                side
            };
            self.zigzag = Some((side, centre));
            (trim, side * self.cfg.zigzag_rudder_deg.to_radians())
        } else {
            let k = self.cfg.sweep_offsets_deg.len().max(1);
            let in_sweep = in_leg - self.cfg.settle_s - self.cfg.zigzag_s;
            let i = ((in_sweep / self.cfg.sweep_s * k as f64).floor() as usize).min(k - 1);
            let offset = self.cfg.sweep_offsets_deg.get(i).copied().unwrap_or(0.0);
            (trim + offset, self.hold(target, state))
        };
        let ahead = state
            .heel
            .abs()
            .max((state.heel + EASE_LEAD_S * state.roll_rate).abs());
        let excess = ahead.to_degrees() - (self.cfg.heel_limit_deg - EASE_MARGIN_DEG);
        if excess > 0.0 {
            sail_deg = sail_deg.max(trim) + EASE_PER_HEEL * excess;
        }
        let input = Input {
            sail: sail_deg.to_radians(),
            rudder,
        }
        .clamped(&self.boat);
        let notes = Annotations {
            heading_ref: Some(target),
            ..Default::default()
        };
        (input, notes)
    }
}
