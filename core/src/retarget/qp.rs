//! A small dense convex QP solver for the retargeter's per-iteration step: a primal–dual
//! interior-point method (Mehrotra predictor–corrector) on
//!
//! `min ½ xᵀP x + qᵀx   s.t.   row_lo ≤ A x ≤ row_hi,   lb ≤ x ≤ ub`
//!
//! (infinite bounds allowed, `P` symmetric positive semidefinite). Each iteration forms the
//! `n × n` normal matrix `P + Σ_k (z_k / s_k) c_k c_kᵀ` and factors it once (dense Cholesky);
//! the predictor and the corrector share the factorisation. Box bounds only touch its
//! diagonal, so on the SQP's 37 variables with ~50 rows an iteration is a few tens of
//! microseconds and there is no per-call symbolic analysis as in a general sparse solver.
//! The solver reports failure (never a wrong answer) when it does not converge; the
//! retargeter then falls back to clarabel. Rows with `row_lo == row_hi` are handled as two
//! inequalities, which costs accuracy (their multipliers cancel); the retargeter has none.

use nalgebra::{DMatrix, DVector};

/// A convex QP in the form of the module docs.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseQp {
    /// `n × n`, symmetric positive semidefinite.
    pub p: DMatrix<f64>,
    pub q: DVector<f64>,
    /// `m × n` constraint rows.
    pub a: DMatrix<f64>,
    pub row_lo: Vec<f64>,
    pub row_hi: Vec<f64>,
    pub lb: Vec<f64>,
    pub ub: Vec<f64>,
}

/// Why the dense solver gave no solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QpError {
    #[error("QP dimensions disagree: {0}")]
    Dimensions(String),
    #[error("QP data is not finite (NaN in P, q or A, or a NaN bound)")]
    NotFinite,
    #[error("QP bound {index} has lower {lo} > upper {hi}")]
    Inconsistent { index: usize, lo: f64, hi: f64 },
    #[error("the QP's normal matrix is not positive definite")]
    Singular,
    #[error("the QP's constraints cannot all hold")]
    Infeasible,
    #[error("the QP did not converge in {0} iterations")]
    NotConverged(usize),
}

/// Solver tolerances.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpSettings {
    /// Relative tolerance on the primal and dual residuals and the duality gap.
    pub tolerance: f64,
    pub max_iterations: usize,
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-9,
            max_iterations: 60,
        }
    }
}

/// A solution with its multipliers (KKT: `P x + q + Aᵀ y + w = 0`).
#[derive(Clone, Debug, PartialEq)]
pub struct QpSolution {
    pub x: DVector<f64>,
    /// Per row: > 0 where the upper side is active, < 0 where the lower side is.
    pub row_dual: DVector<f64>,
    /// Per variable, likewise for its box bounds.
    pub bound_dual: DVector<f64>,
    pub iterations: usize,
}

/// One finite side of a bound: `sign · c·x ≤ rhs`, `c` a row of A or a unit vector.
#[derive(Clone, Copy, Debug)]
struct Side {
    /// Row index of A, or `m + variable` for a box bound.
    at: usize,
    sign: f64,
    rhs: f64,
}

struct Workspace<'a> {
    qp: &'a DenseQp,
    sides: Vec<Side>,
    m: usize,
    n: usize,
    /// The nonzeros of A by row (`row_start[r]..row_start[r + 1]` into `nonzeros`): the
    /// retargeter's rows touch one kinematic chain, a third of the variables.
    row_start: Vec<usize>,
    nonzeros: Vec<(usize, f64)>,
}

impl<'a> Workspace<'a> {
    fn new(qp: &'a DenseQp, sides: Vec<Side>) -> Self {
        let (m, n) = (qp.a.nrows(), qp.q.len());
        let mut row_start = Vec::with_capacity(m + 1);
        let mut nonzeros = Vec::new();
        row_start.push(0);
        for r in 0..m {
            for c in 0..n {
                let v = qp.a[(r, c)];
                if v != 0.0 {
                    nonzeros.push((c, v));
                }
            }
            row_start.push(nonzeros.len());
        }
        Self {
            qp,
            sides,
            m,
            n,
            row_start,
            nonzeros,
        }
    }

    fn row(&self, r: usize) -> &[(usize, f64)] {
        &self.nonzeros[self.row_start[r]..self.row_start[r + 1]]
    }

    /// `A x`.
    fn a_mul(&self, x: &DVector<f64>) -> DVector<f64> {
        DVector::from_iterator(
            self.m,
            (0..self.m).map(|r| self.row(r).iter().map(|(c, v)| v * x[*c]).sum::<f64>()),
        )
    }

    /// `c_k·x` for every side, given `A x`.
    fn side_values(&self, ax: &DVector<f64>, x: &DVector<f64>) -> DVector<f64> {
        DVector::from_iterator(
            self.sides.len(),
            self.sides.iter().map(|s| {
                let v = if s.at < self.m {
                    ax[s.at]
                } else {
                    x[s.at - self.m]
                };
                s.sign * v
            }),
        )
    }

    /// `Σ_k sign_k c_k v_k` (an n-vector).
    fn spread(&self, v: &DVector<f64>) -> DVector<f64> {
        let mut per_row = vec![0.0f64; self.m];
        let mut out = DVector::zeros(self.n);
        for (s, vk) in self.sides.iter().zip(v.iter()) {
            if s.at < self.m {
                per_row[s.at] += s.sign * vk;
            } else {
                out[s.at - self.m] += s.sign * vk;
            }
        }
        for (r, pr) in per_row.iter().enumerate() {
            if *pr != 0.0 {
                for (c, v) in self.row(r) {
                    out[*c] += v * pr;
                }
            }
        }
        out
    }

    /// Cholesky factor of `P + Σ_k w_k c_k c_kᵀ`.
    fn factor(&self, w: &DVector<f64>) -> Option<nalgebra::Cholesky<f64, nalgebra::Dyn>> {
        let mut mat = self.qp.p.clone();
        let mut per_row = vec![0.0; self.m];
        for (s, wk) in self.sides.iter().zip(w.iter()) {
            if s.at < self.m {
                per_row[s.at] += wk;
            } else {
                let i = s.at - self.m;
                mat[(i, i)] += wk;
            }
        }
        // Rank-one updates over each row's nonzeros, lower triangle (what the Cholesky
        // factorisation reads), then mirrored.
        for (r, wr) in per_row.iter().enumerate() {
            if *wr == 0.0 {
                continue;
            }
            let row = self.row(r);
            for (a, &(i, vi)) in row.iter().enumerate() {
                let wv = wr * vi;
                for &(j, vj) in &row[..=a] {
                    // Columns are increasing within a row: j ≤ i.
                    mat[(i, j)] += wv * vj;
                }
            }
        }
        for j in 0..self.n {
            for i in j + 1..self.n {
                mat[(j, i)] = mat[(i, j)];
            }
        }
        let scale = (0..self.n).map(|i| mat[(i, i)].abs()).fold(1.0, f64::max);
        // A tiny regularisation keeps a PSD P with untouched directions factorable; it
        // perturbs the step by ~1e-14 relative.
        for i in 0..self.n {
            mat[(i, i)] += 1e-14 * scale;
        }
        nalgebra::Cholesky::new(mat)
    }
}

impl Workspace<'_> {
    /// The interior point's answer made exact: with the sides whose multiplier exceeds
    /// their slack taken as active, the equality-constrained QP `min ½xᵀPx + qᵀx,
    /// C_act x = d_act` by its KKT system (LU). Kept when its multipliers are ≥ 0 and every
    /// side holds; `None` (keep the interior point) otherwise, e.g. for dependent active
    /// rows. The interior point's accuracy is limited by the normal equations' condition
    /// (the weights z/s span many orders of magnitude at the end); this is not.
    fn polish(
        &self,
        s: &DVector<f64>,
        z: &DVector<f64>,
        d: &DVector<f64>,
        tol: f64,
    ) -> Option<(DVector<f64>, DVector<f64>)> {
        let (n, m) = (self.n, self.m);
        let active: Vec<usize> = (0..self.sides.len()).filter(|&k| z[k] > s[k]).collect();
        let na = active.len();
        if na > n {
            return None;
        }
        let mut kkt = DMatrix::zeros(n + na, n + na);
        kkt.view_mut((0, 0), (n, n)).copy_from(&self.qp.p);
        let mut rhs = DVector::zeros(n + na);
        rhs.rows_mut(0, n).copy_from(&(-&self.qp.q));
        for (j, &k) in active.iter().enumerate() {
            let side = self.sides[k];
            for i in 0..n {
                let c = if side.at < m {
                    self.qp.a[(side.at, i)]
                } else if side.at - m == i {
                    1.0
                } else {
                    0.0
                };
                kkt[(n + j, i)] = side.sign * c;
                kkt[(i, n + j)] = side.sign * c;
            }
            rhs[n + j] = d[k];
        }
        let sol = kkt.lu().solve(&rhs)?;
        if !sol.iter().all(|v| v.is_finite()) {
            return None;
        }
        let x = sol.rows(0, n).clone_owned();
        let mut zp = DVector::zeros(self.sides.len());
        let z_scale = 1.0 + amax(z);
        for (j, &k) in active.iter().enumerate() {
            if sol[n + j] < -tol * z_scale {
                return None;
            }
            zp[k] = sol[n + j].max(0.0);
        }
        let ax = self.a_mul(&x);
        let cx = self.side_values(&ax, &x);
        let d_scale = 1.0 + amax(d);
        if (0..self.sides.len()).any(|k| cx[k] - d[k] > tol * d_scale) {
            return None;
        }
        // The solve must be accurate (not a near-singular system's answer).
        let stat = &self.qp.p * &x + &self.qp.q + self.spread(&zp);
        if amax(&stat) > tol * (1.0 + amax(&self.qp.q)) {
            return None;
        }
        Some((x, zp))
    }
}

fn amax(v: &DVector<f64>) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// Largest `α ∈ (0, 1]` with `v + α dv ≥ 0` (times `fraction` when limited).
fn step_to_boundary(v: &DVector<f64>, dv: &DVector<f64>, fraction: f64) -> f64 {
    let mut alpha = 1.0f64;
    for (a, d) in v.iter().zip(dv.iter()) {
        if *d < 0.0 {
            alpha = alpha.min(-fraction * a / d);
        }
    }
    alpha
}

impl DenseQp {
    /// Number of variables.
    pub fn n(&self) -> usize {
        self.q.len()
    }

    fn check(&self) -> Result<(), QpError> {
        let n = self.q.len();
        let m = self.a.nrows();
        if self.p.shape() != (n, n) {
            return Err(QpError::Dimensions(format!(
                "P is {:?}, q has {n} entries",
                self.p.shape()
            )));
        }
        if m > 0 && self.a.ncols() != n {
            return Err(QpError::Dimensions(format!(
                "A has {} columns, q has {n} entries",
                self.a.ncols()
            )));
        }
        if self.row_lo.len() != m || self.row_hi.len() != m {
            return Err(QpError::Dimensions(format!(
                "A has {m} rows, the row bounds {} and {}",
                self.row_lo.len(),
                self.row_hi.len()
            )));
        }
        if self.lb.len() != n || self.ub.len() != n {
            return Err(QpError::Dimensions(format!(
                "{n} variables, the box bounds have {} and {}",
                self.lb.len(),
                self.ub.len()
            )));
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !finite(self.p.as_slice()) || !finite(self.q.as_slice()) || !finite(self.a.as_slice()) {
            return Err(QpError::NotFinite);
        }
        for (k, (lo, hi)) in self
            .row_lo
            .iter()
            .zip(&self.row_hi)
            .chain(self.lb.iter().zip(&self.ub))
            .enumerate()
        {
            if lo.is_nan() || hi.is_nan() {
                return Err(QpError::NotFinite);
            }
            if lo > hi {
                return Err(QpError::Inconsistent {
                    index: k,
                    lo: *lo,
                    hi: *hi,
                });
            }
        }
        Ok(())
    }

    /// Objective `½ xᵀP x + qᵀx`.
    pub fn objective(&self, x: &DVector<f64>) -> f64 {
        0.5 * x.dot(&(&self.p * x)) + self.q.dot(x)
    }

    /// Largest violation of any bound or row at `x` (0 when feasible).
    pub fn violation(&self, x: &DVector<f64>) -> f64 {
        let mut worst = 0.0f64;
        if self.a.nrows() > 0 {
            let ax = &self.a * x;
            for (r, v) in ax.iter().enumerate() {
                worst = worst.max(self.row_lo[r] - v).max(v - self.row_hi[r]);
            }
        }
        for (i, v) in x.iter().enumerate() {
            worst = worst.max(self.lb[i] - v).max(v - self.ub[i]);
        }
        worst
    }

    /// Solves the QP (see the module docs). Variables with `lb == ub` are eliminated
    /// first (an interior-point method has no interior for them).
    pub fn solve(&self, settings: &QpSettings) -> Result<QpSolution, QpError> {
        self.check()?;
        let n = self.n();
        let fixed: Vec<usize> = (0..n).filter(|&i| self.lb[i] == self.ub[i]).collect();
        if fixed.is_empty() {
            return self.solve_interior(settings);
        }
        let free: Vec<usize> = (0..n).filter(|&i| self.lb[i] != self.ub[i]).collect();
        let mut x = DVector::zeros(n);
        for &i in &fixed {
            x[i] = self.lb[i];
        }
        if free.is_empty() {
            if self.violation(&x) > settings.tolerance * (1.0 + amax(&x)) {
                return Err(QpError::Infeasible);
            }
            let grad = &self.p * &x + &self.q;
            return Ok(QpSolution {
                x,
                row_dual: DVector::zeros(self.a.nrows()),
                bound_dual: -grad,
                iterations: 0,
            });
        }
        let px = &self.p * &x;
        let ax = if self.a.nrows() > 0 {
            &self.a * &x
        } else {
            DVector::zeros(0)
        };
        let reduced = DenseQp {
            p: self.p.select_rows(&free).select_columns(&free),
            q: DVector::from_iterator(free.len(), free.iter().map(|&i| self.q[i] + px[i])),
            a: self.a.select_columns(&free),
            row_lo: self
                .row_lo
                .iter()
                .zip(ax.iter())
                .map(|(l, v)| l - v)
                .collect(),
            row_hi: self
                .row_hi
                .iter()
                .zip(ax.iter())
                .map(|(h, v)| h - v)
                .collect(),
            lb: free.iter().map(|&i| self.lb[i]).collect(),
            ub: free.iter().map(|&i| self.ub[i]).collect(),
        };
        let sol = reduced.solve_interior(settings)?;
        for (k, &i) in free.iter().enumerate() {
            x[i] = sol.x[k];
        }
        let mut bound_dual = DVector::zeros(n);
        for (k, &i) in free.iter().enumerate() {
            bound_dual[i] = sol.bound_dual[k];
        }
        // A fixed variable's multiplier closes its stationarity row.
        let grad = &self.p * &x + &self.q + self.a.tr_mul(&sol.row_dual);
        for &i in &fixed {
            bound_dual[i] = -grad[i];
        }
        Ok(QpSolution {
            x,
            row_dual: sol.row_dual,
            bound_dual,
            iterations: sol.iterations,
        })
    }

    fn solve_interior(&self, settings: &QpSettings) -> Result<QpSolution, QpError> {
        let n = self.n();
        let m = self.a.nrows();
        let mut sides = Vec::new();
        let bounds = self
            .row_lo
            .iter()
            .zip(&self.row_hi)
            .chain(self.lb.iter().zip(&self.ub));
        for (at, (lo, hi)) in bounds.enumerate() {
            if hi.is_finite() {
                sides.push(Side {
                    at,
                    sign: 1.0,
                    rhs: *hi,
                });
            }
            if lo.is_finite() {
                sides.push(Side {
                    at,
                    sign: -1.0,
                    rhs: -lo,
                });
            }
        }
        let ws = Workspace::new(self, sides);
        let k = ws.sides.len();
        let d = DVector::from_iterator(k, ws.sides.iter().map(|s| s.rhs));
        let tol = settings.tolerance;
        let q_norm = amax(&self.q);
        let d_norm = amax(&d);
        let duals = |z: &DVector<f64>| {
            let mut row_dual = DVector::zeros(m);
            let mut bound_dual = DVector::zeros(n);
            for (s, zk) in ws.sides.iter().zip(z.iter()) {
                if s.at < m {
                    row_dual[s.at] += s.sign * zk;
                } else {
                    bound_dual[s.at - m] += s.sign * zk;
                }
            }
            (row_dual, bound_dual)
        };
        if k == 0 {
            let chol = ws.factor(&DVector::zeros(0)).ok_or(QpError::Singular)?;
            let x = chol.solve(&(-&self.q));
            // A singular P leaves a direction the regularisation alone bounds: unbounded.
            if amax(&(&self.p * &x + &self.q)) > 1e-8 * (1.0 + q_norm) {
                return Err(QpError::Singular);
            }
            return Ok(QpSolution {
                x,
                row_dual: DVector::zeros(m),
                bound_dual: DVector::zeros(n),
                iterations: 0,
            });
        }

        // Start (Mehrotra's heuristic): the minimiser of the objective plus ½‖C x − d‖²,
        // then slacks and multipliers shifted to be positive and balanced.
        let chol = ws
            .factor(&DVector::from_element(k, 1.0))
            .ok_or(QpError::Singular)?;
        let mut x = chol.solve(&(ws.spread(&d) - &self.q));
        let ax0 = ws.a_mul(&x);
        let mut s = &d - ws.side_values(&ax0, &x);
        let mut z = -&s;
        let ds = (-1.5 * s.min()).max(0.0);
        let dz = (-1.5 * z.min()).max(0.0);
        s.add_scalar_mut(ds);
        z.add_scalar_mut(dz);
        let sz = s.dot(&z);
        let floor = 1e-6 * (1.0 + d_norm.max(q_norm));
        if sz > 0.0 {
            let (ssum, zsum) = (s.sum(), z.sum());
            s.add_scalar_mut(0.5 * sz / zsum.max(1e-300));
            z.add_scalar_mut(0.5 * sz / ssum.max(1e-300));
        }
        s.apply(|v| *v = v.max(floor));
        z.apply(|v| *v = v.max(floor));

        let mut polish_tried = false;
        for it in 0..settings.max_iterations {
            let ax = ws.a_mul(&x);
            let cx = ws.side_values(&ax, &x);
            let px = &self.p * &x;
            let ctz = ws.spread(&z);
            let r_d = &px + &self.q + &ctz;
            let r_p = &cx + &s - &d;
            let mu = s.dot(&z) / k as f64;
            let obj = 0.5 * x.dot(&px) + self.q.dot(&x);
            let dual_ok = amax(&r_d) <= tol * (1.0 + q_norm.max(amax(&px)).max(amax(&ctz)));
            let primal_ok = amax(&r_p) <= tol * (1.0 + d_norm.max(amax(&cx)));
            let gap_ok = s.dot(&z) <= tol * (1.0 + obj.abs());
            // Near the solution the active set is plain (z ≫ s on the active sides, z ≪ s on
            // the others): the polished answer, when it checks out, is exact.
            // Tried once: when the active set is degenerate (dependent rows) it fails again.
            let near = primal_ok && s.dot(&z) <= 1e-6 * (1.0 + obj.abs());
            let polished = if near && !polish_tried {
                polish_tried = true;
                ws.polish(&s, &z, &d, tol)
            } else {
                None
            };
            if let Some((x, z)) = polished {
                let (row_dual, bound_dual) = duals(&z);
                return Ok(QpSolution {
                    x,
                    row_dual,
                    bound_dual,
                    iterations: it,
                });
            }
            if dual_ok && primal_ok && gap_ok {
                let (row_dual, bound_dual) = duals(&z);
                return Ok(QpSolution {
                    x,
                    row_dual,
                    bound_dual,
                    iterations: it,
                });
            }
            // Complementarity at rounding level: further iterations only lose accuracy (the
            // normal matrix's weights z/s grow without bound).
            if s.dot(&z) <= 1e-17 * (1.0 + obj.abs()) {
                // The active set is as plain as it gets: a last polish.
                let (x, z) = ws
                    .polish(&s, &z, &d, tol)
                    .ok_or(QpError::NotConverged(it))?;
                let (row_dual, bound_dual) = duals(&z);
                return Ok(QpSolution {
                    x,
                    row_dual,
                    bound_dual,
                    iterations: it,
                });
            }
            let w = z.component_div(&s);
            let chol = ws.factor(&w).ok_or(QpError::Singular)?;
            // Newton direction for residuals (r_d, r_p, r_c) (r_c: of s∘z, moved to zero),
            // by the normal equations M dx = −r_d − Σ sign c (z r_p − r_c)/s.
            let newton = |rd: &DVector<f64>, rp: &DVector<f64>, rc: &DVector<f64>| {
                let v = (z.component_mul(rp) - rc).component_div(&s);
                let rhs = -rd - ws.spread(&v);
                let dx = chol.solve(&rhs);
                let adx = ws.a_mul(&dx);
                let cdx = ws.side_values(&adx, &dx);
                let ds = -rp - &cdx;
                let dz = (-rc - z.component_mul(&ds)).component_div(&s);
                (dx, ds, dz)
            };
            // One step of iterative refinement on the unreduced Newton system: where z/s
            // spans many orders of magnitude the normal equations lose digits, and without
            // it the dual residual stalls (or grows) near the solution.
            let direction = |r_c: &DVector<f64>| {
                let (mut dx, mut ds, mut dz) = newton(&r_d, &r_p, r_c);
                let adx = ws.a_mul(&dx);
                let e1 = &r_d + &self.p * &dx + ws.spread(&dz);
                let e2 = &r_p + ws.side_values(&adx, &dx) + &ds;
                let e3 = r_c + z.component_mul(&ds) + s.component_mul(&dz);
                let (cx, cs, cz) = newton(&e1, &e2, &e3);
                dx += cx;
                ds += cs;
                dz += cz;
                (dx, ds, dz)
            };
            // Predictor (affine scaling).
            let r_aff = s.component_mul(&z);
            // (It only sets the centring; no refinement.)
            let (_, ds_a, dz_a) = newton(&r_d, &r_p, &r_aff);
            let alpha_a = step_to_boundary(&s, &ds_a, 1.0).min(step_to_boundary(&z, &dz_a, 1.0));
            let mu_aff = (&s + &ds_a * alpha_a).dot(&(&z + &dz_a * alpha_a)) / k as f64;
            let sigma = (mu_aff / mu.max(1e-300)).clamp(0.0, 1.0).powi(3);
            // Corrector.
            let mut r_c = r_aff + ds_a.component_mul(&dz_a);
            r_c.add_scalar_mut(-sigma * mu);
            let (dx, ds, dz) = direction(&r_c);
            let alpha = step_to_boundary(&s, &ds, 0.99).min(step_to_boundary(&z, &dz, 0.99));
            if !(alpha.is_finite() && dx.iter().all(|v| v.is_finite())) {
                return Err(QpError::Singular);
            }
            x += &dx * alpha;
            s += &ds * alpha;
            z += &dz * alpha;
            s.apply(|v| *v = v.max(1e-300));
            z.apply(|v| *v = v.max(1e-300));
        }
        Err(QpError::NotConverged(settings.max_iterations))
    }
}
