//! The MPC's quadratic program, `min 1/2 x'Hx + f'x  s.t.  lo <= x <= hi`, solved by Clarabel
//! (an interior-point conic solver). The condensed MPC has only box constraints on its inputs;
//! they are passed as two nonnegative cones, `[I; -I] x + s = [hi; -lo]`, s >= 0.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};

/// A dense box-constrained QP.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxQp {
    /// Number of variables.
    pub n: usize,
    /// Hessian H (symmetric positive semidefinite), row-major n x n.
    pub h: Vec<f64>,
    /// Linear term f.
    pub f: Vec<f64>,
    /// Lower bounds.
    pub lo: Vec<f64>,
    /// Upper bounds.
    pub hi: Vec<f64>,
}

/// How a solve ended.
#[derive(Debug, Clone, PartialEq)]
pub enum QpStatus {
    /// Clarabel reported `Solved` and the answer respects every bound.
    Solved,
    /// Anything else, with Clarabel's status or the violated bound.
    Failed(String),
}

/// A QP answer with the numbers that say how good it is.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    /// The minimiser (meaningful only when Solved).
    pub x: Vec<f64>,
    /// Bound multipliers: `z[..n]` for the upper bounds, `z[n..]` for the lower ones.
    pub z: Vec<f64>,
    /// Outcome.
    pub status: QpStatus,
    /// Interior-point iterations used.
    pub iterations: u32,
}

/// Solver limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpLimits {
    /// Largest number of interior-point iterations.
    pub max_iter: u32,
    /// Wall-clock limit inside Clarabel, s (infinite = none).
    pub time_limit_s: f64,
}

impl Default for QpLimits {
    fn default() -> Self {
        QpLimits {
            max_iter: 50,
            time_limit_s: f64::INFINITY,
        }
    }
}

/// Slack allowed on the bounds when checking the answer (interior points sit just inside).
const BOUND_TOLERANCE: f64 = 1e-6;

/// Solves the QP with Clarabel.
pub fn solve_box_qp(qp: &BoxQp, limits: QpLimits) -> QpSolution {
    let n = qp.n;
    let failed = |why: String| QpSolution {
        x: vec![0.0; n],
        z: vec![0.0; 2 * n],
        status: QpStatus::Failed(why),
        iterations: 0,
    };
    if qp
        .h
        .iter()
        .chain(&qp.f)
        .chain(&qp.lo)
        .chain(&qp.hi)
        .any(|v| !v.is_finite())
    {
        return failed("non-finite problem data".into());
    }
    // Upper triangle of H, column by column (Clarabel's convention).
    let (mut colptr, mut rowval, mut nzval) = (Vec::with_capacity(n + 1), Vec::new(), Vec::new());
    colptr.push(0);
    for j in 0..n {
        for i in 0..=j {
            let v = qp.h[i * n + j];
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(n, n, colptr, rowval, nzval);
    // [I; -I]: column j has +1 at row j and -1 at row n + j.
    let a = CscMatrix::new(
        2 * n,
        n,
        (0..=n).map(|j| 2 * j).collect(),
        (0..n).flat_map(|j| [j, n + j]).collect(),
        (0..n).flat_map(|_| [1.0, -1.0]).collect(),
    );
    let b: Vec<f64> = qp
        .hi
        .iter()
        .copied()
        .chain(qp.lo.iter().map(|l| -l))
        .collect();
    let settings = DefaultSettings {
        verbose: false,
        max_iter: limits.max_iter,
        time_limit: limits.time_limit_s,
        ..DefaultSettings::default()
    };
    let mut solver =
        match DefaultSolver::new(&p, &qp.f, &a, &b, &[NonnegativeConeT(2 * n)], settings) {
            Ok(s) => s,
            Err(e) => return failed(format!("setup: {e}")),
        };
    solver.solve();
    let sol = &solver.solution;
    let mut out = QpSolution {
        x: sol.x.clone(),
        z: sol.z.clone(),
        status: QpStatus::Solved,
        iterations: sol.iterations,
    };
    if sol.status != SolverStatus::Solved {
        out.status = QpStatus::Failed(format!("{:?}", sol.status));
    } else if let Some(i) = (0..n).find(|&i| {
        !(out.x[i].is_finite()
            && out.x[i] >= qp.lo[i] - BOUND_TOLERANCE
            && out.x[i] <= qp.hi[i] + BOUND_TOLERANCE)
    }) {
        out.status = QpStatus::Failed(format!(
            "x[{i}] = {} outside [{}, {}]",
            out.x[i], qp.lo[i], qp.hi[i]
        ));
    }
    out
}

impl BoxQp {
    /// The largest KKT residual of a candidate answer: stationarity `Hx + f + z_hi - z_lo`,
    /// bound violation, multiplier sign and complementarity, each in the infinity norm.
    pub fn kkt_residual(&self, x: &[f64], z: &[f64]) -> f64 {
        let n = self.n;
        let mut worst: f64 = 0.0;
        for i in 0..n {
            let hx: f64 = (0..n).map(|j| self.h[i * n + j] * x[j]).sum();
            let (z_hi, z_lo) = (z[i], z[n + i]);
            worst = worst.max((hx + self.f[i] + z_hi - z_lo).abs());
            worst = worst.max((x[i] - self.hi[i]).max(self.lo[i] - x[i]).max(0.0));
            worst = worst.max((-z_hi).max(-z_lo).max(0.0));
            worst = worst
                .max((z_hi * (self.hi[i] - x[i])).abs())
                .max((z_lo * (x[i] - self.lo[i])).abs());
        }
        worst
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A random positive definite QP whose unconstrained minimum lies partly outside the box.
    fn random_qp(rng: &mut ChaCha8Rng, n: usize) -> BoxQp {
        let m: Vec<f64> = (0..n * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let mut h = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                h[i * n + j] = (0..n).map(|k| m[k * n + i] * m[k * n + j]).sum::<f64>()
                    + if i == j { 0.1 } else { 0.0 };
            }
        }
        BoxQp {
            n,
            h,
            f: (0..n).map(|_| rng.gen_range(-5.0..5.0)).collect(),
            lo: (0..n).map(|_| rng.gen_range(-1.0..0.0)).collect(),
            hi: (0..n).map(|_| rng.gen_range(0.0..1.0)).collect(),
        }
    }

    #[test]
    fn random_instances_solve_within_bounds_with_small_kkt_residual() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut active = 0;
        for _ in 0..200 {
            let qp = random_qp(&mut rng, 20);
            let sol = solve_box_qp(&qp, QpLimits::default());
            assert_eq!(sol.status, QpStatus::Solved);
            for i in 0..qp.n {
                assert!(sol.x[i] >= qp.lo[i] - 1e-6 && sol.x[i] <= qp.hi[i] + 1e-6);
                if sol.x[i] > qp.hi[i] - 1e-4 || sol.x[i] < qp.lo[i] + 1e-4 {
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
    fn unconstrained_minimum_inside_the_box_is_found_exactly() {
        let qp = BoxQp {
            n: 2,
            h: vec![2.0, 0.0, 0.0, 4.0],
            f: vec![-1.0, 2.0],
            lo: vec![-5.0; 2],
            hi: vec![5.0; 2],
        };
        let sol = solve_box_qp(&qp, QpLimits::default());
        assert!(
            (sol.x[0] - 0.5).abs() < 1e-6 && (sol.x[1] + 0.5).abs() < 1e-6,
            "{:?}",
            sol.x
        );
    }

    #[test]
    fn failures_are_reported_not_hidden() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let qp = random_qp(&mut rng, 20);
        let sol = solve_box_qp(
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
        bad.f[3] = f64::NAN;
        assert!(matches!(
            solve_box_qp(&bad, QpLimits::default()).status,
            QpStatus::Failed(_)
        ));
    }
}
