//! Arrowhead block-banded normal equations for Gauss–Newton / Levenberg–Marquardt over
//! per-frame translations `δ_t ∈ R³` plus one global scalar `α`.
//!
//! The normal matrix `H` (size `3T + 1`) has 3×3 blocks `H[t][t]`, `H[t][t+1]`, `H[t][t+2]`
//! (block bandwidth 2, upper triangle stored) plus a dense border column `H[t][α]` and a
//! corner `H[α][α]`:
//!
//! ```text
//! ⎡ B    h_α ⎤ ⎡ δ ⎤   ⎡ r_δ ⎤
//! ⎣ h_αᵀ h_αα⎦ ⎣ α ⎦ = ⎣ r_α ⎦
//! ```
//!
//! Residual code accumulates `JᵀWJ` into `H` and `−JᵀWr` into the right-hand side with
//! [`BandedSystem::add_residual_jacobian`]; [`BandedSystem::solve`] /
//! [`BandedSystem::solve_with`] factor the banded part with a block Cholesky (O(T)) and
//! eliminate `α` through its Schur complement.

use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SVector, Vector3};

/// Relative pivot tolerance: a Cholesky pivot must exceed this fraction of the (damped)
/// diagonal entry it came from, otherwise the matrix is treated as not positive definite.
const PIVOT_REL_TOL: f64 = 1e-12;

/// How the damping `λ` enters `(H + λ·D) x = rhs`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DampingMode {
    /// Marquardt: `D = diag(H)` (scale invariant; adds nothing where `H_ii = 0`).
    #[default]
    Marquardt,
    /// Levenberg: `D = I`.
    Identity,
}

/// Options for [`BandedSystem::solve_with`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveOptions {
    /// Damping `λ ≥ 0`.
    pub damping: f64,
    /// Which matrix `D` the damping multiplies.
    pub mode: DampingMode,
    /// Keep `α` fixed (`Δα = 0`, border/corner/`rhs_alpha` ignored). `α` is also treated as
    /// fixed automatically when the corner and the whole border are exactly zero.
    pub fix_alpha: bool,
}

/// Symmetric arrowhead block-banded normal equations (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct BandedSystem {
    frames: usize,
    /// `H[t][t]`, `frames` entries (kept exactly symmetric).
    diag: Vec<Matrix3<f64>>,
    /// `H[t][t+1]`, `frames − 1` entries.
    off1: Vec<Matrix3<f64>>,
    /// `H[t][t+2]`, `frames − 2` entries.
    off2: Vec<Matrix3<f64>>,
    /// `H[t][α]`, `frames` entries.
    border: Vec<Vector3<f64>>,
    /// `H[α][α]`.
    corner: f64,
    /// `−Σ JᵀWr` for the `δ_t`.
    rhs: Vec<Vector3<f64>>,
    /// `−Σ JᵀWr` for `α`.
    rhs_alpha: f64,
}

impl BandedSystem {
    /// A zero system over `frames` frames.
    pub fn new(frames: usize) -> Self {
        Self {
            frames,
            diag: vec![Matrix3::zeros(); frames],
            off1: vec![Matrix3::zeros(); frames.saturating_sub(1)],
            off2: vec![Matrix3::zeros(); frames.saturating_sub(2)],
            border: vec![Vector3::zeros(); frames],
            corner: 0.0,
            rhs: vec![Vector3::zeros(); frames],
            rhs_alpha: 0.0,
        }
    }

    /// Zero everything, keeping the allocations.
    pub fn clear(&mut self) {
        self.diag.fill(Matrix3::zeros());
        self.off1.fill(Matrix3::zeros());
        self.off2.fill(Matrix3::zeros());
        self.border.fill(Vector3::zeros());
        self.corner = 0.0;
        self.rhs.fill(Vector3::zeros());
        self.rhs_alpha = 0.0;
    }

    /// Adds another system over the same frames (partial sums from parallel workers).
    pub fn add_system(&mut self, other: &BandedSystem) {
        debug_assert_eq!(self.frames, other.frames);
        for (a, b) in self.diag.iter_mut().zip(&other.diag) {
            *a += b;
        }
        for (a, b) in self.off1.iter_mut().zip(&other.off1) {
            *a += b;
        }
        for (a, b) in self.off2.iter_mut().zip(&other.off2) {
            *a += b;
        }
        for (a, b) in self.border.iter_mut().zip(&other.border) {
            *a += b;
        }
        for (a, b) in self.rhs.iter_mut().zip(&other.rhs) {
            *a += b;
        }
        self.corner += other.corner;
        self.rhs_alpha += other.rhs_alpha;
    }

    /// Adds the rows `rows` of another system over the same frames, and its corner and
    /// `α` right-hand side: [`Self::add_system`] for a partial system that is zero outside
    /// those rows (a worker's chunk of per-frame terms), without summing the zeros.
    pub fn add_rows(&mut self, other: &BandedSystem, rows: std::ops::Range<usize>) {
        debug_assert_eq!(self.frames, other.frames);
        let end = rows.end.min(self.frames);
        let start = rows.start.min(end);
        for t in start..end {
            self.diag[t] += other.diag[t];
            self.border[t] += other.border[t];
            self.rhs[t] += other.rhs[t];
        }
        for t in start..end.min(self.off1.len()) {
            self.off1[t] += other.off1[t];
        }
        for t in start..end.min(self.off2.len()) {
            self.off2[t] += other.off2[t];
        }
        self.corner += other.corner;
        self.rhs_alpha += other.rhs_alpha;
    }

    /// Number of frames `T`.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Right-hand side for the `δ_t` (`−Σ JᵀWr`, i.e. minus the gradient of `½Σw‖r‖²`).
    pub fn rhs(&self) -> &[Vector3<f64>] {
        &self.rhs
    }

    /// Right-hand side for `α`.
    pub fn rhs_alpha(&self) -> f64 {
        self.rhs_alpha
    }

    /// `H[α][α]`.
    pub fn corner(&self) -> f64 {
        self.corner
    }

    /// `H[t][α]` for all frames.
    pub fn border(&self) -> &[Vector3<f64>] {
        &self.border
    }

    /// The block `H[t][s]` (zero outside the band). Panics when `t` or `s` is out of range.
    pub fn block(&self, t: usize, s: usize) -> Matrix3<f64> {
        assert!(t < self.frames && s < self.frames, "frame out of range");
        match (t.abs_diff(s), t < s) {
            (0, _) => self.diag[t],
            (1, true) => self.off1[t],
            (1, false) => self.off1[s].transpose(),
            (2, true) => self.off2[t],
            (2, false) => self.off2[s].transpose(),
            _ => Matrix3::zeros(),
        }
    }

    /// `H[t][s] += m` (and, by symmetry, `H[s][t] += mᵀ`) for `|t − s| ≤ 2`.
    ///
    /// For `t == s`, `m` should be symmetric; its symmetric part `½(m + mᵀ)` is added so the
    /// stored diagonal block stays exactly symmetric. Panics outside the band.
    #[inline]
    pub fn add_block(&mut self, t: usize, s: usize, m: &Matrix3<f64>) {
        match s.wrapping_sub(t) {
            0 => self.diag[t] += (m + m.transpose()) * 0.5,
            1 => self.off1[t] += m,
            2 => self.off2[t] += m,
            _ => match t.wrapping_sub(s) {
                1 => self.off1[s] += m.transpose(),
                2 => self.off2[s] += m.transpose(),
                _ => panic!("add_block({t}, {s}): outside block bandwidth 2"),
            },
        }
    }

    /// `H[t][α] += v` (and `H[α][t] += vᵀ`).
    #[inline]
    pub fn add_border(&mut self, t: usize, v: &Vector3<f64>) {
        self.border[t] += v;
    }

    /// `H[α][α] += x`.
    #[inline]
    pub fn add_corner(&mut self, x: f64) {
        self.corner += x;
    }

    /// `rhs[t] += g`.
    #[inline]
    pub fn add_rhs(&mut self, t: usize, g: &Vector3<f64>) {
        self.rhs[t] += g;
    }

    /// `rhs_α += x`.
    #[inline]
    pub fn add_rhs_alpha(&mut self, x: f64) {
        self.rhs_alpha += x;
    }

    /// Accumulate one weighted residual `r ∈ R^D` (`D` = 1..3 in practice) that depends on
    /// the `δ` of the listed frames (each with its `D×3` Jacobian `∂r/∂δ_t`) and optionally
    /// on `α` (`D×1` Jacobian): `H += JᵀwJ`, `rhs −= Jᵀwr`.
    ///
    /// All listed frames must lie within block bandwidth 2 of each other (panics otherwise).
    /// A frame may be listed more than once (the Jacobians then add up). Allocation-free.
    #[inline]
    pub fn add_residual_jacobian<const D: usize>(
        &mut self,
        frames: &[(usize, SMatrix<f64, D, 3>)],
        alpha_jac: Option<&SVector<f64, D>>,
        residual: &SVector<f64, D>,
        weight: f64,
    ) {
        debug_assert!(weight >= 0.0, "negative residual weight {weight}");
        let wr = residual * weight;
        for (i, (t, ji)) in frames.iter().enumerate() {
            let t = *t;
            let wji = ji * weight;
            // Mirror the upper triangle so the stored block stays exactly symmetric.
            let mut d = ji.tr_mul(&wji);
            d.fill_lower_triangle_with_upper_triangle();
            self.diag[t] += d;
            self.rhs[t] -= ji.tr_mul(&wr);
            for (s, jj) in &frames[i + 1..] {
                let s = *s;
                let m = wji.tr_mul(jj);
                if s == t {
                    self.diag[t] += m + m.transpose();
                } else {
                    self.add_block(t, s, &m);
                }
            }
            if let Some(a) = alpha_jac {
                self.border[t] += wji.tr_mul(a);
            }
        }
        if let Some(a) = alpha_jac {
            self.corner += weight * a.norm_squared();
            self.rhs_alpha -= a.dot(&wr);
        }
    }

    /// `true` when `α` does not enter the system at all (zero corner and border).
    pub fn alpha_absent(&self) -> bool {
        self.corner == 0.0 && self.border.iter().all(|b| *b == Vector3::zeros())
    }

    /// Solve `(H + λ·diag(H)) x = rhs` (Marquardt damping, `α` free unless absent); see
    /// [`Self::solve_with`].
    pub fn solve(&self, damping: f64, out_delta: &mut [Vector3<f64>]) -> Option<f64> {
        self.solve_with(
            &SolveOptions {
                damping,
                ..SolveOptions::default()
            },
            out_delta,
        )
    }

    /// Solve `(H + λ·D) x = rhs` for `x = (δ, α)`: writes the `δ_t` steps into `out_delta`
    /// (length `frames`, panics otherwise) and returns `Δα` (`0.0` when `α` is fixed or
    /// absent). Returns `None` (leaving `out_delta` unspecified) when the damped system is
    /// not numerically positive definite, so the caller can raise the damping.
    ///
    /// Block Cholesky `B = LLᵀ` of the banded part (O(T)), then the Schur complement for `α`:
    /// `B y = h_α`, `Δα = (r_α − h_αᵀx₀)/(h_αα − h_αᵀy)`, `x = x₀ − yΔα`.
    pub fn solve_with(&self, opts: &SolveOptions, out_delta: &mut [Vector3<f64>]) -> Option<f64> {
        let n = self.frames;
        assert_eq!(out_delta.len(), n, "out_delta length must equal frames");
        let lambda = opts.damping;
        let with_alpha = !opts.fix_alpha && !self.alpha_absent();

        // Factors: `linv[t] = L[t][t]⁻¹`, `l1[t] = L[t+1][t]`, `l2[t] = L[t+2][t]`.
        let mut linv = vec![Matrix3::<f64>::zeros(); n];
        let mut l1 = vec![Matrix3::<f64>::zeros(); n.saturating_sub(1)];
        let mut l2 = vec![Matrix3::<f64>::zeros(); n.saturating_sub(2)];
        // Forward substitution `L z = rhs` and `L w = h_α` fused into the factorisation.
        let mut zb = vec![Vector3::<f64>::zeros(); if with_alpha { n } else { 0 }];

        for t in 0..n {
            let mut a = self.diag[t];
            for k in 0..3 {
                a[(k, k)] += match opts.mode {
                    DampingMode::Marquardt => lambda * self.diag[t][(k, k)],
                    DampingMode::Identity => lambda,
                };
            }
            let scale = Vector3::new(a[(0, 0)], a[(1, 1)], a[(2, 2)]);
            let mut b = self.rhs[t];
            let mut hb = if with_alpha {
                self.border[t]
            } else {
                Vector3::zeros()
            };
            if t >= 1 {
                let p = &l1[t - 1];
                a -= p * p.transpose();
                b -= p * out_delta[t - 1];
                if with_alpha {
                    hb -= p * zb[t - 1];
                }
            }
            if t >= 2 {
                let p = &l2[t - 2];
                a -= p * p.transpose();
                b -= p * out_delta[t - 2];
                if with_alpha {
                    hb -= p * zb[t - 2];
                }
            }
            let li = chol3_inverse(&a, &scale)?;
            linv[t] = li;
            out_delta[t] = li * b;
            if with_alpha {
                zb[t] = li * hb;
            }
            let lit = li.transpose();
            if t + 1 < n {
                let mut c = self.off1[t].transpose();
                if t >= 1 {
                    c -= l2[t - 1] * l1[t - 1].transpose();
                }
                l1[t] = c * lit;
            }
            if t + 2 < n {
                l2[t] = self.off2[t].transpose() * lit;
            }
        }

        // Backward substitution `Lᵀ x = z` (in place).
        for t in (0..n).rev() {
            let mut b = out_delta[t];
            let mut hb = if with_alpha { zb[t] } else { Vector3::zeros() };
            if t + 1 < n {
                b -= l1[t].tr_mul(&out_delta[t + 1]);
                if with_alpha {
                    hb -= l1[t].tr_mul(&zb[t + 1]);
                }
            }
            if t + 2 < n {
                b -= l2[t].tr_mul(&out_delta[t + 2]);
                if with_alpha {
                    hb -= l2[t].tr_mul(&zb[t + 2]);
                }
            }
            let lit = linv[t].transpose();
            out_delta[t] = lit * b;
            if with_alpha {
                zb[t] = lit * hb;
            }
        }

        if !with_alpha {
            return Some(0.0);
        }
        // Schur complement for α: out_delta = x₀ = B⁻¹ r_δ, zb = y = B⁻¹ h_α.
        let corner = self.corner
            + match opts.mode {
                DampingMode::Marquardt => lambda * self.corner,
                DampingMode::Identity => lambda,
            };
        let mut hy = 0.0;
        let mut hx = 0.0;
        for t in 0..n {
            hy += self.border[t].dot(&zb[t]);
            hx += self.border[t].dot(&out_delta[t]);
        }
        let s = corner - hy;
        if !pivot_ok(s, corner) {
            return None;
        }
        let d_alpha = (self.rhs_alpha - hx) / s;
        for (x, y) in out_delta.iter_mut().zip(&zb) {
            *x -= y * d_alpha;
        }
        Some(d_alpha)
    }

    /// `H · (δ, Δα)` restricted to the δ rows, and the α row.
    fn mul(&self, delta: &[Vector3<f64>], d_alpha: f64) -> (Vec<Vector3<f64>>, f64) {
        let n = self.frames;
        let mut out: Vec<Vector3<f64>> = (0..n)
            .map(|t| self.diag[t] * delta[t] + self.border[t] * d_alpha)
            .collect();
        for t in 0..n.saturating_sub(1) {
            out[t] += self.off1[t] * delta[t + 1];
            out[t + 1] += self.off1[t].tr_mul(&delta[t]);
        }
        for t in 0..n.saturating_sub(2) {
            out[t] += self.off2[t] * delta[t + 2];
            out[t + 2] += self.off2[t].tr_mul(&delta[t]);
        }
        let a = self.corner * d_alpha
            + self
                .border
                .iter()
                .zip(delta)
                .map(|(b, d)| b.dot(d))
                .sum::<f64>();
        (out, a)
    }

    /// Decrease of the Gauss–Newton model of `½Σw‖r‖²` for the step `(δ, Δα)` with the
    /// undamped `H`: `rhsᵀx − ½xᵀHx` (for the LM gain ratio). Panics on a length mismatch.
    pub fn predicted_decrease(&self, delta: &[Vector3<f64>], d_alpha: f64) -> f64 {
        assert_eq!(delta.len(), self.frames, "delta length must equal frames");
        let (hx, ha) = self.mul(delta, d_alpha);
        let mut lin = self.rhs_alpha * d_alpha;
        let mut quad = ha * d_alpha;
        for t in 0..self.frames {
            lin += self.rhs[t].dot(&delta[t]);
            quad += hx[t].dot(&delta[t]);
        }
        lin - 0.5 * quad
    }

    /// Dense `(3T + 1)²` copy of `H` (α last) — for tests and debugging.
    pub fn to_dense(&self) -> DMatrix<f64> {
        let n = self.frames;
        let dim = 3 * n + 1;
        let mut h = DMatrix::zeros(dim, dim);
        for t in 0..n {
            for s in t..(t + 3).min(n) {
                let b = self.block(t, s);
                h.fixed_view_mut::<3, 3>(3 * t, 3 * s).copy_from(&b);
                h.fixed_view_mut::<3, 3>(3 * s, 3 * t)
                    .copy_from(&b.transpose());
            }
            h.fixed_view_mut::<3, 1>(3 * t, 3 * n)
                .copy_from(&self.border[t]);
            h.fixed_view_mut::<1, 3>(3 * n, 3 * t)
                .copy_from(&self.border[t].transpose());
        }
        h[(3 * n, 3 * n)] = self.corner;
        h
    }

    /// Dense right-hand side of length `3T + 1` (α last).
    pub fn dense_rhs(&self) -> DVector<f64> {
        let n = self.frames;
        let mut r = DVector::zeros(3 * n + 1);
        for t in 0..n {
            r.fixed_rows_mut::<3>(3 * t).copy_from(&self.rhs[t]);
        }
        r[3 * n] = self.rhs_alpha;
        r
    }
}

#[inline]
fn pivot_ok(p: f64, scale: f64) -> bool {
    p.is_finite() && p > 0.0 && p > PIVOT_REL_TOL * scale
}

/// Inverse of the lower Cholesky factor of the symmetric 3×3 `a` (lower triangle read),
/// or `None` if a pivot is not positive relative to `scale` (the damped diagonal).
#[inline]
fn chol3_inverse(a: &Matrix3<f64>, scale: &Vector3<f64>) -> Option<Matrix3<f64>> {
    let p0 = a[(0, 0)];
    if !pivot_ok(p0, scale[0]) {
        return None;
    }
    let l00 = p0.sqrt();
    let l10 = a[(1, 0)] / l00;
    let l20 = a[(2, 0)] / l00;
    let p1 = a[(1, 1)] - l10 * l10;
    if !pivot_ok(p1, scale[1]) {
        return None;
    }
    let l11 = p1.sqrt();
    let l21 = (a[(2, 1)] - l20 * l10) / l11;
    let p2 = a[(2, 2)] - l20 * l20 - l21 * l21;
    if !pivot_ok(p2, scale[2]) {
        return None;
    }
    let l22 = p2.sqrt();
    let m00 = 1.0 / l00;
    let m11 = 1.0 / l11;
    let m22 = 1.0 / l22;
    let m10 = -l10 * m00 * m11;
    let m21 = -l21 * m11 * m22;
    let m20 = -(l20 * m00 + l21 * m10) * m22;
    #[rustfmt::skip]
    let m = Matrix3::new(
        m00, 0.0, 0.0,
        m10, m11, 0.0,
        m20, m21, m22,
    );
    Some(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::hint::black_box;
    use std::time::Instant;

    fn rand_m3(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
        Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0))
    }

    fn rand_v3(rng: &mut ChaCha8Rng) -> Vector3<f64> {
        Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0))
    }

    /// Random strictly diagonally dominant (hence SPD) system with the arrowhead sparsity.
    fn random_spd(frames: usize, with_alpha: bool, seed: u64) -> BandedSystem {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut sys = BandedSystem::new(frames);
        for t in 0..frames {
            // Vary the scale per frame so Marquardt damping differs from Levenberg.
            let m = rand_m3(&mut rng) * (1.0 + t as f64 % 5.0);
            sys.add_block(t, t, &(m + m.transpose()));
            if t + 1 < frames {
                sys.add_block(t + 1, t, &rand_m3(&mut rng));
            }
            if t + 2 < frames {
                sys.add_block(t, t + 2, &rand_m3(&mut rng));
            }
            if with_alpha {
                sys.add_border(t, &rand_v3(&mut rng));
            }
            sys.add_rhs(t, &rand_v3(&mut rng));
        }
        if with_alpha {
            sys.add_rhs_alpha(rng.random_range(-1.0..1.0));
        }
        let dense = sys.to_dense();
        let dim = 3 * frames + 1;
        let row_off = |i: usize| -> f64 {
            (0..dim)
                .filter(|&j| j != i)
                .map(|j| dense[(i, j)].abs())
                .sum()
        };
        for t in 0..frames {
            let mut d = Matrix3::zeros();
            for k in 0..3 {
                let i = 3 * t + k;
                d[(k, k)] = row_off(i) - dense[(i, i)] + rng.random_range(0.1..2.0);
            }
            sys.add_block(t, t, &d);
        }
        if with_alpha {
            sys.add_corner(row_off(3 * frames) + rng.random_range(0.1..2.0));
        }
        sys
    }

    /// Dense reference solution of `(H + λD) x = rhs`; `None` if dense Cholesky fails.
    fn dense_solve(sys: &BandedSystem, opts: &SolveOptions) -> Option<DVector<f64>> {
        let n = sys.frames();
        let fixed = opts.fix_alpha || sys.alpha_absent();
        let dim = if fixed { 3 * n } else { 3 * n + 1 };
        let full = sys.to_dense();
        let mut h = full.view((0, 0), (dim, dim)).into_owned();
        for i in 0..dim {
            h[(i, i)] += match opts.mode {
                DampingMode::Marquardt => opts.damping * full[(i, i)],
                DampingMode::Identity => opts.damping,
            };
        }
        let r = sys.dense_rhs().rows(0, dim).into_owned();
        let mut x = h.cholesky()?.solve(&r);
        if fixed {
            x = x.push(0.0);
        }
        Some(x)
    }

    fn flatten(delta: &[Vector3<f64>], d_alpha: f64) -> DVector<f64> {
        let mut v = DVector::zeros(3 * delta.len() + 1);
        for (t, d) in delta.iter().enumerate() {
            v.fixed_rows_mut::<3>(3 * t).copy_from(d);
        }
        v[3 * delta.len()] = d_alpha;
        v
    }

    fn rel_err(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
        (a - b).norm() / b.norm().max(1e-300)
    }

    #[test]
    fn solve_matches_dense() {
        let mut seed = 1;
        for &frames in &[1usize, 2, 3, 4, 5, 50] {
            for &with_alpha in &[false, true] {
                for &mode in &[DampingMode::Marquardt, DampingMode::Identity] {
                    for &damping in &[0.0, 1e-3, 0.7] {
                        for &fix_alpha in &[false, true] {
                            seed += 1;
                            let sys = random_spd(frames, with_alpha, seed);
                            let opts = SolveOptions {
                                damping,
                                mode,
                                fix_alpha,
                            };
                            let mut delta = vec![Vector3::zeros(); frames];
                            let da = sys.solve_with(&opts, &mut delta).unwrap();
                            let got = flatten(&delta, da);
                            let want = dense_solve(&sys, &opts).unwrap();
                            let e = rel_err(&got, &want);
                            assert!(
                                e < 1e-9,
                                "T={frames} alpha={with_alpha} {mode:?} λ={damping} \
                                 fix={fix_alpha}: rel err {e}"
                            );
                            if fix_alpha || !with_alpha {
                                assert_eq!(da, 0.0);
                            } else {
                                assert!(da != 0.0);
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn solve_default_is_marquardt() {
        let sys = random_spd(7, true, 99);
        let mut a = vec![Vector3::zeros(); 7];
        let mut b = vec![Vector3::zeros(); 7];
        let da = sys.solve(0.3, &mut a).unwrap();
        let opts = SolveOptions {
            damping: 0.3,
            mode: DampingMode::Marquardt,
            fix_alpha: false,
        };
        let db = sys.solve_with(&opts, &mut b).unwrap();
        assert_eq!(da, db);
        assert_eq!(a, b);
    }

    #[test]
    fn zero_frames() {
        let mut sys = BandedSystem::new(0);
        assert_eq!(sys.solve(0.0, &mut []), Some(0.0));
        sys.add_corner(4.0);
        sys.add_rhs_alpha(2.0);
        assert_eq!(sys.solve(0.0, &mut []), Some(0.5));
        assert_eq!(sys.solve(1.0, &mut []), Some(0.25));
    }

    #[test]
    fn non_pd_returns_none() {
        let mut out = vec![Vector3::zeros(); 6];
        // Indefinite diagonal block.
        let mut sys = random_spd(6, false, 5);
        sys.add_block(3, 3, &(Matrix3::identity() * -1e3));
        assert!(sys.solve(0.0, &mut out).is_none());
        assert!(sys.solve(0.5, &mut out).is_none());
        // A huge Levenberg damping fixes it.
        let opts = SolveOptions {
            damping: 1e4,
            mode: DampingMode::Identity,
            fix_alpha: false,
        };
        assert!(sys.solve_with(&opts, &mut out).is_some());

        // Singular: one frame completely unconstrained.
        let mut sys = BandedSystem::new(6);
        for t in 0..6 {
            if t != 2 {
                sys.add_residual_jacobian(&[(t, Matrix3::identity())], None, &Vector3::x(), 1.0);
            }
        }
        assert!(sys.solve(0.0, &mut out).is_none());
        assert!(sys.solve(1.0, &mut out).is_none()); // Marquardt adds nothing to a zero diagonal
        let opts = SolveOptions {
            damping: 1e-6,
            mode: DampingMode::Identity,
            fix_alpha: false,
        };
        assert!(sys.solve_with(&opts, &mut out).is_some());

        // Semidefinite up to rounding: a velocity-only chain (translation gauge free).
        let mut sys = BandedSystem::new(6);
        for t in 0..5 {
            let j = [(t, -Matrix3::identity()), (t + 1, Matrix3::identity())];
            sys.add_residual_jacobian(&j, None, &Vector3::new(0.1, 0.2, 0.3), 1.0);
        }
        assert!(sys.solve(0.0, &mut out).is_none());

        // Banded part SPD but the α Schur complement is not.
        let mut sys = random_spd(6, true, 8);
        let c = sys.corner();
        sys.add_corner(-c); // corner 0 while the border is non-zero
        assert!(sys.solve(0.0, &mut out).is_none());
        let fixed = SolveOptions {
            fix_alpha: true,
            ..SolveOptions::default()
        };
        assert_eq!(sys.solve_with(&fixed, &mut out), Some(0.0));

        // NaN input.
        let mut sys = random_spd(4, true, 9);
        sys.add_block(1, 1, &Matrix3::from_element(f64::NAN));
        assert!(sys.solve(0.0, &mut out[..4]).is_none());
    }

    #[test]
    fn alpha_absent_means_fixed() {
        let sys = random_spd(9, false, 11);
        assert!(sys.alpha_absent());
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut with_rhs = sys.clone();
        with_rhs.add_rhs_alpha(rng.random_range(1.0..2.0)); // unobservable α: ignored
        let mut a = vec![Vector3::zeros(); 9];
        let mut b = vec![Vector3::zeros(); 9];
        assert_eq!(sys.solve(0.1, &mut a), Some(0.0));
        assert_eq!(with_rhs.solve(0.1, &mut b), Some(0.0));
        assert_eq!(a, b);
    }

    #[test]
    fn add_block_placement() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let n = 5;
        let mut sys = BandedSystem::new(n);
        let mut want = DMatrix::<f64>::zeros(3 * n + 1, 3 * n + 1);
        for _ in 0..40 {
            let t = rng.random_range(0..n);
            let s = rng.random_range(t.saturating_sub(2)..(t + 3).min(n));
            let mut m = rand_m3(&mut rng);
            if t == s {
                m += m.transpose();
            }
            sys.add_block(t, s, &m);
            let mut w = want.fixed_view_mut::<3, 3>(3 * t, 3 * s);
            w += m;
            if t != s {
                let mut w = want.fixed_view_mut::<3, 3>(3 * s, 3 * t);
                w += m.transpose();
            }
            let v = rand_v3(&mut rng);
            sys.add_border(t, &v);
            let mut w = want.fixed_view_mut::<3, 1>(3 * t, 3 * n);
            w += v;
            let mut w = want.fixed_view_mut::<1, 3>(3 * n, 3 * t);
            w += v.transpose();
            let c = rng.random_range(0.0..1.0);
            sys.add_corner(c);
            want[(3 * n, 3 * n)] += c;
        }
        assert!((sys.to_dense() - &want).norm() < 1e-12);
        for t in 0..n {
            for s in 0..n {
                let got = sys.block(t, s);
                let exp = want.fixed_view::<3, 3>(3 * t, 3 * s).into_owned();
                assert!((got - exp).norm() < 1e-12);
            }
        }
        sys.clear();
        assert_eq!(sys, BandedSystem::new(n));
    }

    #[test]
    #[should_panic(expected = "outside block bandwidth")]
    fn add_block_outside_band_panics() {
        let mut sys = BandedSystem::new(5);
        sys.add_block(0, 3, &Matrix3::identity());
    }

    /// Add `count` random residuals of dimension `D` to `sys` and the dense `h`, `g`.
    fn accumulate_random<const D: usize>(
        rng: &mut ChaCha8Rng,
        sys: &mut BandedSystem,
        h: &mut DMatrix<f64>,
        g: &mut DVector<f64>,
        count: usize,
    ) {
        let n = sys.frames();
        let dim = 3 * n + 1;
        for _ in 0..count {
            let nf = rng.random_range(1..=3usize);
            let base = rng.random_range(0..n);
            let mut frames = [(0usize, SMatrix::<f64, D, 3>::zeros()); 3];
            for f in frames.iter_mut().take(nf) {
                // Within the band [base, base+2]; duplicates allowed.
                let t = (base + rng.random_range(0..3usize)).min(n - 1);
                *f = (t, SMatrix::from_fn(|_, _| rng.random_range(-1.0..1.0)));
            }
            let alpha: Option<SVector<f64, D>> = rng
                .random_bool(0.5)
                .then(|| SVector::from_fn(|_, _| rng.random_range(-1.0..1.0)));
            let r = SVector::<f64, D>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let w = rng.random_range(0.0..3.0);
            sys.add_residual_jacobian(&frames[..nf], alpha.as_ref(), &r, w);

            let mut j = DMatrix::<f64>::zeros(D, dim);
            for (t, jt) in &frames[..nf] {
                let mut v = j.fixed_view_mut::<D, 3>(0, 3 * t);
                v += jt;
            }
            if let Some(a) = alpha {
                j.fixed_view_mut::<D, 1>(0, 3 * n).copy_from(&a);
            }
            let rd = DVector::from_column_slice(r.as_slice());
            *h += j.transpose() * &j * w;
            *g -= j.transpose() * rd * w;
        }
    }

    #[test]
    fn residual_accumulation_matches_dense_jtj() {
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        for &n in &[1usize, 2, 3, 7, 50] {
            let dim = 3 * n + 1;
            let mut sys = BandedSystem::new(n);
            let mut h = DMatrix::zeros(dim, dim);
            let mut g = DVector::zeros(dim);
            accumulate_random::<1>(&mut rng, &mut sys, &mut h, &mut g, 20 * n);
            accumulate_random::<2>(&mut rng, &mut sys, &mut h, &mut g, 20 * n);
            accumulate_random::<3>(&mut rng, &mut sys, &mut h, &mut g, 20 * n);
            let scale = h.norm();
            let eh = (sys.to_dense() - &h).norm() / scale;
            let eg = (sys.dense_rhs() - &g).norm() / g.norm();
            assert!(eh < 1e-13, "T={n}: H rel err {eh}");
            assert!(eg < 1e-13, "T={n}: rhs rel err {eg}");
            // Stored diagonal blocks stay exactly symmetric.
            for t in 0..n {
                let d = sys.block(t, t);
                assert_eq!(d, d.transpose());
            }
            // The accumulated system is SPD (+ tiny damping) and solves like the dense one.
            let opts = SolveOptions {
                damping: 1e-3,
                mode: DampingMode::Identity,
                fix_alpha: false,
            };
            let mut delta = vec![Vector3::zeros(); n];
            let da = sys.solve_with(&opts, &mut delta).unwrap();
            let want = dense_solve(&sys, &opts).unwrap();
            let e = rel_err(&flatten(&delta, da), &want);
            assert!(e < 1e-9, "T={n}: solve rel err {e}");
        }
    }

    #[test]
    fn predicted_decrease_matches_dense() {
        let sys = random_spd(8, true, 77);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let delta: Vec<Vector3<f64>> = (0..8).map(|_| rand_v3(&mut rng)).collect();
        let da = 0.37;
        let x = flatten(&delta, da);
        let want = sys.dense_rhs().dot(&x) - 0.5 * (x.transpose() * sys.to_dense() * &x)[0];
        let got = sys.predicted_decrease(&delta, da);
        assert!((got - want).abs() < 1e-12 * want.abs().max(1.0));
        // The undamped GN step maximises the model decrease: rhsᵀx/2.
        let mut step = vec![Vector3::zeros(); 8];
        let da = sys.solve(0.0, &mut step).unwrap();
        let pd = sys.predicted_decrease(&step, da);
        let half = 0.5 * sys.dense_rhs().dot(&flatten(&step, da));
        assert!((pd - half).abs() < 1e-9 * half.abs());
    }

    /// A realistic T = 300 system: data term per frame, velocity and acceleration
    /// smoothness, α coupling. Prints the solve and accumulation timings.
    #[test]
    fn timing_t300() {
        let n = 300;
        let mut rng = ChaCha8Rng::seed_from_u64(300);
        let mut sys = BandedSystem::new(n);
        let mut build = || {
            sys.clear();
            for t in 0..n {
                let j = rand_m3(&mut rng);
                let a = rand_v3(&mut rng);
                sys.add_residual_jacobian(&[(t, j)], Some(&a), &rand_v3(&mut rng), 1.0);
                if t + 1 < n {
                    let jv = [(t, -Matrix3::identity()), (t + 1, Matrix3::identity())];
                    sys.add_residual_jacobian(&jv, None, &rand_v3(&mut rng), 10.0);
                }
                if t + 2 < n {
                    let ja = [
                        (t, Matrix3::identity()),
                        (t + 1, Matrix3::identity() * -2.0),
                        (t + 2, Matrix3::identity()),
                    ];
                    sys.add_residual_jacobian(&ja, None, &rand_v3(&mut rng), 100.0);
                }
            }
            sys.clone()
        };
        let sys = build();
        let mut delta = vec![Vector3::zeros(); n];
        let opts = SolveOptions {
            damping: 1e-4,
            ..SolveOptions::default()
        };
        let da = sys.solve_with(&opts, &mut delta).unwrap();
        let want = dense_solve(&sys, &opts).unwrap();
        let e = rel_err(&flatten(&delta, da), &want);
        assert!(e < 1e-9, "T=300 rel err {e}");

        let iters = 2000;
        let start = Instant::now();
        for _ in 0..iters {
            let r = black_box(&sys).solve_with(black_box(&opts), &mut delta);
            black_box(r);
        }
        let solve_us = start.elapsed().as_secs_f64() / iters as f64 * 1e6;

        let fixed = SolveOptions {
            fix_alpha: true,
            ..opts
        };
        let start = Instant::now();
        for _ in 0..iters {
            let r = black_box(&sys).solve_with(black_box(&fixed), &mut delta);
            black_box(r);
        }
        let solve_fixed_us = start.elapsed().as_secs_f64() / iters as f64 * 1e6;

        // Accumulation: 3-row residual, one frame, with α.
        let calls = 1_000_000usize;
        let jacs: Vec<(Matrix3<f64>, Vector3<f64>, Vector3<f64>)> = (0..64)
            .map(|_| (rand_m3(&mut rng), rand_v3(&mut rng), rand_v3(&mut rng)))
            .collect();
        let mut acc = BandedSystem::new(n);
        let start = Instant::now();
        for i in 0..calls {
            let (j, a, r) = &jacs[i % 64];
            acc.add_residual_jacobian(&[(i % n, *j)], Some(a), r, 1.0);
        }
        black_box(&acc);
        let one_ns = start.elapsed().as_secs_f64() / calls as f64 * 1e9;
        let start = Instant::now();
        for i in 0..calls {
            let (j, _, r) = &jacs[i % 64];
            acc.add_residual_jacobian(&[(i % n, *j)], None, r, 1.0);
        }
        black_box(&acc);
        let one_na_ns = start.elapsed().as_secs_f64() / calls as f64 * 1e9;
        let start = Instant::now();
        for i in 0..calls {
            let t = i % (n - 2);
            let (j, _, r) = &jacs[i % 64];
            let f = [(t, *j), (t + 1, -2.0 * j), (t + 2, *j)];
            acc.add_residual_jacobian(&f, None, r, 1.0);
        }
        black_box(&acc);
        let three_ns = start.elapsed().as_secs_f64() / calls as f64 * 1e9;

        println!(
            "banded T=300: solve {solve_us:.2} µs (α free), {solve_fixed_us:.2} µs (α fixed); \
             add_residual_jacobian 3-row: 1 frame + α {one_ns:.1} ns, 1 frame {one_na_ns:.1} ns, \
             3 frames {three_ns:.1} ns"
        );
    }
}
