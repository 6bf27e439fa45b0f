//! Similarity transforms and the Umeyama fit.

use nalgebra::{Matrix3, Vector3};

/// A similarity transform `x ↦ s·R·x + t` with `R` a proper rotation (det +1).
///
/// With `scale == 1` it is a rigid transform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    /// Uniform scale `s` (> 0 for any fit [`umeyama`] returns).
    pub scale: f64,
    /// Proper rotation `R`.
    pub rotation: Matrix3<f64>,
    /// Translation `t`.
    pub translation: Vector3<f64>,
}

impl Default for Similarity {
    fn default() -> Self {
        Self::identity()
    }
}

impl Similarity {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            scale: 1.0,
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// `x ↦ scale·rotation·x + translation`.
    pub fn new(scale: f64, rotation: Matrix3<f64>, translation: Vector3<f64>) -> Self {
        Self {
            scale,
            rotation,
            translation,
        }
    }

    /// A rigid transform (scale 1).
    pub fn rigid(rotation: Matrix3<f64>, translation: Vector3<f64>) -> Self {
        Self::new(1.0, rotation, translation)
    }

    /// Applies the transform to a point.
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.scale * (self.rotation * p) + self.translation
    }

    /// Applies the transform to every point.
    pub fn apply_all(&self, points: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        points.iter().map(|p| self.apply(p)).collect()
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Similarity) -> Similarity {
        Similarity {
            scale: self.scale * other.scale,
            rotation: self.rotation * other.rotation,
            translation: self.scale * (self.rotation * other.translation) + self.translation,
        }
    }

    /// The inverse transform; `None` when the scale is zero or not finite.
    pub fn inverse(&self) -> Option<Similarity> {
        if !(self.scale.is_finite() && self.scale != 0.0) {
            return None;
        }
        let inv_scale = 1.0 / self.scale;
        let rt = self.rotation.transpose();
        Some(Similarity {
            scale: inv_scale,
            rotation: rt,
            translation: -(inv_scale * (rt * self.translation)),
        })
    }

    /// Whether the transform is the identity within `tol` (scale, every rotation entry,
    /// every translation component).
    pub fn is_identity(&self, tol: f64) -> bool {
        (self.scale - 1.0).abs() <= tol
            && (self.rotation - Matrix3::identity()).amax() <= tol
            && self.translation.amax() <= tol
    }

    /// Rotation angle of `R` in radians, in `[0, π]`.
    pub fn rotation_angle(&self) -> f64 {
        let c = ((self.rotation.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
        c.acos()
    }
}

/// Relative size of the second singular value of the cross-covariance below which the
/// rotation is considered undetermined (collinear or coincident points).
const RANK_TOL: f64 = 1e-10;

/// Least-squares similarity (`with_scale`) or rigid transform mapping `src` onto `dst`
/// (Umeyama 1991), so that `dst[i] ≈ s·R·src[i] + t`.
///
/// With means `μx` (src) and `μy` (dst), `C = (1/N) Σ (y_i − μy)(x_i − μx)ᵀ = U D Vᵀ`;
/// `S = diag(1, 1, −1)` (the −1 on the smallest singular value) when
/// `det U · det V < 0`, else `I`; `R = U S Vᵀ`; `s = tr(D S) / ((1/N) Σ ‖x_i − μx‖²)`
/// (1 without scale); `t = μy − s R μx`.
///
/// Returns `None` when the slices differ in length, are empty, hold a non-finite
/// coordinate, or the rotation is undetermined: fewer than 3 non-collinear points on
/// either side (the cross-covariance has rank < 2).
pub fn umeyama(src: &[Vector3<f64>], dst: &[Vector3<f64>], with_scale: bool) -> Option<Similarity> {
    let n = src.len();
    if n == 0 || n != dst.len() {
        return None;
    }
    if src
        .iter()
        .chain(dst)
        .any(|p| !p.iter().all(|c| c.is_finite()))
    {
        return None;
    }
    let inv_n = 1.0 / n as f64;
    let mu_x = src.iter().sum::<Vector3<f64>>() * inv_n;
    let mu_y = dst.iter().sum::<Vector3<f64>>() * inv_n;

    let mut cov = Matrix3::<f64>::zeros();
    let mut var_x = 0.0;
    for (x, y) in src.iter().zip(dst) {
        let dx = x - mu_x;
        let dy = y - mu_y;
        cov += dy * dx.transpose();
        var_x += dx.norm_squared();
    }
    cov *= inv_n;
    var_x *= inv_n;
    // Inputs are finite, so the variance is finite and ≥ 0.
    if var_x <= 0.0 {
        return None;
    }

    let svd = cov.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let d = svd.singular_values;

    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| d[b].total_cmp(&d[a]));
    let (largest, second, smallest) = (d[order[0]], d[order[1]], order[2]);
    if !largest.is_finite() || largest <= 0.0 || second <= RANK_TOL * largest {
        return None;
    }

    let mut s = Vector3::new(1.0, 1.0, 1.0);
    if u.determinant() * v_t.determinant() < 0.0 {
        s[smallest] = -1.0;
    }
    let rotation = u * Matrix3::from_diagonal(&s) * v_t;
    let scale = if with_scale {
        d.component_mul(&s).sum() / var_x
    } else {
        1.0
    };
    let translation = mu_y - scale * (rotation * mu_x);
    Some(Similarity {
        scale,
        rotation,
        translation,
    })
}

#[cfg(test)]
#[allow(clippy::expect_used)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_points(rng: &mut ChaCha8Rng, n: usize) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
            })
            .collect()
    }

    fn random_rotation(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
        let axis = Unit::new_normalize(Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ));
        let angle = rng.random_range(-3.0..3.0);
        *Rotation3::from_axis_angle(&axis, angle).matrix()
    }

    fn assert_close(a: &Similarity, b: &Similarity, tol: f64) {
        assert!(
            (a.scale - b.scale).abs() < tol,
            "scale {} vs {}",
            a.scale,
            b.scale
        );
        assert!(
            (a.rotation - b.rotation).amax() < tol,
            "rotation {a:?} vs {b:?}"
        );
        assert!(
            (a.translation - b.translation).amax() < tol,
            "translation {a:?} vs {b:?}"
        );
    }

    #[test]
    fn geometry_umeyama_recovers_random_similarity() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..20 {
            let truth = Similarity::new(
                rng.random_range(0.3..3.0),
                random_rotation(&mut rng),
                Vector3::new(
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-5.0..5.0),
                ),
            );
            let src = random_points(&mut rng, 44);
            let dst = truth.apply_all(&src);
            let fit = umeyama(&src, &dst, true).expect("non-degenerate");
            assert_close(&fit, &truth, 1e-9);
            assert!((fit.rotation.determinant() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn geometry_umeyama_rigid_without_scale() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let truth = Similarity::rigid(random_rotation(&mut rng), Vector3::new(0.4, -2.0, 1.5));
        let src = random_points(&mut rng, 30);
        let dst = truth.apply_all(&src);
        let fit = umeyama(&src, &dst, false).expect("non-degenerate");
        assert_eq!(fit.scale, 1.0);
        assert_close(&fit, &truth, 1e-9);

        // With a scaled target, the rigid fit keeps scale 1 and the right rotation.
        let scaled = Similarity::new(2.0, truth.rotation, truth.translation);
        let dst = scaled.apply_all(&src);
        let fit = umeyama(&src, &dst, false).expect("non-degenerate");
        assert_eq!(fit.scale, 1.0);
        assert!((fit.rotation - truth.rotation).amax() < 1e-9);
    }

    #[test]
    fn geometry_umeyama_reflection_gives_proper_rotation() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let src = random_points(&mut rng, 25);
        // Mirror image: no proper rotation maps src onto dst exactly.
        let dst: Vec<_> = src.iter().map(|p| Vector3::new(p.x, p.y, -p.z)).collect();
        for with_scale in [false, true] {
            let fit = umeyama(&src, &dst, with_scale).expect("non-degenerate");
            assert!((fit.rotation.determinant() - 1.0).abs() < 1e-12);
            assert!((fit.rotation * fit.rotation.transpose() - Matrix3::identity()).amax() < 1e-12);
        }

        // Planar source mirrored across its own plane: the exact answer is the identity.
        let planar: Vec<_> = src.iter().map(|p| Vector3::new(p.x, p.y, 0.0)).collect();
        let fit = umeyama(&planar, &planar, true).expect("planar is fine");
        assert_close(&fit, &Similarity::identity(), 1e-12);
        let mirrored: Vec<_> = planar
            .iter()
            .map(|p| Vector3::new(-p.x, p.y, 0.0))
            .collect();
        let fit = umeyama(&planar, &mirrored, true).expect("planar is fine");
        assert!((fit.rotation.determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn geometry_umeyama_degenerate_inputs() {
        let line: Vec<_> = (0..10)
            .map(|i| Vector3::new(i as f64, 2.0 * i as f64, 0.5))
            .collect();
        assert!(umeyama(&line, &line, true).is_none());
        assert!(umeyama(&line, &line, false).is_none());
        let two = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0)];
        assert!(umeyama(&two, &two, false).is_none());
        assert!(umeyama(&[], &[], true).is_none());
        let tri = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
        ];
        assert!(umeyama(&tri, &tri[..2], true).is_none());
        assert!(umeyama(&tri, &[Vector3::zeros(); 3], true).is_none());
        let mut bad = tri;
        bad[1].y = f64::NAN;
        assert!(umeyama(&bad, &tri, true).is_none());
        assert!(umeyama(&tri, &tri, false).is_some());
    }

    #[test]
    fn geometry_similarity_compose_and_inverse() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let a = Similarity::new(1.7, random_rotation(&mut rng), Vector3::new(1.0, 2.0, 3.0));
        let b = Similarity::new(0.4, random_rotation(&mut rng), Vector3::new(-1.0, 0.5, 0.0));
        let p = Vector3::new(0.3, -0.2, 0.9);
        let ab = a.compose(&b);
        assert!((ab.apply(&p) - a.apply(&b.apply(&p))).amax() < 1e-12);
        let inv = a.inverse().expect("invertible");
        assert!(inv.compose(&a).is_identity(1e-12));
        assert!((inv.apply(&a.apply(&p)) - p).amax() < 1e-12);
        assert!(
            Similarity::new(0.0, a.rotation, a.translation)
                .inverse()
                .is_none()
        );
    }
}
