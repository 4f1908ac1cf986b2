//! A dense active-set solver for the MPC's QP, `min 1/2 x'Px + q'x  s.t.  Ax <= b` with P
//! positive definite: Goldfarb and Idnani's dual method ("A numerically stable dual method for
//! solving strictly convex quadratic programs", Math. Prog. 27, 1983), on nalgebra.
//!
//! Why not Clarabel, and why not a crate: the MPC's QP has 10 to 30 variables and 40 to 60
//! rows. An interior-point method pays about ten factorisations of the whole KKT system for
//! it whatever is active (over 200 us a step here, bench `mpc_*/solve`); the dual method starts
//! at the unconstrained minimum, which is the answer whenever the heel bound and the input box
//! are not reached, and otherwise adds the few active rows one by one, with an exact answer
//! (KKT residual at rounding level) instead of one to a tolerance. The one pure-Rust crate of
//! this method, `quadprog`, is GPL-2.0, which this MIT-or-Apache project cannot take;
//! `quadprogpp` is a single 0.1 release binding a C++ library; OSQP (ADMM) answers only to its
//! tolerance. Clarabel stays as the reference the tests compare with (`qp::solve_qp`).
//!
//! The method keeps `J = L^-T Q` (with `P = L L'` and `Q` orthogonal) and an upper-triangular
//! `R` such that `J' N = [R; 0]` for the normals `N` of the active rows: the primal step is then
//! `J2 J2' n` and the dual step `R^-1 J1' n`, and adding or dropping a row is a few Givens
//! rotations, never a new factorisation.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};

use super::qp::{Qp, QpLimits, QpSolution, QpStatus};

/// A row counts as violated when its slack is below this, relative to the size of its data
/// (well inside the answer check's tolerance, well above rounding).
const VIOLATION: f64 = 1e-10;
/// A new row's normal is taken as dependent on the active ones when its component outside
/// their span is this small relative to the whole (then only the dual step can be taken).
const DEPENDENT: f64 = 1e-12;

/// The dense dual active-set solver, with the limits it runs under.
#[derive(Debug, Clone)]
pub struct ActiveSetSolver {
    limits: QpLimits,
}

/// The factors and the active set while solving.
struct Work {
    /// `L^-T Q`.
    j: DMatrix<f64>,
    /// `R` in its top-left `active.len()` square.
    r: DMatrix<f64>,
    /// Active rows, in the order of R's columns.
    active: Vec<usize>,
    /// Their multipliers.
    u: Vec<f64>,
}

impl ActiveSetSolver {
    /// A solver that gives up after `limits.max_iter` iterations (the unconstrained minimum,
    /// then one per active-set change) or after
    /// `limits.time_limit_s` of wall-clock time.
    pub fn new(limits: QpLimits) -> Self {
        ActiveSetSolver { limits }
    }

    /// Solves `qp`; an answer counts (Solved) only if it passes the same feasibility and KKT
    /// checks as Clarabel's.
    pub fn solve(&self, qp: &Qp) -> QpSolution {
        let (n, m) = (qp.q.len(), qp.b.len());
        let failed = |why: String, iterations: u32| QpSolution {
            x: DVector::zeros(n),
            z: DVector::zeros(m),
            status: QpStatus::Failed(why),
            iterations,
        };
        if qp.p.shape() != (n, n) || qp.a.shape() != (m, n) {
            return failed("inconsistent problem sizes".into(), 0);
        }
        if !qp.is_finite() {
            return failed("non-finite problem data".into(), 0);
        }
        if self.limits.max_iter < 1 {
            return failed("MaxIterations".into(), 0);
        }
        let Some(chol) = qp.p.clone().cholesky() else {
            return failed("Hessian not positive definite".into(), 0);
        };
        // The unconstrained minimum; J only once a row is violated (often none is).
        let mut x = -chol.solve(&qp.q);
        let mut work: Option<Work> = None;
        let start = Instant::now();
        // The unconstrained minimum is the first iteration (one Newton step, as an interior
        // point method's); each change of the active set is one more.
        let mut iterations = 1u32;
        let scale = 1.0 + qp.b.amax();
        loop {
            // The most violated row; none means x is optimal.
            let slack = &qp.b - &qp.a * &x;
            let (p, worst) = slack.argmin();
            if m == 0 || worst >= -VIOLATION * scale {
                break;
            }
            let w = work.get_or_insert_with(|| Work::new(chol.l_dirty()));
            if w.active.contains(&p) {
                return failed(format!("active row {p} violated by {}", -worst), iterations);
            }
            // Its normal in the form n'x >= -b.
            let normal = -qp.a.row(p).transpose();
            let mut u_new = 0.0;
            loop {
                iterations += 1;
                if iterations > self.limits.max_iter {
                    return failed("MaxIterations".into(), iterations);
                }
                if start.elapsed().as_secs_f64() > self.limits.time_limit_s {
                    return failed("MaxTime".into(), iterations);
                }
                let q = w.active.len();
                let d = w.j.tr_mul(&normal);
                let outside = d.rows(q, n - q);
                let primal = w.j.columns(q, n - q) * outside;
                let mut dual = d.rows(0, q).into_owned();
                if !w
                    .r
                    .view((0, 0), (q, q))
                    .solve_upper_triangular_mut(&mut dual)
                {
                    return failed("singular active-set factor".into(), iterations);
                }
                // Longest dual step before an active multiplier reaches zero, and the step
                // that makes row p hold.
                let (partial, drop) = dual
                    .iter()
                    .zip(&w.u)
                    .enumerate()
                    .filter(|(_, (r, _))| **r > 0.0)
                    .map(|(k, (r, u))| (u / r, k))
                    .fold((f64::INFINITY, None), |best, (t, k)| {
                        if t < best.0 {
                            (t, Some(k))
                        } else {
                            best
                        }
                    });
                let full = if outside.norm() <= DEPENDENT * d.norm() {
                    f64::INFINITY
                } else {
                    -(qp.b[p] + normal.dot(&x)) / primal.dot(&normal)
                };
                let step = partial.min(full);
                if !step.is_finite() {
                    return failed("PrimalInfeasible".into(), iterations);
                }
                if full.is_finite() {
                    x += &primal * step;
                }
                for (u, r) in w.u.iter_mut().zip(dual.iter()) {
                    *u -= step * r;
                }
                u_new += step;
                if full <= partial {
                    w.add(p, u_new, d);
                    break;
                }
                match drop {
                    Some(k) => w.drop(k),
                    None => unreachable!("a finite partial step has a row to drop"),
                }
            }
        }
        let mut z = DVector::zeros(m);
        if let Some(w) = &work {
            for (&row, &u) in w.active.iter().zip(&w.u) {
                z[row] = u;
            }
        }
        let mut out = QpSolution {
            x,
            z,
            status: QpStatus::Solved,
            iterations,
        };
        if let Some(why) = qp.check(&out.x, &out.z) {
            out.status = QpStatus::Failed(why);
        }
        out
    }
}

/// The rotation `[c s; -s c]` that takes `(a, b)` to `(h, 0)`, and h. (No `hypot`: its care
/// against overflow is for numbers far from these, and it cost a tenth of a solve.)
fn givens(a: f64, b: f64) -> (f64, f64, f64) {
    let h = (a * a + b * b).sqrt();
    (a / h, b / h, h)
}

/// Applies the rotation to each pair `(x, y)`: `(c x + s y, c y - s x)`.
fn rotate<'a>(
    xs: impl Iterator<Item = &'a mut f64>,
    ys: impl Iterator<Item = &'a mut f64>,
    c: f64,
    s: f64,
) {
    xs.zip(ys)
        .for_each(|(x, y)| (*x, *y) = (c * *x + s * *y, c * *y - s * *x));
}

/// Replaces columns `i`, `k` of `m` by `c m_i + s m_k`, `c m_k - s m_i`.
fn rotate_columns(m: &mut DMatrix<f64>, i: usize, k: usize, c: f64, s: f64) {
    let (mut mi, mut mk) = m.columns_range_pair_mut(i, k);
    rotate(mi.iter_mut(), mk.iter_mut(), c, s);
}

impl Work {
    /// The start with no active row: `J = L^-T` (so `J J' = P^-1`) from the Cholesky factor
    /// `l` (its lower triangle).
    fn new(l: &DMatrix<f64>) -> Self {
        let n = l.nrows();
        // Column k of L^-1 is zero above row k: solve only the trailing block (half the work
        // of a solve against the identity).
        let mut inverse = DMatrix::identity(n, n);
        for k in 0..n {
            let block = l.view((k, k), (n - k, n - k));
            let mut column = inverse.view_mut((k, k), (n - k, 1));
            // The diagonal of a Cholesky factor is positive, so the solve cannot fail.
            block.solve_lower_triangular_mut(&mut column);
        }
        Work {
            j: inverse.transpose(),
            r: DMatrix::zeros(n, n),
            active: Vec::with_capacity(n),
            u: Vec::with_capacity(n),
        }
    }

    /// Makes row `p` active with multiplier `u`; `d = J' n_p`.
    fn add(&mut self, p: usize, u: f64, mut d: DVector<f64>) {
        let (n, q) = (d.len(), self.active.len());
        // Rotate d's components beyond q into d[q], and J with it, so J' N stays triangular.
        for i in (q + 1..n).rev() {
            if d[i] != 0.0 {
                let (c, s, h) = givens(d[i - 1], d[i]);
                (d[i - 1], d[i]) = (h, 0.0);
                rotate_columns(&mut self.j, i - 1, i, c, s);
            }
        }
        self.r
            .view_mut((0, q), (q + 1, 1))
            .copy_from(&d.rows(0, q + 1));
        self.active.push(p);
        self.u.push(u);
    }

    /// Drops the `k`-th active row: R loses a column and is made triangular again.
    fn drop(&mut self, k: usize) {
        let q = self.active.len();
        self.active.remove(k);
        self.u.remove(k);
        // Move column k to the end (the others shift left) and clear it.
        for c in k..q - 1 {
            self.r.swap_columns(c, c + 1);
        }
        self.r.column_mut(q - 1).fill(0.0);
        // Column c now reaches row c + 1: rotate rows c, c + 1 (and J's columns) to clear it.
        for c in k..q - 1 {
            let (a, b) = (self.r[(c, c)], self.r[(c + 1, c)]);
            if b == 0.0 {
                continue;
            }
            let (cos, sin, h) = givens(a, b);
            (self.r[(c, c)], self.r[(c + 1, c)]) = (h, 0.0);
            let (mut top, mut bottom) = self.r.rows_range_pair_mut(c, c + 1);
            rotate(
                top.columns_range_mut(c + 1..q - 1).iter_mut(),
                bottom.columns_range_mut(c + 1..q - 1).iter_mut(),
                cos,
                sin,
            );
            rotate_columns(&mut self.j, c, c + 1, cos, sin);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::qp::solve_qp;
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A random strictly convex QP with `m` general rows and a box, feasible by construction
    /// (the rows hold at a random point) and with its unconstrained minimum mostly outside.
    fn random_qp(rng: &mut ChaCha8Rng, n: usize, m: usize) -> Qp {
        let f = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
        let p = f.tr_mul(&f) + DMatrix::identity(n, n) * 0.2;
        let q = DVector::from_fn(n, |_, _| rng.gen_range(-5.0..5.0));
        let lo = DVector::from_fn(n, |_, _| rng.gen_range(-1.0..-0.2));
        let hi = DVector::from_fn(n, |_, _| rng.gen_range(0.2..1.0));
        let boxed = Qp::boxed(p, q, &lo, &hi);
        let g = DMatrix::from_fn(m, n, |_, _| rng.gen_range(-1.0..1.0));
        let inside = DVector::from_fn(n, |_, _| rng.gen_range(-0.1..0.1));
        let gb = &g * inside + DVector::from_fn(m, |_, _| rng.gen_range(0.0..0.5));
        let mut a = DMatrix::zeros(2 * n + m, n);
        a.view_mut((0, 0), (2 * n, n)).copy_from(&boxed.a);
        a.view_mut((2 * n, 0), (m, n)).copy_from(&g);
        let mut b = DVector::zeros(2 * n + m);
        b.rows_mut(0, 2 * n).copy_from(&boxed.b);
        b.rows_mut(2 * n, m).copy_from(&gb);
        Qp {
            p: boxed.p,
            q: boxed.q,
            a,
            b,
        }
    }

    #[test]
    fn random_instances_match_clarabel() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let solver = ActiveSetSolver::new(QpLimits {
            max_iter: 500,
            ..QpLimits::default()
        });
        let mut active = 0;
        for _ in 0..200 {
            let qp = random_qp(&mut rng, 25, 20);
            let (ours, reference) = (solver.solve(&qp), solve_qp(&qp, QpLimits::default()));
            assert_eq!(ours.status, QpStatus::Solved);
            assert_eq!(reference.status, QpStatus::Solved);
            // Clarabel stops at its tolerances (KKT residual about 1e-8), so the answers agree
            // to what that allows (1e-4 rad here), and ours is never the costlier.
            let gap = (&ours.x - &reference.x).amax();
            assert!(gap < 1e-4, "answers differ by {gap}");
            let cost = |x: &DVector<f64>| 0.5 * x.dot(&(&qp.p * x)) + qp.q.dot(x);
            assert!(cost(&ours.x) <= cost(&reference.x) + 1e-9);
            let r = qp.kkt_residual(&ours.x, &ours.z);
            assert!(r < 1e-9, "KKT residual {r}");
            active += ours.z.iter().filter(|z| **z > 0.0).count();
        }
        assert!(active > 400, "few active rows ({active}): a weak test");
    }

    #[test]
    fn the_unconstrained_minimum_is_found_in_one_iteration() {
        // Minimum at (1, -1, 1), inside x0 + x1 + x2 <= 5 and the rows -x_i <= 2.
        let qp = Qp {
            p: DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 2.0, 3.0])),
            q: DVector::from_vec(vec![-1.0, 2.0, -3.0]),
            a: DMatrix::from_row_slice(
                4,
                3,
                &[
                    1.0, 1.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0,
                ],
            ),
            b: DVector::from_vec(vec![5.0, 2.0, 2.0, 2.0]),
        };
        let sol = ActiveSetSolver::new(QpLimits::default()).solve(&qp);
        assert_eq!((sol.status, sol.iterations), (QpStatus::Solved, 1));
        assert!((sol.x - DVector::from_vec(vec![1.0, -1.0, 1.0])).amax() < 1e-12);
    }

    #[test]
    fn failures_are_reported_not_hidden() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let qp = random_qp(&mut rng, 20, 10);
        let one = ActiveSetSolver::new(QpLimits {
            max_iter: 1,
            ..QpLimits::default()
        });
        assert_eq!(
            one.solve(&qp).status,
            QpStatus::Failed("MaxIterations".into())
        );
        let solver = ActiveSetSolver::new(QpLimits::default());
        // No iteration at all fails even a problem whose unconstrained minimum is the answer.
        let none = ActiveSetSolver::new(QpLimits {
            max_iter: 0,
            ..QpLimits::default()
        });
        let free = Qp {
            b: DVector::from_element(qp.b.len(), 1e6),
            ..qp.clone()
        };
        assert_eq!(
            none.solve(&free).status,
            QpStatus::Failed("MaxIterations".into())
        );
        assert_eq!(solver.solve(&free).status, QpStatus::Solved);
        let mut bad = qp.clone();
        bad.b[2] = f64::NAN;
        assert!(matches!(solver.solve(&bad).status, QpStatus::Failed(_)));
        // x <= -1 and x >= 1 at once.
        let infeasible = Qp {
            p: DMatrix::identity(1, 1),
            q: DVector::zeros(1),
            a: DMatrix::from_column_slice(2, 1, &[1.0, -1.0]),
            b: DVector::from_vec(vec![-1.0, -1.0]),
        };
        assert_eq!(
            solver.solve(&infeasible).status,
            QpStatus::Failed("PrimalInfeasible".into())
        );
        // A semidefinite Hessian is outside the method.
        let flat = Qp {
            p: DMatrix::zeros(1, 1),
            ..infeasible
        };
        assert!(
            matches!(solver.solve(&flat).status, QpStatus::Failed(ref s) if s.contains("definite"))
        );
    }
}

#[cfg(test)]
mod mpc_tests {
    use super::super::qp::solve_qp;
    use super::*;
    use crate::control::{Mpc, MpcConfig, MpcMode};
    use crate::model::{rk4_step, Boat, State, TrueWind, DEFAULT_STEP_S};

    #[test]
    fn the_mpcs_qps_along_a_closed_loop_have_clarabels_answers() {
        // 8 m/s on the beam, then a 60 deg turn: the heel bound and the rudder stops engage.
        let (boat, wind) = (Boat::fujin(), TrueWind::from_degrees(8.0, 0.0));
        let params = crate::core_params();
        let (mut compared, mut active) = (0, 0);
        for mode in [
            MpcMode::Collaborative,
            MpcMode::Separated,
            MpcMode::OffsetFree,
        ] {
            let mut mpc = Mpc::new(boat.clone(), MpcConfig::from_params(&params, mode));
            let mut state = State {
                heading: 90f64.to_radians(),
                surge: 3.0,
                ..State::default()
            };
            for k in 0..120 {
                let heading_ref = if k < 60 { 90f64 } else { 150f64 }.to_radians();
                let period = mpc.prepare(&state, &wind, heading_ref);
                let model = mpc.linearise(&period, &state, &wind);
                let qp = mpc.condense(&period, &model);
                let ours = mpc.solve(&qp);
                let reference = solve_qp(&qp, QpLimits::default());
                assert_eq!(ours.status, QpStatus::Solved, "{mode:?} period {k}");
                if reference.status == QpStatus::Solved {
                    // Clarabel stops at its tolerances (KKT residual 1e-8 to 1e-7 on these), up
                    // to 3e-4 rad from the exact answer; ours is exact and never the costlier.
                    let gap = (&ours.x - &reference.x).amax();
                    assert!(gap < 1e-3, "{mode:?} period {k}: answers differ by {gap}");
                    let cost = |x: &DVector<f64>| 0.5 * x.dot(&(&qp.p * x)) + qp.q.dot(x);
                    assert!(cost(&ours.x) <= cost(&reference.x) + 1e-9);
                    assert!(qp.kkt_residual(&ours.x, &ours.z) < 1e-9);
                    compared += 1;
                }
                active += ours.z.iter().filter(|z| **z > 0.0).count();
                let input = mpc
                    .finish(&period, &model, &ours, &state, heading_ref)
                    .input;
                state = (0..25).fold(state, |s, _| {
                    rk4_step(&boat, &s, &input, &wind, DEFAULT_STEP_S)
                });
            }
        }
        println!("{compared} QPs compared, {active} active rows");
        assert!(compared > 300, "only {compared} QPs compared");
        assert!(active > 100, "only {active} active rows: a weak test");
    }
}
