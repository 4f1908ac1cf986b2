//! The collaborative sail-and-rudder MPC of Liu et al. (MODEL.md section 4), its yaw-only
//! "separation" baseline, and an offset-free variant.
//!
//! Each period: linearise the model at the measured state and the last applied input, discretise
//! by forward Euler (`A = I + T A_J`, `B = T B_J`) keeping the affine drift `T f(x, u_lin)`,
//! predict N steps, condense the cost
//! `sum ||y(k+i) - y_d||^2_Qy + ||u(k+i-1) - u_d||^2_Qu` into a dense QP in the inputs, solve it
//! with Clarabel inside the input bounds, and apply the first input. The yaw reference is
//! `psi(k) + wrap(psi_d - psi(k))`, so a reference across north never turns the boat the long
//! way. If the solver does not report `Solved`, or its answer breaks a bound, this period falls
//! back to the sail at `delta_s_opt` and the rudder from the heading PID, and is counted.
//!
//! Offset-free (beyond the paper): the paper's cost pulls the rudder toward 0 while the boat
//! needs some rudder against its weather helm, so the two settle at a compromise with a steady
//! yaw error (6-13 deg in the paper). This variant (1) replaces the rudder reference 0 by the
//! steady-state rudder, the one at which the model's yaw acceleration vanishes at the current
//! speed, heel and sail (target calculation), and (2) estimates a constant yaw-acceleration
//! disturbance from the one-step prediction error and adds it to both the prediction and the
//! target, so that a model mismatch does not bring the offset back (Pannocchia and Rawlings).

// Matrix code indexes rows and columns by number, as the equations in the docs do.
#![allow(clippy::needless_range_loop)]

use crate::model::{apparent_wind, wrap_pi, Boat, Input, State, TrueWind, NU, NX};

use crate::params::{ParamDef, ParamStore};

use super::baseline::{HeadingPid, SAIL_ANGLE_MAX, SAIL_ANGLE_MIN};
use super::linearize::jacobians;
use super::qp::{solve_box_qp, BoxQp, QpLimits, QpStatus};
use super::{Command, Controller};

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
    2.0,
    0.0,
    1000.0,
    "",
    "MPC weight on the roll angle (collaborative forms)",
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
/// MPC_MAX_ITER: solver iteration limit.
pub const MPC_MAX_ITER: ParamDef = ParamDef::int(
    "MPC_MAX_ITER",
    50.0,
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

/// The MPC's parameters.
pub const MPC_PARAMS: &[ParamDef] = &[
    MPC_ROLL_REF,
    MPC_T,
    MPC_N,
    MPC_QY_YAW,
    MPC_QY_ROLL,
    MPC_QU_SAIL,
    MPC_QU_RUD,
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
    /// Rudder deviation weight (MPC_QU_RUD).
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
            r_rudder: params.read(&MPC_QU_RUD),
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
        }
    }

    /// The paper's settings (section 4): T 0.5 s, N 10, Qy diag(1, 2), Qu diag(0.1, 1),
    /// sail 0..90 deg, rudder +-35 deg.
    pub fn paper(mode: MpcMode) -> Self {
        MpcConfig {
            mode,
            period_s: 0.5,
            horizon: 10,
            q_yaw: 1.0,
            q_roll: 2.0,
            r_sail: 0.1,
            r_rudder: 1.0,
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
        }
    }
}

/// One MPC period's outcome, for logs and tests.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcStep {
    /// The input to apply.
    pub input: Input,
    /// Solver outcome (Failed means the fallback was applied).
    pub status: QpStatus,
    /// Interior-point iterations.
    pub iterations: u32,
    /// The whole planned input sequence (sail, rudder), rad.
    pub plan: Vec<Input>,
    /// The desired input u_d used this period.
    pub desired: Input,
}

/// The MPC controller with its memory (last input, fallback count, disturbance estimate).
#[derive(Debug, Clone)]
pub struct Mpc {
    boat: Boat,
    config: MpcConfig,
    last_input: Option<Input>,
    fallbacks: u64,
    pid: HeadingPid,
    /// Estimated yaw-acceleration disturbance, rad/s2 (OffsetFree).
    disturbance: f64,
    /// Yaw rate the last period's model predicted for now, rad/s.
    predicted_yaw_rate: Option<f64>,
    /// Yaw reference shift from the integrated yaw error, rad (OffsetFree).
    yaw_integral: f64,
}

/// Which input channels the QP decides (the others are held at their desired value).
fn free_channels(mode: MpcMode) -> &'static [usize] {
    match mode {
        MpcMode::Separated => &[1],
        MpcMode::Collaborative | MpcMode::OffsetFree => &[0, 1],
    }
}

/// Which state rows are outputs, with their weights.
fn outputs(c: &MpcConfig) -> Vec<(usize, f64)> {
    match c.mode {
        MpcMode::Separated => vec![(2, c.q_yaw)],
        MpcMode::Collaborative | MpcMode::OffsetFree => vec![(2, c.q_yaw), (3, c.q_roll)],
    }
}

impl Mpc {
    /// An MPC for `boat` with `config`, at rest.
    pub fn new(boat: Boat, config: MpcConfig) -> Self {
        Mpc {
            boat,
            config,
            last_input: None,
            fallbacks: 0,
            pid: HeadingPid::default(),
            disturbance: 0.0,
            predicted_yaw_rate: None,
            yaw_integral: 0.0,
        }
    }

    /// The settings.
    pub fn config(&self) -> &MpcConfig {
        &self.config
    }

    /// The current yaw-acceleration disturbance estimate, rad/s2.
    pub fn disturbance(&self) -> f64 {
        self.disturbance
    }

    /// One control period: plan, solve, and return the first input (or the fallback's).
    pub fn step(&mut self, state: &State, wind: &TrueWind, heading_ref: f64) -> MpcStep {
        let c = self.config;
        let t = c.period_s;
        let n = c.horizon;
        let aw = apparent_wind(state, wind);
        let sail_opt = self
            .boat
            .optimal_sail(aw.angle)
            .clamp(c.sail_min, c.sail_max);
        let u_lin = self.last_input.unwrap_or(Input {
            sail: sail_opt,
            rudder: 0.0,
        });

        let mut yaw_target = heading_ref;
        if c.mode == MpcMode::OffsetFree {
            let error = wrap_pi(heading_ref - state.heading);
            // Both estimates learn only near the reference: in a fast turn the one-step Euler
            // prediction is poor, and what it misses there is not a steady disturbance.
            if let (Some(predicted), true) =
                (self.predicted_yaw_rate, error.abs() < 10f64.to_radians())
            {
                let innovation = (state.yaw_rate - predicted) / t;
                if innovation.is_finite() {
                    self.disturbance += c.disturbance_gain * innovation;
                }
            }
            if error.abs() < 10f64.to_radians() {
                let max = c.yaw_integral_max;
                self.yaw_integral =
                    (self.yaw_integral + c.yaw_integral_gain * error * t).clamp(-max, max);
            }
            yaw_target = heading_ref + self.yaw_integral;
        }

        let jac = jacobians(&self.boat, state, &u_lin, wind);
        let mut a = [[0.0; NX]; NX];
        let mut b = [[0.0; NU]; NX];
        let mut drift = [0.0; NX];
        for i in 0..NX {
            for j in 0..NX {
                a[i][j] = t * jac.a[i][j] + if i == j { 1.0 } else { 0.0 };
            }
            for j in 0..NU {
                b[i][j] = t * jac.b[i][j];
            }
            drift[i] = t * jac.f0[i];
        }
        if c.mode == MpcMode::OffsetFree {
            drift[6] += t * self.disturbance;
        }

        let rudder_ref = match c.mode {
            MpcMode::OffsetFree => self.steady_rudder(state, wind, sail_opt),
            _ => 0.0,
        };
        let desired = Input {
            sail: sail_opt,
            rudder: rudder_ref,
        };
        let desired_arr = [desired.sail, desired.rudder];
        let lin_arr = [u_lin.sail, u_lin.rudder];
        let roll_ref = match c.roll_ref_cap {
            Some(cap) => static_heel(&self.boat, state, wind, desired).clamp(-cap, cap),
            None => 0.0,
        };
        let free = free_channels(c.mode);
        let outs = outputs(&c);
        let refs: Vec<f64> = outs
            .iter()
            .map(|&(row, _)| {
                if row == 2 {
                    state.heading + wrap_pi(yaw_target - state.heading)
                } else {
                    roll_ref
                }
            })
            .collect();
        let x0 = state.to_array();

        // Held channels sit at their desired value over the whole horizon.
        let mut held = [0.0; NU];
        for ch in 0..NU {
            if !free.contains(&ch) {
                held[ch] = desired_arr[ch] - lin_arr[ch];
            }
        }
        // Free response (free channels at u_lin) and the impulse responses A^k B.
        let mut dx = [0.0; NX];
        let mut free_resp = Vec::with_capacity(n);
        let mut powers: Vec<[[f64; NU]; NX]> = Vec::with_capacity(n);
        let mut m = b;
        for _ in 0..n {
            let mut next = drift;
            for i in 0..NX {
                for j in 0..NX {
                    next[i] += a[i][j] * dx[j];
                }
                for ch in 0..NU {
                    next[i] += b[i][ch] * held[ch];
                }
            }
            dx = next;
            free_resp.push(dx);
            powers.push(m);
            let mut am = [[0.0; NU]; NX];
            for i in 0..NX {
                for ch in 0..NU {
                    am[i][ch] = (0..NX).map(|k| a[i][k] * m[k][ch]).sum();
                }
            }
            m = am;
        }

        // Y - Y_ref = G (U - U_lin) + e, with rows (step i, output o) and columns (step j, channel).
        let nf = free.len();
        let (rows, cols) = (n * outs.len(), n * nf);
        let mut g = vec![0.0; rows * cols];
        let mut e = vec![0.0; rows];
        let mut w = vec![0.0; rows];
        for i in 0..n {
            for (o, &(row, weight)) in outs.iter().enumerate() {
                let r = i * outs.len() + o;
                e[r] = x0[row] + free_resp[i][row] - refs[o];
                w[r] = weight;
                for j in 0..=i {
                    for (fi, &ch) in free.iter().enumerate() {
                        g[r * cols + j * nf + fi] = powers[i - j][row][ch];
                    }
                }
            }
        }
        let r_weight = |ch: usize| if ch == 0 { c.r_sail } else { c.r_rudder };
        let mut h = vec![0.0; cols * cols];
        let mut f = vec![0.0; cols];
        for p in 0..cols {
            for q in p..cols {
                let v: f64 = (0..rows)
                    .map(|r| g[r * cols + p] * w[r] * g[r * cols + q])
                    .sum();
                h[p * cols + q] = 2.0 * v;
                h[q * cols + p] = 2.0 * v;
            }
            let ch = free[p % nf];
            h[p * cols + p] += 2.0 * r_weight(ch);
            // e is the error at U = U_lin, so the linear term is in U - U_lin; shift it to U.
            let ge: f64 = (0..rows).map(|r| g[r * cols + p] * w[r] * e[r]).sum();
            f[p] = 2.0 * ge - 2.0 * r_weight(ch) * desired_arr[ch];
        }
        for p in 0..cols {
            let shift: f64 = (0..cols)
                .map(|q| h[p * cols + q] * lin_arr[free[q % nf]])
                .sum();
            f[p] -= shift - 2.0 * r_weight(free[p % nf]) * lin_arr[free[p % nf]];
        }
        let lo: Vec<f64> = (0..cols)
            .map(|p| {
                if free[p % nf] == 0 {
                    c.sail_min
                } else {
                    -c.rudder_max
                }
            })
            .collect();
        let hi: Vec<f64> = (0..cols)
            .map(|p| {
                if free[p % nf] == 0 {
                    c.sail_max
                } else {
                    c.rudder_max
                }
            })
            .collect();
        let qp = BoxQp {
            n: cols,
            h,
            f,
            lo,
            hi,
        };
        let sol = solve_box_qp(&qp, c.limits);

        let (input, plan) = match sol.status {
            QpStatus::Solved => {
                let plan: Vec<Input> = (0..n)
                    .map(|j| {
                        let mut u = desired_arr;
                        for (fi, &ch) in free.iter().enumerate() {
                            u[ch] = sol.x[j * nf + fi];
                        }
                        Input {
                            sail: u[0],
                            rudder: u[1],
                        }
                    })
                    .collect();
                (plan[0], plan)
            }
            QpStatus::Failed(_) => {
                self.fallbacks += 1;
                let rudder = self.pid.rudder(
                    wrap_pi(heading_ref - state.heading),
                    state.yaw_rate,
                    state.surge,
                    t,
                );
                let u = Input {
                    sail: sail_opt,
                    rudder: rudder.clamp(-c.rudder_max, c.rudder_max),
                };
                (u, vec![u])
            }
        };
        let input = input.clamped(&self.boat);
        // One-step prediction of the yaw rate under the applied input, for the disturbance.
        let du = [input.sail - u_lin.sail, input.rudder - u_lin.rudder];
        let r_next = x0[6] + drift[6] + (0..NU).map(|ch| b[6][ch] * du[ch]).sum::<f64>();
        self.predicted_yaw_rate = Some(r_next);
        self.last_input = Some(input);
        MpcStep {
            input,
            status: sol.status,
            iterations: sol.iterations,
            plan,
            desired,
        }
    }

    /// The rudder at which the yaw acceleration (plus the disturbance) vanishes with the boat
    /// at its current speed and heel, not turning, sail at `sail`; clamped to the rudder range.
    fn steady_rudder(&self, state: &State, wind: &TrueWind, sail: f64) -> f64 {
        let still = State {
            yaw_rate: 0.0,
            roll_rate: 0.0,
            ..*state
        };
        let max = self.config.rudder_max;
        let accel = |rudder: f64| {
            crate::model::derivatives(&self.boat, &still, &Input { sail, rudder }, wind).yaw_rate
                + self.disturbance
        };
        // Newton on a function that is monotone in the rudder over its working range.
        let mut rudder = self
            .last_input
            .map(|u| u.rudder)
            .unwrap_or(0.0)
            .clamp(-max, max);
        for _ in 0..4 {
            let h = 1e-4;
            let slope = (accel(rudder + h) - accel(rudder - h)) / (2.0 * h);
            if !(slope.is_finite() && slope.abs() > 1e-9) {
                break;
            }
            rudder = (rudder - accel(rudder) / slope).clamp(-max, max);
        }
        if rudder.is_finite() {
            rudder
        } else {
            0.0
        }
    }
}

/// The heel at which the roll moment balances for the boat as it is now (speed, heading,
/// drift) with `input` and no roll rate: Newton on the model's own roll moment.
fn static_heel(boat: &Boat, state: &State, wind: &TrueWind, input: Input) -> f64 {
    let moment = |heel: f64| {
        let s = State {
            heel,
            roll_rate: 0.0,
            ..*state
        };
        crate::model::forces(boat, &s, &input, wind).total().k
    };
    let mut heel = state.heel;
    for _ in 0..8 {
        let (k, h) = (moment(heel), 1e-4);
        let slope = (moment(heel + h) - moment(heel - h)) / (2.0 * h);
        if !slope.is_finite() || slope.abs() < 1e-9 {
            break;
        }
        let next = (heel - k / slope).clamp(-1.2, 1.2);
        let done = (next - heel).abs() < 1e-6;
        heel = next;
        if done {
            break;
        }
    }
    if heel.is_finite() {
        heel
    } else {
        0.0
    }
}

impl Controller for Mpc {
    fn command(&mut self, _t: f64, state: &State, wind: &TrueWind, heading_ref: f64) -> Command {
        let step = self.step(state, wind, heading_ref);
        Command {
            input: step.input,
            fallback: step.status != QpStatus::Solved,
        }
    }

    fn fallback_count(&self) -> u64 {
        self.fallbacks
    }
}
