//! Condensing: the N-step prediction of the discrete model written as a function of the
//! stacked free inputs, `X = X_free + Gamma (U - U_lin)`, and the MPC's cost and constraints
//! turned into one dense QP in `z = [U; s]` (the inputs, then one heel slack per step when the
//! heel bound is on).
//!
//! Cost: `sum_i ||y_i - y_ref||^2_Qy + ||u_i - u_d||^2_Qu + ||u_i - u_(i-1)||^2_Qd + w s_i^2`,
//! with `u_(-1)` the input applied last period. Constraints: the input box; the servo slew,
//! `|u_i - u_(i-1)| <= rate T`, on the channels that have one; and the soft heel bound
//! `|phi_i| <= phi_max + s_i`. The slack needs no row `s_i >= 0`: with the penalty `w s_i^2`
//! a negative slack only tightens the bound and costs more, so the optimum never has one (and
//! each row saved is one less in every KKT factorisation). The structure (sizes, which entries
//! can be nonzero) depends only on the settings, so the solver can be built once for it.

use nalgebra::{DMatrix, DVector, Dyn, Matrix, Storage};

use super::discretize::DiscreteModel;
use super::motion::{InputVector, Motion, HEEL, NS};
use super::qp::{Qp, QpPattern};

/// A weighted output: a state index, its weight and its reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// Which state (`motion::HEADING`, `motion::HEEL`).
    pub state: usize,
    /// Weight in the cost.
    pub weight: f64,
    /// Reference over the horizon.
    pub reference: f64,
}

/// The soft heel bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeelBound {
    /// |heel| allowed without penalty, rad.
    pub max: f64,
    /// Quadratic weight on the excess (the slack), 1/rad^2.
    pub weight: f64,
}

/// The shape of the MPC's problem: fixed for a controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Horizon N, steps.
    pub horizon: usize,
    /// The input channels the QP decides (the others are held at their desired value).
    pub free: Vec<usize>,
    /// The soft heel bound, if any.
    pub heel: Option<HeelBound>,
    /// Largest input change per period on each channel, rad (0 = none).
    pub slew_per_step: InputVector,
}

/// One period's numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct Targets {
    /// The measured state.
    pub x0: Motion,
    /// The input the model is linearised at: the one applied last period, a luffing sail taken
    /// at its luff (`mpc::effective_input`); the rate term's u(k-1).
    pub u_lin: InputVector,
    /// The input applied last period as the servos hold it: the slew limit's u(k-1) (a
    /// servo eased past the luff must still travel back from where it is).
    pub u_last: InputVector,
    /// The desired input (u_d), which held channels sit at.
    pub u_desired: InputVector,
    /// Weighted outputs.
    pub outputs: Vec<Output>,
    /// Input deviation weights (Qu).
    pub input_weight: InputVector,
    /// Input-rate weights (Qd).
    pub rate_weight: InputVector,
    /// Input bounds.
    pub lower: InputVector,
    /// Input bounds.
    pub upper: InputVector,
}

/// The stacked prediction: `X = x0 + free + gamma (U - U_lin)`, rows step by step.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Deviation from x0 with the free channels at u_lin, (N NS).
    pub free: DVector<f64>,
    /// Response to the free inputs, (N NS) x (N nf).
    pub gamma: DMatrix<f64>,
}

impl Layout {
    fn inputs(&self) -> usize {
        self.horizon * self.free.len()
    }

    fn slacks(&self) -> usize {
        if self.heel.is_some() {
            self.horizon
        } else {
            0
        }
    }

    /// The free channels with a slew limit.
    fn slewed(&self) -> Vec<(usize, usize)> {
        self.free
            .iter()
            .enumerate()
            .filter(|(_, &ch)| self.slew_per_step[ch] > 0.0)
            .map(|(fi, &ch)| (fi, ch))
            .collect()
    }

    /// Which entries of the QP's matrices can be nonzero.
    pub fn pattern(&self) -> QpPattern {
        let (nu, ns) = (self.inputs(), self.slacks());
        let mut p = DMatrix::zeros(nu + ns, nu + ns);
        p.view_mut((0, 0), (nu, nu)).fill(1.0);
        p.view_mut((nu, nu), (ns, ns)).fill_with_identity();
        // The heel of step i depends on the inputs of steps 0..=i.
        let nf = self.free.len();
        let roll = DMatrix::from_fn(self.horizon, nu, |i, j| f64::from(u8::from(j / nf <= i)));
        let a = self.constraint_matrix(&roll);
        QpPattern { p, a }
    }

    /// The difference operator `(D U)_i = u_i - u_(i-1)` on the stacked free inputs.
    fn difference(&self) -> DMatrix<f64> {
        let (n, nf) = (self.inputs(), self.free.len());
        DMatrix::from_fn(n, n, |r, c| {
            if r == c {
                1.0
            } else if r == c + nf {
                -1.0
            } else {
                0.0
            }
        })
    }

    /// The inequality rows: box, slew, heel; `roll` is the heel rows of gamma.
    fn constraint_matrix<S: Storage<f64, Dyn, Dyn>>(
        &self,
        roll: &Matrix<f64, Dyn, Dyn, S>,
    ) -> DMatrix<f64> {
        let (nu, ns, nf) = (self.inputs(), self.slacks(), self.free.len());
        let slewed = self.slewed();
        let rows = 2 * nu + 2 * self.horizon * slewed.len() + 2 * ns;
        let mut a = DMatrix::zeros(rows, nu + ns);
        a.view_mut((0, 0), (nu, nu)).fill_diagonal(1.0);
        a.view_mut((nu, 0), (nu, nu)).fill_diagonal(-1.0);
        let mut row = 2 * nu;
        if !slewed.is_empty() {
            let d = self.difference();
            for &(fi, _) in &slewed {
                for i in 0..self.horizon {
                    let dr = d.row(i * nf + fi);
                    a.view_mut((row, 0), (1, nu)).copy_from(&dr);
                    a.view_mut((row + 1, 0), (1, nu)).copy_from(&-dr);
                    row += 2;
                }
            }
        }
        if ns > 0 {
            a.view_mut((row, 0), (ns, nu)).copy_from(roll);
            a.view_mut((row + ns, 0), (ns, nu)).copy_from(roll);
            a.view_mut((row + ns, 0), (ns, nu)).neg_mut();
            a.view_mut((row, nu), (ns, ns)).fill_diagonal(-1.0);
            a.view_mut((row + ns, nu), (ns, ns)).fill_diagonal(-1.0);
        }
        a
    }

    /// The stacked prediction over the horizon, with the held channels at `held` (deviation
    /// from u_lin; zero on the free channels).
    pub fn predict(&self, model: &DiscreteModel, held: &InputVector) -> Prediction {
        let (n, nf) = (self.horizon, self.free.len());
        let mut free = DVector::zeros(n * NS);
        // The impulse responses A^k B_free, k = 0..N-1, one under the other.
        let mut impulses = DMatrix::zeros(n * NS, nf);
        let mut response = model.b.select_columns(self.free.iter());
        let mut dx = Motion::zeros();
        for i in 0..n {
            dx = model.a * dx + model.b * held + model.drift;
            free.fixed_rows_mut::<NS>(i * NS).copy_from(&dx);
            impulses
                .view_mut((i * NS, 0), (NS, nf))
                .copy_from(&response);
            response = model.a * response;
        }
        // x_(i+1) depends on u_j, j <= i, through A^(i-j) B: each block column is the first
        // one moved down.
        let mut gamma = DMatrix::zeros(n * NS, n * nf);
        for j in 0..n {
            let rows = (n - j) * NS;
            gamma
                .view_mut((j * NS, j * nf), (rows, nf))
                .copy_from(&impulses.rows(0, rows));
        }
        Prediction { free, gamma }
    }

    /// The QP of one period.
    pub fn condense(&self, t: &Targets, pred: &Prediction) -> Qp {
        let (n, nf, nu, ns) = (self.horizon, self.free.len(), self.inputs(), self.slacks());
        let stack = |v: &InputVector| DVector::from_fn(nu, |r, _| v[self.free[r % nf]]);
        let (u_lin, u_d) = (stack(&t.u_lin), stack(&t.u_desired));
        // The rows of one state over the horizon, as views (no copies). The prediction at
        // U = 0 is formed whole: nalgebra 0.34's product of a row-strided view with a vector
        // writes out of bounds (valgrind), so no such product is taken.
        let gamma_of = |state: usize| pred.gamma.rows_with_step(state, n, NS - 1);
        let at_zero = &pred.free - &pred.gamma * &u_lin;
        let at_zero_of = |state: usize| at_zero.rows_with_step(state, n, NS - 1);

        // Outputs: y - y_ref = G U + e0 (at U = 0).
        let mut h = DMatrix::zeros(nu, nu);
        let mut f = DVector::zeros(nu);
        for out in &t.outputs {
            let g = gamma_of(out.state);
            let e0 = at_zero_of(out.state).add_scalar(t.x0[out.state] - out.reference);
            h.gemm_tr(2.0 * out.weight, &g, &g, 1.0);
            f.gemv_tr(2.0 * out.weight, &g, &e0, 1.0);
        }
        // Input deviation and input rate.
        let r = stack(&t.input_weight);
        h.set_diagonal(&(h.diagonal() + &r * 2.0));
        f -= r.component_mul(&u_d) * 2.0;
        // The rate term sum_i qd (u_i - u_(i-1))^2, u_(-1) = u_lin (the last input as the sail's
        // forces see it): written out
        // as the band it is (each u_i meets only its neighbours in time, nf entries away)
        // rather than as D' Qd D with the dense difference operator D, which cost the default
        // step (MPC_QD_SAIL = 1) as much as the rest of condensing.
        let qd = stack(&t.rate_weight);
        if qd.amax() > 0.0 {
            for r in 0..nu {
                let next = r + nf;
                let later = if next < nu { qd[next] } else { 0.0 };
                h[(r, r)] += 2.0 * (qd[r] + later);
                if next < nu {
                    h[(r, next)] -= 2.0 * later;
                    h[(next, r)] -= 2.0 * later;
                }
            }
            for r in 0..nf {
                f[r] -= 2.0 * qd[r] * u_lin[r];
            }
        }

        let mut p = DMatrix::zeros(nu + ns, nu + ns);
        p.view_mut((0, 0), (nu, nu)).copy_from(&h);
        let mut q = DVector::zeros(nu + ns);
        q.rows_mut(0, nu).copy_from(&f);

        // Constraints.
        let roll = gamma_of(HEEL);
        let a = self.constraint_matrix(&roll.rows(0, if ns > 0 { n } else { 0 }));
        let mut b = DVector::zeros(a.nrows());
        b.rows_mut(0, nu).copy_from(&stack(&t.upper));
        b.rows_mut(nu, nu).copy_from(&-stack(&t.lower));
        let mut row = 2 * nu;
        for (_, ch) in self.slewed() {
            for i in 0..n {
                let step = self.slew_per_step[ch];
                let last = if i == 0 { t.u_last[ch] } else { 0.0 };
                b[row] = step + last;
                b[row + 1] = step - last;
                row += 2;
            }
        }
        if let Some(bound) = self.heel {
            p.view_mut((nu, nu), (ns, ns))
                .fill_diagonal(2.0 * bound.weight);
            let roll0 = at_zero_of(HEEL).add_scalar(t.x0[HEEL]);
            b.rows_mut(row, ns).copy_from(&roll0.map(|r| bound.max - r));
            b.rows_mut(row + ns, ns)
                .copy_from(&roll0.map(|r| bound.max + r));
        }
        Qp { p, q, a, b }
    }
}

/// The inputs of the plan in `z`: step by step, held channels at `desired`.
pub fn plan(layout: &Layout, z: &DVector<f64>, desired: &InputVector) -> Vec<InputVector> {
    let nf = layout.free.len();
    (0..layout.horizon)
        .map(|i| {
            let mut u = *desired;
            for (fi, &ch) in layout.free.iter().enumerate() {
                u[ch] = z[i * nf + fi];
            }
            u
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::discretize::{discretise, Discretisation};
    use super::super::linearize::jacobians;
    use super::super::motion::{input_vector, motion, HEADING, RUDDER, SAIL};
    use super::*;
    use crate::model::{Boat, Input, State, TrueWind};

    fn setup(heel: Option<HeelBound>, slew: InputVector) -> (Layout, Targets, Prediction) {
        let boat = Boat::fujin();
        let wind = TrueWind::from_degrees(8.0, 180.0);
        let state = State {
            heading: 1.6,
            heel: 0.2,
            surge: 3.5,
            ..State::default()
        };
        let u = Input::from_degrees(30.0, 2.0);
        let model = discretise(
            &jacobians(&boat, &state, &u, &wind),
            0.5,
            Discretisation::ZeroOrderHold,
        );
        let layout = Layout {
            horizon: 10,
            free: vec![SAIL, RUDDER],
            heel,
            slew_per_step: slew,
        };
        let targets = Targets {
            x0: motion(&state),
            u_lin: input_vector(&u),
            u_last: input_vector(&u),
            u_desired: input_vector(&u),
            outputs: vec![Output {
                state: HEADING,
                weight: 1.0,
                reference: 1.57,
            }],
            input_weight: InputVector::new(0.1, 1.0),
            rate_weight: InputVector::new(0.0, 0.0),
            lower: InputVector::new(0.0, -0.6),
            upper: InputVector::new(1.57, 0.6),
        };
        let pred = layout.predict(&model, &InputVector::zeros());
        (layout, targets, pred)
    }

    #[test]
    fn the_cost_of_the_qp_is_the_cost_of_the_predicted_trajectory() {
        let (layout, mut t, pred) = setup(None, InputVector::zeros());
        t.rate_weight = InputVector::new(0.3, 0.5);
        let qp = layout.condense(&t, &pred);
        // The cost summed term by term along the predicted trajectory, and the QP's objective.
        let direct = |u: &DVector<f64>| {
            let x = &pred.free + &pred.gamma * (u - DVector::from_fn(20, |r, _| t.u_lin[r % 2]));
            let mut last = t.u_lin;
            (0..10)
                .map(|i| {
                    let yaw = t.x0[HEADING] + x[i * NS + HEADING] - 1.57;
                    let ui = InputVector::new(u[2 * i], u[2 * i + 1]);
                    let off = ui - t.u_desired;
                    let step = ui - last;
                    last = ui;
                    yaw * yaw
                        + off.component_mul(&off).dot(&t.input_weight)
                        + step.component_mul(&step).dot(&t.rate_weight)
                })
                .sum::<f64>()
        };
        let quadratic = |u: &DVector<f64>| 0.5 * u.dot(&(&qp.p * u)) + qp.q.dot(u);
        // They differ by a constant: compare differences between two input sequences.
        let u = DVector::from_fn(20, |r, _| 0.1 + 0.01 * r as f64);
        let u2 = u.map(|v| v * 0.5);
        let (a, b) = (direct(&u) - direct(&u2), quadratic(&u) - quadratic(&u2));
        assert!((a - b).abs() < 1e-9 * a.abs().max(1.0), "{a} vs {b}");
    }

    #[test]
    fn the_heel_rows_bound_the_predicted_heel_and_the_slew_rows_the_steps() {
        let bound = HeelBound {
            max: 0.1,
            weight: 100.0,
        };
        let (layout, t, pred) = setup(Some(bound), InputVector::new(0.05, 0.0));
        let qp = layout.condense(&t, &pred);
        let pattern = layout.pattern();
        // The numbers live inside the pattern.
        assert!(qp
            .a
            .zip_map(&pattern.a, |v, m| v != 0.0 && m == 0.0)
            .iter()
            .all(|b| !b));
        assert!(qp
            .p
            .zip_map(&pattern.p, |v, m| v != 0.0 && m == 0.0)
            .iter()
            .all(|b| !b));
        // An input sequence and its slacks: A z <= b exactly when the heel is within the
        // bound plus slack and every sail step is within the slew.
        let u = DVector::from_fn(20, |r, _| t.u_lin[r % 2] + 0.01 * (r / 2) as f64);
        let x = &pred.free + &pred.gamma * (&u - DVector::from_fn(20, |r, _| t.u_lin[r % 2]));
        let heel: Vec<f64> = (0..10).map(|i| t.x0[HEEL] + x[i * NS + HEEL]).collect();
        let mut z = DVector::zeros(30);
        z.rows_mut(0, 20).copy_from(&u);
        for (i, h) in heel.iter().enumerate() {
            z[20 + i] = (h.abs() - bound.max).max(0.0) + 1e-9;
        }
        let slack = &qp.b - &qp.a * &z;
        assert!(slack.min() >= -1e-9, "{}", slack.min());
        z[25] -= 2e-3;
        let slack = &qp.b - &qp.a * &z;
        assert!(
            (heel[5].abs() > bound.max) == (slack.min() < 0.0),
            "heel {} slack {}",
            heel[5],
            slack.min()
        );
        // The slew rows (after the 40 box rows): steps of 0.01 rad pass, one of 0.07 does not.
        let slew_rows = |z: &DVector<f64>| (&qp.b - &qp.a * z).rows(40, 20).min();
        assert!(slew_rows(&z) >= 0.0);
        z[2] += 0.06;
        assert!(slew_rows(&z) < 0.0);
    }
}
