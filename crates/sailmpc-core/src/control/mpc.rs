//! The collaborative sail-and-rudder MPC of Liu et al. (docs/mpc.md), its yaw-only
//! "separation" baseline, and an offset-free variant.
//!
//! Each period, in four stages: **linearise** the model at the measured state and the last
//! applied input; **discretise** it (exact zero-order hold, keeping the affine drift);
//! **condense** the N-step prediction and the cost
//! `sum ||y(k+i) - y_d||^2_Qy + ||u(k+i-1) - u_d||^2_Qu + ||du||^2_Qd` (plus the soft heel
//! bound and the servo slew) into a dense QP in the inputs; **solve** it with the controller's
//! dense active-set solver (`active_set.rs`), or **fall back**: if the solver does not report `Solved`, or its answer
//! fails the checks, this period applies the sail at `delta_s_opt` and the rudder from the
//! heading PID, and is counted. The yaw reference is `psi(k) + wrap(psi_d - psi(k))`, so a
//! reference across north never turns the boat the long way.
//!
//! Offset-free (beyond the paper): the paper's cost pulls the rudder toward 0 while the boat
//! needs some rudder against its weather helm, so the two settle at a compromise with a steady
//! yaw error (6-13 deg in the paper). This variant (1) replaces the rudder reference 0 by the
//! steady-state rudder, the one at which the model's yaw acceleration vanishes at the current
//! speed, heel and sail (target calculation), and (2) estimates a constant yaw-acceleration
//! disturbance from the error of the same one-period prediction the MPC plans with, and adds
//! it to both the prediction and the target, so that a model mismatch does not bring the
//! offset back (Pannocchia and Rawlings).

use crate::model::{apparent_wind, wrap_pi, Boat, Input, State, TrueWind};

use super::active_set::ActiveSetSolver;
use super::baseline::HeadingPid;
use super::condense::{plan, Layout, Output, Targets};
use super::discretize::{discretise, DiscreteModel};
use super::linearize::jacobians;
use super::motion::{
    input_of, input_vector, motion, InputVector, HEADING, HEEL, RUDDER, SAIL, YAW_RATE,
};
use super::qp::{Qp, QpSolution, QpStatus};
use super::{Command, Controller};

use super::config::{MpcConfig, MpcMode};

/// One MPC period's outcome, for logs and tests.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcStep {
    /// The input to apply.
    pub input: Input,
    /// Solver outcome (Failed means the fallback was applied).
    pub status: QpStatus,
    /// Solver iterations (the unconstrained minimum, then one per active-set change).
    pub iterations: u32,
    /// The whole planned input sequence (sail, rudder), rad.
    pub plan: Vec<Input>,
    /// The desired input u_d used this period.
    pub desired: Input,
}

/// What one period asks for: the linearisation input and the targets of the cost.
#[derive(Debug, Clone, PartialEq)]
pub struct Period {
    /// The input the model is linearised at: the one applied last period, its sail taken no
    /// further out than the luffing angle (`effective_input`).
    pub u_lin: Input,
    /// The desired input u_d.
    pub desired: Input,
    /// The cost's targets and weights.
    pub targets: Targets,
}

/// The MPC controller with its memory (last input, solver, fallback count, estimates).
#[derive(Debug)]
pub struct Mpc {
    boat: Boat,
    config: MpcConfig,
    layout: Layout,
    solver: ActiveSetSolver,
    last_input: Option<Input>,
    fallbacks: u64,
    pid: HeadingPid,
    /// Estimated yaw-acceleration disturbance, rad/s2 (OffsetFree).
    disturbance: f64,
    /// Yaw rate the last period's prediction expected for now, rad/s.
    predicted_yaw_rate: Option<f64>,
    /// Yaw reference shift from the integrated yaw error, rad (OffsetFree).
    yaw_integral: f64,
    /// Which side the apparent wind came from last period (the sign of its angle).
    wind_side: f64,
}

/// Errors within which the offset-free estimates learn: in a fast turn what the one-period
/// prediction misses is not a steady disturbance.
const LEARNING_BAND: f64 = 0.17453292519943295; // 10 deg

impl Mpc {
    /// An MPC for `boat` with `config`, at rest.
    pub fn new(boat: Boat, config: MpcConfig) -> Self {
        let collaborative = config.mode != MpcMode::Separated;
        let layout = Layout {
            horizon: config.horizon,
            free: if collaborative {
                vec![SAIL, RUDDER]
            } else {
                vec![RUDDER]
            },
            heel: config.heel_bound.filter(|_| collaborative),
            slew_per_step: InputVector::new(config.sail_slew, config.rudder_slew) * config.period_s,
        };
        Mpc {
            boat,
            config,
            layout,
            solver: ActiveSetSolver::new(config.limits),
            last_input: None,
            fallbacks: 0,
            pid: HeadingPid::default(),
            disturbance: 0.0,
            predicted_yaw_rate: None,
            yaw_integral: 0.0,
            wind_side: 0.0,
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
        let period = self.prepare(state, wind, heading_ref);
        let model = self.linearise(&period, state, wind);
        let qp = self.condense(&period, &model);
        let solution = self.solve(&qp);
        self.finish(&period, &model, &solution, state, heading_ref)
    }

    /// Stage 0: update the offset-free estimates and set this period's targets.
    pub fn prepare(&mut self, state: &State, wind: &TrueWind, heading_ref: f64) -> Period {
        let c = self.config;
        let aw = apparent_wind(state, wind);
        let sail_opt = self
            .boat
            .optimal_sail(aw.angle)
            .clamp(c.sail_min, c.sail_max);
        let u_last = self.last_input.unwrap_or(Input {
            sail: sail_opt,
            rudder: 0.0,
        });
        let u_lin = effective_input(u_last, aw.angle, c.sail_min);
        let mut yaw_target = heading_ref;
        // A tack or gybe flips the weather helm, so what was learnt on one side is wrong on
        // the other: start again.
        let side = aw.angle.signum();
        if side != self.wind_side {
            self.wind_side = side;
            self.disturbance = 0.0;
            self.yaw_integral = 0.0;
            self.predicted_yaw_rate = None;
        }
        if c.mode == MpcMode::OffsetFree {
            let error = wrap_pi(heading_ref - state.heading);
            if error.abs() < LEARNING_BAND {
                if let Some(predicted) = self.predicted_yaw_rate {
                    let innovation = (state.yaw_rate - predicted) / c.period_s;
                    if innovation.is_finite() {
                        self.disturbance += c.disturbance_gain * innovation;
                    }
                }
                let max = c.yaw_integral_max;
                self.yaw_integral =
                    (self.yaw_integral + c.yaw_integral_gain * error * c.period_s).clamp(-max, max);
            }
            yaw_target = heading_ref + self.yaw_integral;
        }
        // The steady helm is the target only when sailing steadily near the reference: in a
        // tack, head to wind, the yaw moment hardly depends on the rudder and the "steady"
        // rudder runs to a stop, which holds the boat in irons. And it is the helm at the sail
        // the boat carries: when heel eases the sail well off delta_s_opt, the helm at
        // delta_s_opt is not the helm the boat needs.
        let steady = c.mode == MpcMode::OffsetFree
            && wrap_pi(heading_ref - state.heading).abs() < LEARNING_BAND;
        let desired = Input {
            sail: sail_opt,
            rudder: if steady {
                self.steady_rudder(state, wind, u_lin.sail)
            } else {
                0.0
            },
        };
        let mut outputs = vec![Output {
            state: HEADING,
            weight: c.q_yaw,
            reference: state.heading + wrap_pi(yaw_target - state.heading),
        }];
        // A roll weight of 0 (the default: heel is the heel bound's) needs no roll output.
        if c.mode != MpcMode::Separated && c.q_roll > 0.0 {
            let roll_ref = match c.roll_ref_cap {
                Some(cap) => static_heel(&self.boat, state, wind, desired).clamp(-cap, cap),
                None => 0.0,
            };
            outputs.push(Output {
                state: HEEL,
                weight: c.q_roll,
                reference: roll_ref,
            });
        }
        let targets = Targets {
            x0: motion(state),
            u_lin: input_vector(&u_lin),
            u_last: input_vector(&u_last),
            u_desired: input_vector(&desired),
            outputs,
            input_weight: InputVector::new(c.r_sail, c.r_rudder),
            rate_weight: InputVector::new(c.qd_sail, c.qd_rudder),
            lower: InputVector::new(c.sail_min, -c.rudder_max),
            upper: InputVector::new(c.sail_max, c.rudder_max),
        };
        Period {
            u_lin,
            desired,
            targets,
        }
    }

    /// Stages 1 and 2: linearise at the measured state and discretise over one period (the
    /// disturbance estimate enters as a constant yaw acceleration).
    pub fn linearise(&self, period: &Period, state: &State, wind: &TrueWind) -> DiscreteModel {
        let mut jac = jacobians(&self.boat, state, &period.u_lin, wind);
        if self.config.mode == MpcMode::OffsetFree {
            jac.f0[YAW_RATE] += self.disturbance;
        }
        discretise(&jac, self.config.period_s, self.config.discretisation)
    }

    /// Stage 3: the QP of this period.
    pub fn condense(&self, period: &Period, model: &DiscreteModel) -> Qp {
        let t = &period.targets;
        // Held channels sit at their desired value over the whole horizon.
        let mut held = t.u_desired - t.u_lin;
        for &ch in &self.layout.free {
            held[ch] = 0.0;
        }
        let prediction = self.layout.predict(model, &held);
        self.layout.condense(t, &prediction)
    }

    /// Stage 4: solve with the controller's solver.
    pub fn solve(&mut self, qp: &Qp) -> QpSolution {
        self.solver.solve(qp)
    }

    /// The input to apply from the solution, or the fallback's; remembers what the
    /// prediction expects for the next period.
    pub fn finish(
        &mut self,
        period: &Period,
        model: &DiscreteModel,
        solution: &QpSolution,
        state: &State,
        heading_ref: f64,
    ) -> MpcStep {
        let c = self.config;
        let desired = input_vector(&period.desired);
        let (input, plan) = match solution.status {
            QpStatus::Solved => {
                let plan: Vec<Input> = plan(&self.layout, &solution.x, &desired)
                    .iter()
                    .map(input_of)
                    .collect();
                (plan[0], plan)
            }
            QpStatus::Failed(_) => {
                self.fallbacks += 1;
                let rudder = self.pid.rudder(
                    wrap_pi(heading_ref - state.heading),
                    state.yaw_rate,
                    state.surge,
                    c.period_s,
                );
                let u = Input {
                    sail: period.desired.sail,
                    rudder: rudder.clamp(-c.rudder_max, c.rudder_max),
                };
                (u, vec![u])
            }
        };
        let input = input.clamped(&self.boat);
        // The one-period prediction under the applied input, for the disturbance estimate.
        let du = input_vector(&input) - input_vector(&period.u_lin);
        self.predicted_yaw_rate = Some(state.yaw_rate + model.predict(&du, 1)[YAW_RATE]);
        self.last_input = Some(input);
        MpcStep {
            input,
            status: solution.status.clone(),
            iterations: solution.iterations,
            plan,
            desired: period.desired,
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

/// The input as the sail's forces see it: a boom eased past the apparent wind angle (`awa`,
/// rad, either side) is luffing, and the lift/drag table holds its angle of attack at zero
/// there, so every angle beyond the luff gives the forces of the luff itself. Linearised out
/// there, the sail's column of B is zero: the QP sees no drive to gain by sheeting in, only
/// the weak pull of MPC_QU_SAIL against the rate weight, and a sail thrown out by a gust
/// stays out while the boat stops and goes astern (the sweep's gusty 11 m/s beats with 30 %
/// more sail drag than the model knows). Taken at the luff, the same forces are linearised
/// where sheeting in drives the boat, and the rate term measures the next move from where the
/// sail starts to work. Never below `sail_min`, the closest the boom can come in.
pub(crate) fn effective_input(last: Input, awa: f64, sail_min: f64) -> Input {
    Input {
        sail: last.sail.min(awa.abs().max(sail_min)),
        ..last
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::rk4_step;
    use crate::scenario::wind::GustSpec;
    use crate::scenario::WindSpec;

    /// What a gusty close-hauled run did.
    #[derive(Debug)]
    struct Beat {
        /// Periods in which the sail moved more than 30 deg from the last one.
        sail_jumps: usize,
        /// Periods spent going astern.
        astern: usize,
        /// Distance made good to windward, m.
        to_windward: f64,
    }

    /// The collaborative MPC at `config` sailing close-hauled on port tack for 120 s in the
    /// sweep's gusts of its dead-upwind 11 m/s cell (mean wind from the north, 15 % speed and
    /// 10 deg direction spread, seed 1100), the heading reference 44 deg (the polar's beat
    /// angle there) off the wind of the moment, as the sailing guidance steers a beat.
    fn gusty_beat(config: MpcConfig) -> Beat {
        let boat = Boat::fujin();
        let mut wind = WindSpec::constant(11.0, 0.0);
        wind.gusts = Some(GustSpec {
            seed: 1100,
            speed_std: 0.15 * 11.0,
            direction_std_deg: 10.0,
            time_scale_s: 8.0,
        });
        let field = wind.field();
        let mut mpc = Mpc::new(boat.clone(), config);
        let mut state = State {
            heading: 44f64.to_radians(),
            surge: 2.0,
            ..State::default()
        };
        let (mut sail_jumps, mut astern) = (0, 0);
        let mut last_sail = None;
        for k in 0..240 {
            let t = 0.5 * f64::from(k);
            let w = field.at(t);
            let step = mpc.step(
                &state,
                &w,
                crate::model::wrap_2pi(w.from + 44f64.to_radians()),
            );
            if last_sail.is_some_and(|s: f64| (step.input.sail - s).abs() > 30f64.to_radians()) {
                sail_jumps += 1;
            }
            last_sail = Some(step.input.sail);
            if state.surge < 0.0 {
                astern += 1;
            }
            for i in 0..25 {
                let w = field.at(t + 0.02 * f64::from(i));
                state = rk4_step(&boat, &state, &step.input, &w, 0.02);
            }
        }
        Beat {
            sail_jumps,
            astern,
            to_windward: state.north,
        }
    }

    #[test]
    fn in_gusts_the_sail_is_trimmed_not_thrown_from_stop_to_stop() {
        let params = crate::core_params();
        let beat = gusty_beat(MpcConfig::from_params(&params, MpcMode::Collaborative));
        // With MPC_QD_SAIL = 0 the QP trusted the linearisation at last period's sail across
        // the whole range: 43 moves of more than 30 deg, 81 periods astern, 37 m to windward.
        // With the default weight (3): 0, 0 and 147 m.
        assert!(beat.sail_jumps <= 2, "{beat:?}");
        assert_eq!(beat.astern, 0, "{beat:?}");
        assert!(beat.to_windward > 100.0, "{beat:?}");
    }

    /// Close-hauled on port tack in 11 m/s of true wind from the north.
    fn close_hauled_in_11_m_s() -> (TrueWind, State) {
        let state = State {
            heading: 44f64.to_radians(),
            heel: 0.1,
            surge: 1.5,
            ..State::default()
        };
        (TrueWind::from_degrees(11.0, 0.0), state)
    }

    #[test]
    fn a_sail_eased_past_the_luff_is_sheeted_back_in_at_once() {
        // Close-hauled on port tack in 11 m/s, the boom left at 70 deg by the last period (a
        // gust's easing) with the apparent wind 39 deg off the bow: the sail is luffing.
        let boat = Boat::fujin();
        let params = crate::core_params();
        let config = MpcConfig::from_params(&params, MpcMode::Collaborative);
        let (wind, state) = close_hauled_in_11_m_s();
        let awa = apparent_wind(&state, &wind).angle.abs();
        let eased = Input::from_degrees(70.0, 0.0);
        assert!(eased.sail > awa + 0.3, "the test needs a luffing sail");
        let mut mpc = Mpc::new(boat, config);
        mpc.last_input = Some(eased);
        let period = mpc.prepare(&state, &wind, state.heading);
        assert!(
            (period.u_lin.sail - awa).abs() < 1e-12,
            "linearised at the luff"
        );
        let step = mpc.step(&state, &wind, state.heading);
        // Linearised at 70 deg the sail's column of B was zero and the QP moved the boom only
        // to 61.5 deg, still luffing; linearised at the luff it sheets in to 34.8 deg.
        assert!(
            step.input.sail < awa,
            "sail {:.1} deg, apparent wind {:.1} deg",
            step.input.sail.to_degrees(),
            awa.to_degrees()
        );
        assert_eq!(step.status, QpStatus::Solved);
    }

    #[test]
    fn the_effective_input_caps_only_a_luffing_sail() {
        let u = Input::from_degrees(30.0, 5.0);
        assert_eq!(effective_input(u, 0.9, 0.0), u, "not luffing: unchanged");
        assert_eq!(effective_input(u, -0.4, 0.0).sail, 0.4, "either side");
        assert_eq!(effective_input(u, -0.4, 0.0).rudder, u.rudder);
        assert_eq!(
            effective_input(u, 0.05, 0.2).sail,
            0.2,
            "never below sail_min"
        );
    }

    #[test]
    fn a_slewed_sail_comes_in_from_the_servos_angle_not_the_luffs() {
        // As above, with a sail servo of 20 deg/s (10 deg a period): the rate weight counts
        // from the luff, but the servo still has to travel back from 70 deg.
        let params = crate::core_params();
        let mut config = MpcConfig::from_params(&params, MpcMode::Collaborative);
        config.sail_slew = 20f64.to_radians();
        let (wind, state) = close_hauled_in_11_m_s();
        let mut mpc = Mpc::new(Boat::fujin(), config);
        mpc.last_input = Some(Input::from_degrees(70.0, 0.0));
        let step = mpc.step(&state, &wind, state.heading);
        assert_eq!(step.status, QpStatus::Solved);
        let sail = step.input.sail.to_degrees();
        assert!(
            (sail - 60.0).abs() < 1e-6,
            "sail {sail:.3} deg: one slew step in"
        );
    }
}
