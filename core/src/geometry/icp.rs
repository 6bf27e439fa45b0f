//! Rigid point-to-point ICP.

use nalgebra::{Rotation3, Vector3};
use rayon::prelude::*;

use super::nn::PointIndex;
use super::similarity::{Similarity, umeyama};

/// Settings of [`icp_point_to_point`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IcpOptions {
    /// Upper bound on the iterations.
    pub max_iterations: usize,
    /// Pairs farther apart than this (m) are not used (partial overlap, outliers).
    pub max_correspondence_m: f64,
    /// The source is subsampled (every k-th point) to at most this many points.
    pub max_source_points: usize,
    /// Converged when one step moves the source by less than this translation (m) …
    pub translation_tol_m: f64,
    /// … and less than this rotation angle (rad).
    pub rotation_tol_rad: f64,
}

impl Default for IcpOptions {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            max_correspondence_m: 0.5,
            max_source_points: 20_000,
            translation_tol_m: 1e-6,
            rotation_tol_rad: 1e-6,
        }
    }
}

/// Outcome of [`icp_point_to_point`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IcpResult {
    /// Rigid transform (scale 1) taking the source onto the target.
    pub transform: Similarity,
    /// Iterations run (each: correspondences, then one rigid Umeyama step).
    pub iterations: usize,
    /// Whether the last step was below both tolerances.
    pub converged: bool,
    /// Correspondences used in the last iteration.
    pub correspondences: usize,
    /// RMS distance of those correspondences (m), before the last step was applied.
    pub rms_m: f64,
}

/// Correspondences of the sample under `transform`, with the truncated-quadratic
/// objective `(1/n) Σ min(d², max_d²)` (comparable across transforms, unlike an
/// inlier-only mean).
struct Pairs {
    src: Vec<Vector3<f64>>,
    dst: Vec<Vector3<f64>>,
    objective: f64,
    rms: f64,
}

fn correspond(
    sample: &[Vector3<f64>],
    target: &PointIndex,
    transform: &Similarity,
    max_d: f64,
) -> Pairs {
    // (moved source point, its nearest target point, distance)
    type Found = Option<(Vector3<f64>, Vector3<f64>, f64)>;
    let found: Vec<Found> = sample
        .par_iter()
        .map(|p| {
            let moved = transform.apply(p);
            let (q, n) = target.nearest_point(&moved)?;
            Some((moved, q, n.distance))
        })
        .collect();
    let mut pairs = Pairs {
        src: Vec::with_capacity(found.len()),
        dst: Vec::with_capacity(found.len()),
        objective: 0.0,
        rms: f64::NAN,
    };
    let mut inlier_sq = 0.0;
    for (moved, q, d) in found.into_iter().flatten() {
        if d <= max_d {
            pairs.src.push(moved);
            pairs.dst.push(q);
            inlier_sq += d * d;
            pairs.objective += d * d;
        } else {
            pairs.objective += max_d * max_d;
        }
    }
    pairs.objective /= sample.len().max(1) as f64;
    if !pairs.src.is_empty() {
        pairs.rms = (inlier_sq / pairs.src.len() as f64).sqrt();
    }
    pairs
}

/// Steps whose 6-D directions are within this angle count as "sliding the same way".
const ACCEL_MAX_ANGLE_RAD: f64 = 10.0 * std::f64::consts::PI / 180.0;
/// First extrapolation factor, and its cap.
const ACCEL_START: f64 = 4.0;
const ACCEL_MAX: f64 = 64.0;

/// Rigid point-to-point ICP of `source` onto the indexed `target`, starting from
/// `initial` (its scale is ignored): each iteration pairs every (subsampled) source
/// point with its nearest target point, drops pairs farther than
/// `max_correspondence_m`, and composes the rigid Umeyama fit of the pairs onto the
/// current transform. It stops at `max_iterations`, when a step is below both
/// tolerances, or when fewer than 3 usable (non-collinear) pairs remain; the transform
/// reached so far is returned (`initial` when no step could be made).
///
/// Point-to-point ICP slides slowly along planes, so consecutive steps that point the
/// same way (within 10°, as a 6-vector of rotation × source radius and translation of the
/// source centroid) are extrapolated (×4, doubling up to ×64), in the spirit of Besl and
/// McKay's accelerated ICP. An extrapolated transform is kept only if it lowers the
/// truncated-quadratic objective `(1/n) Σ min(d², max_d²)` below the previous
/// iteration's; otherwise the plain step is taken. The objective therefore never
/// increases from one iteration to the next.
///
/// ICP is local: it refines a transform that is already close (within roughly the
/// correspondence distance and well under the scene's feature size).
pub fn icp_point_to_point(
    source: &[Vector3<f64>],
    target: &PointIndex,
    initial: Similarity,
    options: &IcpOptions,
) -> IcpResult {
    let finite: Vec<Vector3<f64>> = source
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .copied()
        .collect();
    let cap = options.max_source_points.max(1);
    let stride = finite.len().div_ceil(cap).max(1);
    let sample: Vec<Vector3<f64>> = finite.iter().step_by(stride).copied().collect();

    let mut result = IcpResult {
        transform: Similarity {
            scale: 1.0,
            ..initial
        },
        iterations: 0,
        converged: false,
        correspondences: 0,
        rms_m: f64::NAN,
    };
    if target.is_empty() || sample.is_empty() {
        return result;
    }
    let max_d = options.max_correspondence_m;
    let mut previous_objective = f64::INFINITY;
    // When `result.transform` is an extrapolated guess: the plain transform to fall
    // back to.
    let mut fallback: Option<Similarity> = None;
    let mut last_direction: Option<[f64; 6]> = None;
    let mut boost = ACCEL_START;

    for _ in 0..options.max_iterations {
        let mut pairs = correspond(&sample, target, &result.transform, max_d);
        if let Some(plain) = fallback.take() {
            if pairs.objective < previous_objective {
                boost = (boost * 2.0).min(ACCEL_MAX);
            } else {
                result.transform = plain;
                pairs = correspond(&sample, target, &result.transform, max_d);
                boost = ACCEL_START;
                last_direction = None;
            }
        }
        previous_objective = pairs.objective;
        result.iterations += 1;
        result.correspondences = pairs.src.len();
        result.rms_m = pairs.rms;

        let Some(step) = umeyama(&pairs.src, &pairs.dst, false) else {
            break;
        };
        let current = result.transform;
        result.transform = step.compose(&current);
        if step.translation.norm() < options.translation_tol_m
            && step.rotation_angle() < options.rotation_tol_rad
        {
            result.converged = true;
            break;
        }

        // Direction of the step about the centroid of the (moved) source pairs.
        let n = pairs.src.len() as f64;
        let centroid = pairs.src.iter().sum::<Vector3<f64>>() / n;
        let radius = (pairs
            .src
            .iter()
            .map(|p| (p - centroid).norm_squared())
            .sum::<f64>()
            / n)
            .sqrt();
        let axis_angle = Rotation3::from_matrix_unchecked(step.rotation).scaled_axis();
        let slide = step.apply(&centroid) - centroid;
        let w = axis_angle * radius;
        let direction = [w.x, w.y, w.z, slide.x, slide.y, slide.z];
        if let Some(prev) = last_direction
            && angle6(&prev, &direction) < ACCEL_MAX_ANGLE_RAD
        {
            let rotation = *Rotation3::from_scaled_axis(axis_angle * boost).matrix();
            let jump = Similarity::rigid(rotation, centroid - rotation * centroid + slide * boost);
            fallback = Some(result.transform);
            result.transform = jump.compose(&current);
        }
        last_direction = Some(direction);
    }
    if let Some(plain) = fallback {
        // The loop ended on an unverified extrapolation: keep the verified step.
        result.transform = plain;
    }
    result
}

fn angle6(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let na = a.iter().map(|x| x * x).sum::<f64>().sqrt();
    let nb = b.iter().map(|x| x * x).sum::<f64>().sqrt();
    if na == 0.0 || nb == 0.0 {
        return std::f64::consts::PI;
    }
    (dot / (na * nb)).clamp(-1.0, 1.0).acos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Three 0.8 m faces of a box meeting at a corner, sampled uniformly at random
    /// (~1 cm spacing; a regular grid would trap point-to-point ICP in lattice minima).
    fn box_corner(seed: u64, per_face: usize) -> Vec<Vector3<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut pts = Vec::new();
        for _ in 0..per_face {
            let (a, b) = (rng.random_range(0.0..0.8), rng.random_range(0.0..0.8));
            pts.push(Vector3::new(a, b, 0.0));
            let (a, b) = (rng.random_range(0.0..0.8), rng.random_range(0.0..0.8));
            pts.push(Vector3::new(a, 0.0, b));
            let (a, b) = (rng.random_range(0.0..0.8), rng.random_range(0.0..0.8));
            pts.push(Vector3::new(0.0, a, b));
        }
        pts
    }

    #[test]
    fn geometry_icp_recovers_small_rigid_motion() {
        let target = box_corner(1, 6400);
        let index = PointIndex::new(&target);
        let motions = [
            ((0.03, -0.02, 0.05), Vector3::new(0.04, -0.03, 0.05)),
            ((-0.05, 0.04, -0.03), Vector3::new(-0.05, 0.06, 0.02)),
            ((0.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 0.05)),
        ];
        for ((r, p, y), t) in motions {
            let motion = Similarity::rigid(*Rotation3::from_euler_angles(r, p, y).matrix(), t);
            let source: Vec<_> = target.iter().step_by(3).map(|p| motion.apply(p)).collect();
            let res = icp_point_to_point(
                &source,
                &index,
                Similarity::identity(),
                &IcpOptions::default(),
            );
            assert!(res.converged, "{res:?}");
            assert!(res.iterations < 50, "{res:?}");
            let back = res.transform.compose(&motion);
            assert!(back.is_identity(1e-6), "{back:?}");
            assert_eq!(res.transform.scale, 1.0);
        }
    }

    #[test]
    fn geometry_icp_identity_and_empty() {
        let target = box_corner(2, 2000);
        let index = PointIndex::new(&target);
        let r = icp_point_to_point(
            &target,
            &index,
            Similarity::identity(),
            &IcpOptions::default(),
        );
        assert!(r.converged);
        assert!(r.transform.is_identity(1e-12));
        assert!(r.rms_m < 1e-12);

        let empty = PointIndex::new(&[]);
        let r = icp_point_to_point(
            &target,
            &empty,
            Similarity::identity(),
            &IcpOptions::default(),
        );
        assert_eq!(r.iterations, 0);
        assert!(r.transform.is_identity(0.0));
    }
}
