//! The MPC's quadratic program, `min 1/2 x'Px + q'x  s.t.  Ax <= b`, solved by Clarabel (an
//! interior-point conic solver) as `Ax + s = b, s >= 0`.
//!
//! The MPC solves with the dense active-set method of `active_set.rs`; Clarabel here is the
//! reference its tests compare with, and the home of the answer checks both use.
//!
//! A controller solves one QP of the same shape every period, so [`QpSolver`] builds Clarabel
//! once, on a fixed sparsity pattern (the upper triangle of P, the structurally nonzero entries
//! of A), and afterwards only overwrites the numbers (Clarabel's data-updating API; presolve and
//! zero-dropping are off so the pattern stays the one given). An answer counts only when
//! Clarabel reports `Solved`, every inequality holds and the KKT residual is small; anything
//! else is a failure the MPC falls back from.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use nalgebra::{DMatrix, DVector};

/// A dense QP `min 1/2 x'Px + q'x  s.t.  Ax <= b`.
#[derive(Debug, Clone, PartialEq)]
pub struct Qp {
    /// Hessian (symmetric positive semidefinite).
    pub p: DMatrix<f64>,
    /// Linear term.
    pub q: DVector<f64>,
    /// Inequality rows.
    pub a: DMatrix<f64>,
    /// Their right-hand sides.
    pub b: DVector<f64>,
}

/// Which entries of P and A may ever be nonzero (nonzero entries of the masks).
#[derive(Debug, Clone, PartialEq)]
pub struct QpPattern {
    /// Mask of P (its upper triangle is used).
    pub p: DMatrix<f64>,
    /// Mask of A.
    pub a: DMatrix<f64>,
}

/// How a solve ended.
#[derive(Debug, Clone, PartialEq)]
pub enum QpStatus {
    /// Clarabel reported `Solved` and the answer passes the feasibility and KKT checks.
    Solved,
    /// Anything else, with Clarabel's status or the failed check.
    Failed(String),
}

/// A QP answer with the numbers that say how good it is.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    /// The minimiser (meaningful only when Solved).
    pub x: DVector<f64>,
    /// Inequality multipliers (z >= 0).
    pub z: DVector<f64>,
    /// Outcome.
    pub status: QpStatus,
    /// Interior-point iterations used.
    pub iterations: u32,
}

/// Solver limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpLimits {
    /// Largest number of iterations (Clarabel's interior-point iterations; the active-set
    /// solver's unconstrained minimum and each change of its active set).
    pub max_iter: u32,
    /// Wall-clock limit inside Clarabel, s (infinite = none).
    pub time_limit_s: f64,
}

impl Default for QpLimits {
    fn default() -> Self {
        QpLimits {
            // MPC_MAX_ITER's default (see there why 100).
            max_iter: 100,
            time_limit_s: f64::INFINITY,
        }
    }
}

/// Slack allowed on the inequalities when checking the answer (interior points sit just
/// inside, and Clarabel's feasibility tolerance is relative).
const FEASIBILITY_TOLERANCE: f64 = 1e-6;
/// Largest KKT residual accepted, relative to the size of the data.
const KKT_TOLERANCE: f64 = 1e-5;

/// A Clarabel solver kept across periods.
pub struct QpSolver {
    solver: DefaultSolver<f64>,
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
}

impl std::fmt::Debug for QpSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QpSolver")
            .field("variables", &self.p.n)
            .field("inequalities", &self.a.m)
            .finish()
    }
}

/// The settings for a small, dense, well-scaled problem (radians, weights near 1), solved to
/// Clarabel's default tolerances. Equilibration would be computed once for the first period's
/// data and reapplied to every later one, and buys nothing at this scale; iterative
/// refinement of each KKT solve costs a third of the solve time (bench `mpc_*/solve`) and
/// the answers still pass the KKT check below.
fn settings(limits: QpLimits) -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        max_iter: limits.max_iter,
        time_limit: limits.time_limit_s,
        // Data updates need the problem as given: no presolve, no dropped structural zeros.
        presolve_enable: false,
        input_sparse_dropzeros: false,
        equilibrate_enable: false,
        iterative_refinement_enable: false,
        ..DefaultSettings::default()
    }
}

/// The CSC pattern of a mask (its upper triangle for a Hessian).
fn csc_pattern(mask: &DMatrix<f64>, upper: bool) -> CscMatrix<f64> {
    let rows: Vec<Vec<f64>> = mask
        .row_iter()
        .map(|r| {
            r.iter()
                .map(|&v| if v != 0.0 { 1.0 } else { 0.0 })
                .collect()
        })
        .collect();
    let m = CscMatrix::from(rows.iter());
    if upper {
        m.to_triu()
    } else {
        m
    }
}

/// The values of `dense` at the entries of `pattern`, in CSC order.
fn gather(pattern: &CscMatrix<f64>, dense: &DMatrix<f64>) -> Vec<f64> {
    (0..pattern.n)
        .flat_map(|j| {
            pattern.rowval[pattern.colptr[j]..pattern.colptr[j + 1]]
                .iter()
                .map(move |&i| dense[(i, j)])
        })
        .collect()
}

fn with_values(pattern: &CscMatrix<f64>, dense: &DMatrix<f64>) -> CscMatrix<f64> {
    CscMatrix {
        nzval: gather(pattern, dense),
        ..pattern.clone()
    }
}

fn failed(n: usize, m: usize, why: String) -> QpSolution {
    QpSolution {
        x: DVector::zeros(n),
        z: DVector::zeros(m),
        status: QpStatus::Failed(why),
        iterations: 0,
    }
}

impl QpSolver {
    /// A solver for QPs with `pattern`, set up with the data of `first`.
    pub fn new(pattern: &QpPattern, first: &Qp, limits: QpLimits) -> Result<Self, String> {
        if !first.is_finite() {
            return Err("non-finite problem data".into());
        }
        let p = csc_pattern(&pattern.p, true);
        let a = csc_pattern(&pattern.a, false);
        let solver = DefaultSolver::new(
            &with_values(&p, &first.p),
            first.q.as_slice(),
            &with_values(&a, &first.a),
            first.b.as_slice(),
            &[NonnegativeConeT(a.m)],
            settings(limits),
        )
        .map_err(|e| format!("setup: {e}"))?;
        Ok(QpSolver { solver, p, a })
    }

    /// Solves `qp`, which must have the pattern this solver was built with.
    pub fn solve(&mut self, qp: &Qp) -> QpSolution {
        let (n, m) = (qp.q.len(), qp.b.len());
        if n != self.p.n || m != self.a.m {
            return failed(n, m, "problem size changed".into());
        }
        if !qp.is_finite() {
            return failed(n, m, "non-finite problem data".into());
        }
        let update = self
            .solver
            .update_P(&gather(&self.p, &qp.p))
            .and_then(|_| self.solver.update_q(&qp.q.as_slice().to_vec()))
            .and_then(|_| self.solver.update_A(&gather(&self.a, &qp.a)))
            .and_then(|_| self.solver.update_b(&qp.b.as_slice().to_vec()));
        if let Err(e) = update {
            return failed(n, m, format!("data update: {e}"));
        }
        self.solver.solve();
        let sol = &self.solver.solution;
        let mut out = QpSolution {
            x: DVector::from_column_slice(&sol.x),
            z: DVector::from_column_slice(&sol.z),
            status: QpStatus::Solved,
            iterations: sol.iterations,
        };
        if sol.status != SolverStatus::Solved {
            out.status = QpStatus::Failed(format!("{:?}", sol.status));
        } else if let Some(why) = qp.check(&out.x, &out.z) {
            out.status = QpStatus::Failed(why);
        }
        out
    }
}

/// Solves one QP with a solver built for it alone.
pub fn solve_qp(qp: &Qp, limits: QpLimits) -> QpSolution {
    let pattern = QpPattern {
        p: qp.p.map(|v| if v != 0.0 { 1.0 } else { 0.0 }),
        a: qp.a.map(|v| if v != 0.0 { 1.0 } else { 0.0 }),
    };
    match QpSolver::new(&pattern, qp, limits) {
        Ok(mut s) => s.solve(qp),
        Err(why) => failed(qp.q.len(), qp.b.len(), why),
    }
}

impl Qp {
    /// The largest KKT residual of a candidate answer, in the infinity norm: stationarity
    /// `Px + q + A'z`, inequality violation, multiplier sign and complementarity.
    pub fn kkt_residual(&self, x: &DVector<f64>, z: &DVector<f64>) -> f64 {
        let stationarity = (&self.p * x + &self.q + self.a.tr_mul(z)).amax();
        let slack = &self.b - &self.a * x;
        let violation = slack.map(|s| (-s).max(0.0)).amax();
        let sign = z.map(|v| (-v).max(0.0)).amax();
        let complementarity = slack.component_mul(z).amax();
        stationarity.max(violation).max(sign).max(complementarity)
    }

    /// True when every number of the problem is finite.
    pub fn is_finite(&self) -> bool {
        // Slice by slice: a chained iterator over the four took a seventh of a dense solve.
        [
            self.p.as_slice(),
            self.q.as_slice(),
            self.a.as_slice(),
            self.b.as_slice(),
        ]
        .iter()
        .all(|s| s.iter().all(|v| v.is_finite()))
    }

    /// Why `x`, `z` is not an acceptable answer, or None when it is.
    pub(super) fn check(&self, x: &DVector<f64>, z: &DVector<f64>) -> Option<String> {
        if !x.iter().all(|v| v.is_finite()) {
            return Some("non-finite answer".into());
        }
        let slack = &self.b - &self.a * x;
        if let Some((row, s)) = slack
            .iter()
            .enumerate()
            .find(|(_, s)| **s < -FEASIBILITY_TOLERANCE)
        {
            return Some(format!("inequality {row} broken by {}", -s));
        }
        let scale = 1.0 + self.q.amax().max(self.b.amax());
        let residual = self.kkt_residual(x, z);
        (residual > KKT_TOLERANCE * scale).then(|| format!("KKT residual {residual}"))
    }

    /// A box-constrained QP, `lo <= x <= hi`, as inequality rows `[I; -I] x <= [hi; -lo]`.
    pub fn boxed(p: DMatrix<f64>, q: DVector<f64>, lo: &DVector<f64>, hi: &DVector<f64>) -> Self {
        let n = q.len();
        let mut a = DMatrix::zeros(2 * n, n);
        a.view_mut((0, 0), (n, n)).fill_with_identity();
        a.view_mut((n, 0), (n, n)).fill_with_identity();
        a.view_mut((n, 0), (n, n)).neg_mut();
        let mut b = DVector::zeros(2 * n);
        b.rows_mut(0, n).copy_from(hi);
        b.rows_mut(n, n).copy_from(&(-lo));
        Qp { p, q, a, b }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A random positive definite box QP whose unconstrained minimum lies partly outside.
    fn random_qp(rng: &mut ChaCha8Rng, n: usize) -> (Qp, DVector<f64>, DVector<f64>) {
        let m = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
        let p = m.tr_mul(&m) + DMatrix::identity(n, n) * 0.1;
        let q = DVector::from_fn(n, |_, _| rng.gen_range(-5.0..5.0));
        let lo = DVector::from_fn(n, |_, _| rng.gen_range(-1.0..0.0));
        let hi = DVector::from_fn(n, |_, _| rng.gen_range(0.0..1.0));
        (Qp::boxed(p, q, &lo, &hi), lo, hi)
    }

    #[test]
    fn random_instances_solve_within_bounds_with_small_kkt_residual() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut active = 0;
        for _ in 0..200 {
            let (qp, lo, hi) = random_qp(&mut rng, 20);
            let sol = solve_qp(&qp, QpLimits::default());
            assert_eq!(sol.status, QpStatus::Solved);
            for ((x, l), h) in sol.x.iter().zip(lo.iter()).zip(hi.iter()) {
                assert!(*x >= l - 1e-6 && *x <= h + 1e-6);
                if *x > h - 1e-4 || *x < l + 1e-4 {
                    active += 1;
                }
            }
            let r = qp.kkt_residual(&sol.x, &sol.z);
            assert!(r < 1e-5, "KKT residual {r}");
        }
        assert!(
            active > 200,
            "the test should exercise active bounds ({active})"
        );
    }

    #[test]
    fn a_solver_built_once_solves_new_data_as_a_fresh_one_does() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let n = 12;
        let pattern = QpPattern {
            p: DMatrix::from_element(n, n, 1.0),
            a: Qp::boxed(
                DMatrix::zeros(n, n),
                DVector::zeros(n),
                &DVector::zeros(n),
                &DVector::zeros(n),
            )
            .a,
        };
        let (first, _, _) = random_qp(&mut rng, n);
        let mut solver = QpSolver::new(&pattern, &first, QpLimits::default()).expect("setup");
        for _ in 0..20 {
            let (qp, _, _) = random_qp(&mut rng, n);
            let (kept, fresh) = (solver.solve(&qp), solve_qp(&qp, QpLimits::default()));
            assert_eq!(kept.status, QpStatus::Solved);
            assert!((kept.x - fresh.x).amax() < 1e-6);
        }
    }

    #[test]
    fn unconstrained_minimum_inside_the_box_is_found_exactly() {
        let qp = Qp::boxed(
            DMatrix::from_diagonal(&DVector::from_vec(vec![2.0, 4.0])),
            DVector::from_vec(vec![-1.0, 2.0]),
            &DVector::from_element(2, -5.0),
            &DVector::from_element(2, 5.0),
        );
        let sol = solve_qp(&qp, QpLimits::default());
        assert!(
            (sol.x[0] - 0.5).abs() < 1e-6 && (sol.x[1] + 0.5).abs() < 1e-6,
            "{}",
            sol.x
        );
    }

    #[test]
    fn failures_are_reported_not_hidden() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let (qp, _, _) = random_qp(&mut rng, 20);
        let sol = solve_qp(
            &qp,
            QpLimits {
                max_iter: 1,
                ..QpLimits::default()
            },
        );
        assert!(
            matches!(sol.status, QpStatus::Failed(ref s) if s.contains("MaxIterations")),
            "{:?}",
            sol.status
        );
        let mut bad = qp.clone();
        bad.q[3] = f64::NAN;
        assert!(matches!(
            solve_qp(&bad, QpLimits::default()).status,
            QpStatus::Failed(_)
        ));
        // A wrong answer is caught by the checks.
        assert!(qp.check(&DVector::from_element(20, 10.0), &sol.z).is_some());
    }
}
