//! The MPC's settings: the MPC_* parameters and [`MpcConfig`], with the paper's settings
//! ([`MpcConfig::paper`]) beside the defaults.

use crate::params::{ParamDef, ParamStore};

use super::baseline::{SAIL_ANGLE_MAX, SAIL_ANGLE_MIN};
use super::condense::HeelBound;
use super::discretize::Discretisation;
use super::qp::QpLimits;

/// MPC_T: sampling period of the MPC.
pub const MPC_T: ParamDef = ParamDef::real(
    "MPC_T",
    0.5,
    0.1,
    5.0,
    "s",
    "MPC sampling period T (also the control period)",
);
/// MPC_N: prediction horizon.
pub const MPC_N: ParamDef =
    ParamDef::int("MPC_N", 10.0, 2.0, 40.0, "MPC prediction horizon N, steps");
/// MPC_QY_YAW: yaw error weight.
pub const MPC_QY_YAW: ParamDef = ParamDef::real(
    "MPC_QY_YAW",
    1.0,
    0.0,
    1000.0,
    "",
    "MPC weight on the yaw error",
);
/// MPC_QY_ROLL: roll weight.
pub const MPC_QY_ROLL: ParamDef = ParamDef::real(
    "MPC_QY_ROLL",
    0.0,
    0.0,
    1000.0,
    "",
    "MPC weight on the roll angle (collaborative forms; the paper's 2, the default 0 leaves heel to MPC_HEEL_MAX)",
);
/// MPC_ROLL_REF: what the roll output is steered toward (collaborative forms).
pub const MPC_ROLL_REF: ParamDef = ParamDef::int(
    "MPC_ROLL_REF",
    1.0,
    0.0,
    1.0,
    "Roll reference: 0 upright (the paper); 1 the heel of maximum-thrust trim, capped at SAIL_HEEL_MAX",
);
/// MPC_QU_SAIL: sail deviation weight.
pub const MPC_QU_SAIL: ParamDef = ParamDef::real(
    "MPC_QU_SAIL",
    0.1,
    0.001,
    1000.0,
    "",
    "MPC weight on the sail's deviation from the maximum-thrust angle",
);
/// MPC_QU_RUD: rudder deviation weight.
pub const MPC_QU_RUD: ParamDef = ParamDef::real(
    "MPC_QU_RUD",
    1.0,
    0.001,
    1000.0,
    "",
    "MPC weight on the rudder's deviation from its reference",
);
/// MPC_OF_QU_RUD: the offset-free form's rudder weight.
pub const MPC_OF_QU_RUD: ParamDef = ParamDef::real(
    "MPC_OF_QU_RUD",
    0.3,
    0.001,
    1000.0,
    "",
    "Offset-free MPC: weight on the rudder's deviation from the steady helm (MPC_QU_RUD in the other forms)",
);
/// MPC_MAX_ITER: solver iteration limit. 100, not 50: the active-set solver counts every
/// change of its active set, and in gusty 11 m/s wind some steps need more than 50 (the
/// 16-cell 11 m/s sweep fell back 71 times collaborative and 141 times offset-free at 50,
/// never at 100, with Clarabel's completions and times).
pub const MPC_MAX_ITER: ParamDef = ParamDef::int(
    "MPC_MAX_ITER",
    100.0,
    1.0,
    500.0,
    "QP solver iteration limit; beyond it the step falls back to the baseline",
);
/// MPC_TIME_MAX: the solver's time budget per step.
pub const MPC_TIME_MAX: ParamDef = ParamDef::real(
    "MPC_TIME_MAX",
    100.0,
    1.0,
    5000.0,
    "ms",
    "QP solver time budget per step; a step that runs out falls back to the baseline (counted)",
);
/// MPC_DIST_GAIN: disturbance estimate gain (offset-free).
pub const MPC_DIST_GAIN: ParamDef = ParamDef::real(
    "MPC_DIST_GAIN",
    0.3,
    0.0,
    1.0,
    "",
    "Offset-free MPC: yaw disturbance estimate gain per period",
);
/// MPC_YAW_I: integral gain on the yaw error (offset-free).
pub const MPC_YAW_I: ParamDef = ParamDef::real(
    "MPC_YAW_I",
    0.1,
    0.0,
    2.0,
    "1/s",
    "Offset-free MPC: integral gain on the yaw error",
);
/// MPC_YAW_IMAX: largest yaw reference shift by the integral (offset-free).
pub const MPC_YAW_IMAX: ParamDef = ParamDef::real(
    "MPC_YAW_IMAX",
    10.0,
    0.0,
    45.0,
    "deg",
    "Offset-free MPC: largest yaw reference shift the integral may make",
);

/// MPC_DISC: how the linearisation is discretised.
pub const MPC_DISC: ParamDef = ParamDef::int(
    "MPC_DISC",
    0.0,
    0.0,
    1.0,
    "Discretisation: 0 exact zero-order hold; 1 forward Euler (the paper's, unstable for roll at T 0.5 s)",
);
/// MPC_HEEL_MAX: the soft heel bound (collaborative forms).
pub const MPC_HEEL_MAX: ParamDef = ParamDef::real(
    "MPC_HEEL_MAX",
    12.0,
    0.0,
    60.0,
    "deg",
    "MPC soft heel bound |phi| <= MPC_HEEL_MAX + slack (collaborative forms); 0 = off",
);
/// MPC_HEEL_W: the penalty on the heel bound's slack.
pub const MPC_HEEL_W: ParamDef = ParamDef::real(
    "MPC_HEEL_W",
    1000.0,
    1.0,
    1.0e6,
    "1/rad2",
    "MPC weight on the squared heel beyond MPC_HEEL_MAX (the slack)",
);
/// MPC_QD_SAIL: sail rate weight. 3, not 0: the model is linearised at the sail applied
/// last period, and its sail forces are far from linear in the sail angle (drive and heel
/// peak near the trim, and vanish luffing or stalled). Without a price on moving the sail the
/// QP, whose sail deviation weight is small, trusted that linearisation over the whole 0-90
/// deg range: in the sweep's gusts the sail was thrown from one stop to the other from period
/// to period, the boat lost its way and went astern, and four gusty beats in 8 and 11 m/s ran
/// out of time. Any weight from 0.3 to 10 cured that; at 1 the offset-free form stopped in
/// irons five times on the steady 11 m/s beat of tests/sailing.rs, at 3 it does not
/// (docs/mpc.md).
pub const MPC_QD_SAIL: ParamDef = ParamDef::real(
    "MPC_QD_SAIL",
    3.0,
    0.0,
    1000.0,
    "",
    "MPC weight on the sail's change from one period to the next",
);
/// MPC_QD_RUD: rudder rate weight.
pub const MPC_QD_RUD: ParamDef = ParamDef::real(
    "MPC_QD_RUD",
    0.0,
    0.0,
    1000.0,
    "",
    "MPC weight on the rudder's change from one period to the next",
);
/// MPC_SLEW_SAIL: the sail servo's slew limit, as the prediction knows it.
pub const MPC_SLEW_SAIL: ParamDef = ParamDef::real(
    "MPC_SLEW_SAIL",
    0.0,
    0.0,
    1000.0,
    "deg/s",
    "Sail servo slew limit the MPC plans within; 0 = none, or SIM_SAIL_SLEW when that is set",
);
/// MPC_SLEW_RUD: the rudder servo's slew limit, as the prediction knows it.
pub const MPC_SLEW_RUD: ParamDef = ParamDef::real(
    "MPC_SLEW_RUD",
    0.0,
    0.0,
    1000.0,
    "deg/s",
    "Rudder servo slew limit the MPC plans within; 0 = none, or SIM_RUD_SLEW when that is set",
);

/// The MPC's parameters.
pub const MPC_PARAMS: &[ParamDef] = &[
    MPC_DISC,
    MPC_HEEL_MAX,
    MPC_HEEL_W,
    MPC_QD_SAIL,
    MPC_QD_RUD,
    MPC_SLEW_SAIL,
    MPC_SLEW_RUD,
    MPC_ROLL_REF,
    MPC_T,
    MPC_N,
    MPC_QY_YAW,
    MPC_QY_ROLL,
    MPC_QU_SAIL,
    MPC_QU_RUD,
    MPC_OF_QU_RUD,
    MPC_MAX_ITER,
    MPC_TIME_MAX,
    MPC_DIST_GAIN,
    MPC_YAW_I,
    MPC_YAW_IMAX,
];

/// Which of the three MPC formulations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MpcMode {
    /// Outputs yaw and roll, inputs sail and rudder.
    Collaborative,
    /// Output yaw only, input rudder only; sail at delta_s_opt.
    Separated,
    /// Collaborative with a steady-state rudder target and a disturbance estimate.
    OffsetFree,
}

/// MPC settings (MPC_* parameters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcConfig {
    /// Formulation.
    pub mode: MpcMode,
    /// Sampling period T (MPC_T), s.
    pub period_s: f64,
    /// Horizon N (MPC_N), steps.
    pub horizon: usize,
    /// Yaw error weight (MPC_QY_YAW).
    pub q_yaw: f64,
    /// Roll weight (MPC_QY_ROLL; unused by Separated).
    pub q_roll: f64,
    /// Sail deviation weight (MPC_QU_SAIL).
    pub r_sail: f64,
    /// Rudder deviation weight (MPC_QU_RUD; MPC_OF_QU_RUD in the offset-free form).
    pub r_rudder: f64,
    /// Lowest sail angle, rad.
    pub sail_min: f64,
    /// Highest sail angle, rad.
    pub sail_max: f64,
    /// Rudder limit either side, rad.
    pub rudder_max: f64,
    /// Solver limits.
    pub limits: QpLimits,
    /// Low-pass gain of the disturbance estimate per period, 0..1 (OffsetFree only).
    pub disturbance_gain: f64,
    /// Integral gain on the yaw error, 1/s: the yaw reference is shifted by this times the
    /// integrated error (OffsetFree only).
    pub yaw_integral_gain: f64,
    /// Largest reference shift the yaw integral may make, rad.
    pub yaw_integral_max: f64,
    /// Roll reference: None steers roll to 0 (the paper); Some(cap) to the heel the
    /// maximum-thrust trim would give, limited to +-cap rad. The paper's reference keeps a
    /// boat upright by easing the sail whatever the point of sail, and close-hauled in a
    /// breeze that leaves no drive at all (it stops head to wind); a capped reference limits
    /// heel instead of minimising it.
    pub roll_ref_cap: Option<f64>,
    /// Discretisation (MPC_DISC).
    pub discretisation: Discretisation,
    /// Soft heel bound (MPC_HEEL_MAX, MPC_HEEL_W; collaborative forms).
    pub heel_bound: Option<HeelBound>,
    /// Sail rate weight (MPC_QD_SAIL).
    pub qd_sail: f64,
    /// Rudder rate weight (MPC_QD_RUD).
    pub qd_rudder: f64,
    /// Sail servo slew limit, rad/s (0 = none).
    pub sail_slew: f64,
    /// Rudder servo slew limit, rad/s (0 = none).
    pub rudder_slew: f64,
}

/// A slew limit from the MPC's parameter, or else the emulator's when the store has it, rad/s.
fn slew(params: &ParamStore, ours: &ParamDef, emulator: &str) -> f64 {
    let own = params.read_deg(ours);
    if own > 0.0 {
        return own;
    }
    params
        .get(emulator)
        .map(|v| f64::from(v).to_radians())
        .filter(|v| v.is_finite() && *v > 0.0)
        .unwrap_or(0.0)
}

impl MpcConfig {
    /// The settings in `params` (the defaults are the paper's, see [`MpcConfig::paper`]).
    pub fn from_params(params: &ParamStore, mode: MpcMode) -> Self {
        MpcConfig {
            mode,
            period_s: params.read(&MPC_T),
            horizon: params.read(&MPC_N) as usize,
            q_yaw: params.read(&MPC_QY_YAW),
            q_roll: params.read(&MPC_QY_ROLL),
            r_sail: params.read(&MPC_QU_SAIL),
            r_rudder: match mode {
                MpcMode::OffsetFree => params.read(&MPC_OF_QU_RUD),
                _ => params.read(&MPC_QU_RUD),
            },
            sail_min: params.read_deg(&SAIL_ANGLE_MIN),
            sail_max: params.read_deg(&SAIL_ANGLE_MAX),
            rudder_max: params.read_deg(&super::RUD_MAX),
            limits: QpLimits {
                max_iter: params.read(&MPC_MAX_ITER) as u32,
                time_limit_s: params.read(&MPC_TIME_MAX) / 1000.0,
            },
            disturbance_gain: params.read(&MPC_DIST_GAIN),
            yaw_integral_gain: params.read(&MPC_YAW_I),
            yaw_integral_max: params.read_deg(&MPC_YAW_IMAX),
            roll_ref_cap: (params.read(&MPC_ROLL_REF) >= 0.5)
                .then(|| params.read_deg(&super::SAIL_HEEL_MAX)),
            discretisation: if params.read(&MPC_DISC) >= 0.5 {
                Discretisation::Euler
            } else {
                Discretisation::ZeroOrderHold
            },
            heel_bound: (params.read(&MPC_HEEL_MAX) > 0.0).then(|| HeelBound {
                max: params.read_deg(&MPC_HEEL_MAX),
                weight: params.read(&MPC_HEEL_W),
            }),
            qd_sail: params.read(&MPC_QD_SAIL),
            qd_rudder: params.read(&MPC_QD_RUD),
            sail_slew: slew(params, &MPC_SLEW_SAIL, "SIM_SAIL_SLEW"),
            rudder_slew: slew(params, &MPC_SLEW_RUD, "SIM_RUD_SLEW"),
        }
    }

    /// The paper's settings (section 4): T 0.5 s, N 10, Qy diag(1, 2), Qu diag(0.1, 1),
    /// sail 0..90 deg, rudder +-35 deg, no heel bound, no rate weights. The discretisation is
    /// the exact one (the paper's Euler is MPC_DISC = 1).
    pub fn paper(mode: MpcMode) -> Self {
        MpcConfig {
            mode,
            period_s: 0.5,
            horizon: 10,
            q_yaw: 1.0,
            q_roll: 2.0,
            r_sail: 0.1,
            // The offset-free form (not the paper's) weighs the rudder about the steady helm,
            // more lightly: at 1, with the exact prediction, it ended in irons close-hauled
            // in 11 m/s (tests/sailing.rs).
            r_rudder: match mode {
                MpcMode::OffsetFree => 0.3,
                _ => 1.0,
            },
            sail_min: 0.0,
            sail_max: 90f64.to_radians(),
            rudder_max: 35f64.to_radians(),
            // The time budget of MPC_TIME_MAX: about 700 times the median solve here.
            limits: QpLimits {
                time_limit_s: 0.1,
                ..QpLimits::default()
            },
            disturbance_gain: 0.3,
            yaw_integral_gain: 0.1,
            yaw_integral_max: 10f64.to_radians(),
            roll_ref_cap: None,
            discretisation: Discretisation::ZeroOrderHold,
            heel_bound: None,
            qd_sail: 0.0,
            qd_rudder: 0.0,
            sail_slew: 0.0,
            rudder_slew: 0.0,
        }
    }
}
