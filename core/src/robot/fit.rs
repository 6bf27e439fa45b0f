//! Primitive colliders fitted to a collision mesh: capsules (or a sphere) that contain every
//! point of its convex hull, since the retargeter's collision constraints know spheres and
//! capsules only.
//!
//! One capsule: for each candidate axis (the three principal axes of the hull's vertices and
//! the frame's x, y, z) the axis line goes through the centre of the smallest circle that
//! holds the vertices projected across it (so the radius can be as small as that circle), and
//! the radius is chosen (a grid, then golden-section refinement) to minimise the capsule's
//! volume, the segment being the shortest that then holds every vertex; the smallest over the
//! axes wins. Two capsules: the hull is cut by a plane across the winning axis (or the
//! principal one) at 30–70 % of its extent, each part (its hull vertices on that side and
//! where the hull's edges cross the plane) gets its own capsule; the split is kept when the
//! two together cut the single capsule's excess volume over the hull by [`SPLIT_EXCESS_CUT`]. Both cover the whole
//! convex hull, so every vertex and every triangle of the mesh.

use nalgebra::{Matrix3, Point3, Vector2, Vector3};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::Collider;
use crate::mesh::TriangleMesh;
use crate::mesh::signed_volume;

/// Two capsules replace one when they cut its excess volume (over the hull's) by at least
/// this fraction (their volumes summed, overlap counted twice).
pub const SPLIT_EXCESS_CUT: f64 = 0.3;

/// Colliders added to a radius (m), so rounding cannot leave a vertex a hair outside.
const MARGIN_M: f64 = 1e-6;

/// Colliders fitted to a point set, and the figures of the fit.
#[derive(Clone, Debug, PartialEq)]
pub struct ColliderFit {
    pub colliders: Vec<Collider>,
    /// Volume of the points' convex hull, m³ (0 when they span no volume).
    pub hull_volume_m3: f64,
    /// Sum of the colliders' volumes, m³ (overlaps counted twice).
    pub collider_volume_m3: f64,
}

impl Collider {
    /// Signed distance from `p` to the collider's surface (negative inside), same frame.
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        match self {
            Collider::Sphere { center, radius } => (p - center).norm() - radius,
            Collider::Capsule { a, b, radius } => {
                crate::geometry::point_segment_distance(p, a, b) - radius
            }
        }
    }

    /// Volume, m³.
    pub fn volume(&self) -> f64 {
        let ball = |r: f64| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        match self {
            Collider::Sphere { radius, .. } => ball(*radius),
            Collider::Capsule { a, b, radius } => {
                std::f64::consts::PI * radius * radius * (b - a).norm() + ball(*radius)
            }
        }
    }
}

/// Capsules (or a sphere) containing every point of `points` (and so their convex hull);
/// None for no finite point.
pub fn fit_colliders(points: &[Vector3<f64>]) -> Option<ColliderFit> {
    let pts: Vec<Vector3<f64>> = points
        .iter()
        .filter(|p| p.iter().all(|x| x.is_finite()))
        .copied()
        .collect();
    if pts.is_empty() {
        return None;
    }
    let hull = convex_hull(&pts);
    let hull_volume_m3 = hull.as_ref().map_or(0.0, |h| signed_volume(h).abs());
    let (verts, edges): (Vec<Vector3<f64>>, Vec<[usize; 2]>) = match &hull {
        Some(h) => {
            let mut edges: Vec<[usize; 2]> = h
                .faces
                .iter()
                .flat_map(|f| {
                    [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])]
                        .map(|(a, b)| [a.min(b) as usize, a.max(b) as usize])
                })
                .collect();
            edges.sort_unstable();
            edges.dedup();
            (h.vertices.iter().map(|v| v.coords).collect(), edges)
        }
        None => (pts.clone(), Vec::new()),
    };
    let single = best_capsule(&verts)?;
    let mut best = (single.volume(), vec![single.clone()]);
    let mut axes = vec![single.axis];
    for a in principal_axes(&verts) {
        if axes.iter().all(|b| a.dot(b).abs() < 0.99) {
            axes.push(a);
        }
    }
    let excess = |v: f64| v - hull_volume_m3;
    for axis in axes {
        let t: Vec<f64> = verts.iter().map(|v| v.dot(&axis)).collect();
        let (lo, hi) = t
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
                (l.min(x), h.max(x))
            });
        for f in [0.3, 0.4, 0.5, 0.6, 0.7] {
            let cut = lo + f * (hi - lo);
            let mut below: Vec<Vector3<f64>> = Vec::new();
            let mut above: Vec<Vector3<f64>> = Vec::new();
            for (v, &tv) in verts.iter().zip(&t) {
                if tv <= cut {
                    below.push(*v);
                }
                if tv >= cut {
                    above.push(*v);
                }
            }
            for &[i, j] in &edges {
                let (ti, tj) = (t[i], t[j]);
                if (ti - cut) * (tj - cut) < 0.0 {
                    let s = (cut - ti) / (tj - ti);
                    let x = verts[i] + (verts[j] - verts[i]) * s;
                    below.push(x);
                    above.push(x);
                }
            }
            let (Some(a), Some(b)) = (best_capsule(&below), best_capsule(&above)) else {
                continue;
            };
            let v = a.volume() + b.volume();
            if excess(v) < (1.0 - SPLIT_EXCESS_CUT) * excess(single.volume()) && v < best.0 {
                best = (v, vec![a, b]);
            }
        }
    }
    let mut colliders: Vec<Collider> = best.1.iter().map(Fitted::collider).collect();
    // The hull is parry's (f32, with its tolerance): a point it left outside grows the
    // collider nearest to it, so every point given is covered.
    for p in &pts {
        let nearest = colliders
            .iter_mut()
            .map(|c| (c.distance(p), c))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((d, c)) = nearest
            && d > 0.0
        {
            match c {
                Collider::Sphere { radius, .. } | Collider::Capsule { radius, .. } => {
                    *radius += d + MARGIN_M;
                }
            }
        }
    }
    Some(ColliderFit {
        collider_volume_m3: colliders.iter().map(Collider::volume).sum(),
        colliders,
        hull_volume_m3,
    })
}

/// The convex hull of `pts` (parry's quickhull: the in-house incremental hull of
/// `scene::convex` is quadratic and grew without bound on CAD meshes of tens of thousands of
/// nearly coplanar vertices); None when the points span no volume.
fn convex_hull(pts: &[Vector3<f64>]) -> Option<TriangleMesh> {
    let p32: Vec<parry3d::math::Vector> = pts
        .iter()
        .map(|p| parry3d::math::Vector::new(p.x as f32, p.y as f32, p.z as f32))
        .collect();
    let (verts, tris) = parry3d::transformation::try_convex_hull(&p32).ok()?;
    if verts.len() < 4 || tris.is_empty() {
        return None;
    }
    let mesh = TriangleMesh {
        vertices: verts
            .iter()
            .map(|v| Point3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z)))
            .collect(),
        faces: tris,
    };
    (signed_volume(&mesh).abs() > 0.0).then_some(mesh)
}

/// A capsule along `axis`: the segment `a`–`b` (equal for a sphere) and `radius`.
#[derive(Clone, Debug)]
struct Fitted {
    axis: Vector3<f64>,
    a: Vector3<f64>,
    b: Vector3<f64>,
    radius: f64,
}

impl Fitted {
    fn volume(&self) -> f64 {
        self.collider().volume()
    }

    fn collider(&self) -> Collider {
        if (self.b - self.a).norm() == 0.0 {
            Collider::Sphere {
                center: self.a,
                radius: self.radius,
            }
        } else {
            Collider::Capsule {
                a: self.a,
                b: self.b,
                radius: self.radius,
            }
        }
    }
}

/// Unit principal axes of `pts` (eigenvectors of their covariance), largest variance first.
fn principal_axes(pts: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
    if pts.is_empty() {
        return Vec::new();
    }
    let mean = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
    let cov = pts
        .iter()
        .map(|p| (p - mean) * (p - mean).transpose())
        .fold(Matrix3::zeros(), |a, b| a + b);
    let eig = cov.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    order
        .iter()
        .filter_map(|&i| eig.eigenvectors.column(i).into_owned().try_normalize(1e-12))
        .collect()
}

/// The smallest capsule over the candidate axes holding every point of `pts`.
fn best_capsule(pts: &[Vector3<f64>]) -> Option<Fitted> {
    if pts.is_empty() {
        return None;
    }
    let mut axes = principal_axes(pts);
    axes.extend([Vector3::x(), Vector3::y(), Vector3::z()]);
    axes.iter()
        .filter_map(|axis| capsule_along(pts, axis))
        .min_by(|a, b| a.volume().total_cmp(&b.volume()))
}

/// The smallest-volume capsule along `axis` holding `pts`, its axis line through the centre
/// of the smallest circle holding the points projected across the axis.
fn capsule_along(pts: &[Vector3<f64>], axis: &Vector3<f64>) -> Option<Fitted> {
    let d = axis.try_normalize(1e-12)?;
    let u = d
        .cross(&if d.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        })
        .normalize();
    let v = d.cross(&u);
    let across: Vec<Vector2<f64>> = pts
        .iter()
        .map(|p| Vector2::new(p.dot(&u), p.dot(&v)))
        .collect();
    let (centre, r0) = enclosing_circle(&across);
    let t: Vec<f64> = pts.iter().map(|p| p.dot(&d)).collect();
    let r: Vec<f64> = across.iter().map(|q| (q - centre).norm().min(r0)).collect();
    let (tlo, thi) = t
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
            (l.min(x), h.max(x))
        });
    // Segment [s0, s1] along the axis for radius `rad`: every point within `rad` of it.
    let segment = |rad: f64| -> (f64, f64) {
        let (mut s0, mut s1) = (f64::INFINITY, f64::NEG_INFINITY);
        for (ti, ri) in t.iter().zip(&r) {
            let h = (rad * rad - ri * ri).max(0.0).sqrt();
            s0 = s0.min(ti + h);
            s1 = s1.max(ti - h);
        }
        if s0 <= s1 {
            (s0, s1)
        } else {
            let m = 0.5 * (s0 + s1);
            (m, m)
        }
    };
    let volume = |rad: f64| {
        let (s0, s1) = segment(rad);
        std::f64::consts::PI * rad * rad * (s1 - s0)
            + 4.0 / 3.0 * std::f64::consts::PI * rad.powi(3)
    };
    // The radius: beyond r0 + half the extent the capsule is a sphere that only grows.
    let span = 0.5 * (thi - tlo) + 1e-9;
    const GRID: usize = 40;
    let radius_at = |k: f64| r0 + span * (k / GRID as f64).powi(2);
    let best_k = (0..=GRID)
        .min_by(|&i, &j| volume(radius_at(i as f64)).total_cmp(&volume(radius_at(j as f64))))
        .unwrap_or(0);
    let (mut lo, mut hi) = (
        radius_at(best_k.saturating_sub(1) as f64),
        radius_at((best_k + 1).min(GRID) as f64),
    );
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..40 {
        let (x1, x2) = (hi - phi * (hi - lo), lo + phi * (hi - lo));
        if volume(x1) <= volume(x2) {
            hi = x2;
        } else {
            lo = x1;
        }
    }
    let mut rad = 0.5 * (lo + hi);
    if volume(radius_at(best_k as f64)) < volume(rad) {
        rad = radius_at(best_k as f64);
    }
    let (s0, s1) = segment(rad);
    let base = u * centre.x + v * centre.y;
    Some(Fitted {
        axis: d,
        a: base + d * s0,
        b: base + d * s1,
        radius: rad + MARGIN_M,
    })
}

/// The smallest circle holding `pts` (Welzl's algorithm, iteratively, on a seeded shuffle):
/// its centre and radius.
fn enclosing_circle(pts: &[Vector2<f64>]) -> (Vector2<f64>, f64) {
    let mut p: Vec<Vector2<f64>> = pts.to_vec();
    p.shuffle(&mut ChaCha8Rng::seed_from_u64(17));
    let inside =
        |c: &Vector2<f64>, r: f64, q: &Vector2<f64>| (q - c).norm() <= r * (1.0 + 1e-12) + 1e-15;
    let Some(&first) = p.first() else {
        return (Vector2::zeros(), 0.0);
    };
    let (mut c, mut r) = (first, 0.0);
    for (i, &pi) in p.iter().enumerate().skip(1) {
        if inside(&c, r, &pi) {
            continue;
        }
        (c, r) = (pi, 0.0);
        for (j, &pj) in p[..i].iter().enumerate() {
            if inside(&c, r, &pj) {
                continue;
            }
            c = 0.5 * (pi + pj);
            r = (pi - c).norm();
            for &pk in &p[..j] {
                if inside(&c, r, &pk) {
                    continue;
                }
                (c, r) = circumcircle(&pi, &pj, &pk);
            }
        }
    }
    // Exact radius over every point (the tolerance above must not lose a point).
    let r = p.iter().map(|q| (q - c).norm()).fold(0.0, f64::max);
    (c, r)
}

/// Circle through three points (for collinear ones: the circle on the farthest pair).
fn circumcircle(a: &Vector2<f64>, b: &Vector2<f64>, c: &Vector2<f64>) -> (Vector2<f64>, f64) {
    let (ab, ac) = (b - a, c - a);
    let den = 2.0 * (ab.x * ac.y - ab.y * ac.x);
    if den.abs() < 1e-18 {
        let pairs = [(a, b), (a, c), (b, c)];
        let (p, q) = pairs
            .iter()
            .max_by(|x, y| (x.0 - x.1).norm().total_cmp(&(y.0 - y.1).norm()))
            .copied()
            .unwrap_or((a, b));
        let m = 0.5 * (p + q);
        return (m, (p - m).norm());
    }
    let (b2, c2) = (ab.norm_squared(), ac.norm_squared());
    let o = Vector2::new(ac.y * b2 - ab.y * c2, ab.x * c2 - ac.x * b2) / den;
    (a + o, o.norm())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn covered(fit: &ColliderFit, pts: &[Vector3<f64>]) -> f64 {
        pts.iter()
            .map(|p| {
                fit.colliders
                    .iter()
                    .map(|c| c.distance(p))
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(f64::NEG_INFINITY, f64::max)
    }

    #[test]
    fn enclosing_circle_of_a_square_and_collinear_points() {
        let sq = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0), (1.0, 1.0)]
            .map(|(x, y)| Vector2::new(x, y));
        let (c, r) = enclosing_circle(&sq);
        assert!((c - Vector2::new(1.0, 1.0)).norm() < 1e-12 && (r - 2f64.sqrt()).abs() < 1e-12);
        let line = [0.0, 3.0, 1.0, 2.0].map(|x| Vector2::new(x, 0.0));
        let (c, r) = enclosing_circle(&line);
        assert!((c.x - 1.5).abs() < 1e-12 && (r - 1.5).abs() < 1e-12);
    }

    /// A cylinder (radius 3 cm, 40 cm long, 32 sides) gets one capsule round it: every
    /// vertex inside, radius the cylinder's, volume within the two end caps of the hull's.
    #[test]
    fn a_cylinder_gets_one_tight_capsule() {
        let mut pts = Vec::new();
        for k in 0..32 {
            let a = f64::from(k) / 32.0 * std::f64::consts::TAU;
            for z in [-0.2, 0.2] {
                // tilted: along (1, 1, 1)
                let p = Vector3::new(0.03 * a.cos(), 0.03 * a.sin(), z);
                let rot = nalgebra::UnitQuaternion::rotation_between(
                    &Vector3::z(),
                    &Vector3::new(1.0, 1.0, 1.0),
                )
                .unwrap();
                pts.push(rot * p + Vector3::new(0.1, 0.0, 0.5));
            }
        }
        let fit = fit_colliders(&pts).unwrap();
        assert!(covered(&fit, &pts) <= 1e-6, "{}", covered(&fit, &pts));
        let [Collider::Capsule { a, b, radius }] = fit.colliders[..] else {
            panic!("{:?}", fit.colliders);
        };
        assert!((radius - 0.03).abs() < 1e-4, "{radius}");
        assert!(((a - b).norm() - 0.4).abs() < 0.01, "{}", (a - b).norm());
        let ratio = fit.collider_volume_m3 / fit.hull_volume_m3;
        println!("cylinder: ratio {ratio:.3}");
        assert!(ratio > 1.0 && ratio < 1.15, "{ratio}");
    }

    /// A box 30 × 10 × 6 cm: covered; one capsule costs well over the box, an L-shaped
    /// pair of boxes gets two capsules, each far smaller than one round both.
    #[test]
    fn boxes_are_covered_and_an_l_splits_in_two() {
        let corners = |lo: Vector3<f64>, hi: Vector3<f64>| {
            let mut v = Vec::new();
            for i in 0..8 {
                v.push(Vector3::new(
                    if i & 1 == 0 { lo.x } else { hi.x },
                    if i & 2 == 0 { lo.y } else { hi.y },
                    if i & 4 == 0 { lo.z } else { hi.z },
                ));
            }
            v
        };
        let bx = corners(
            Vector3::new(-0.15, -0.05, -0.03),
            Vector3::new(0.15, 0.05, 0.03),
        );
        let fit = fit_colliders(&bx).unwrap();
        assert!(covered(&fit, &bx) <= 1e-6);
        assert!((fit.hull_volume_m3 - 0.3 * 0.1 * 0.06).abs() < 1e-9);
        let ratio = fit.collider_volume_m3 / fit.hull_volume_m3;
        println!("box: {} colliders, ratio {ratio:.3}", fit.colliders.len());
        assert!(ratio < 3.5, "{ratio}");
        // an elongated thin-tipped cone (a shin-like shape): two capsules beat one
        let mut cone = Vec::new();
        for k in 0..24 {
            let a = f64::from(k) / 24.0 * std::f64::consts::TAU;
            cone.push(Vector3::new(0.06 * a.cos(), 0.06 * a.sin(), 0.0));
            cone.push(Vector3::new(0.01 * a.cos(), 0.01 * a.sin(), 0.4));
        }
        let fit = fit_colliders(&cone).unwrap();
        assert!(covered(&fit, &cone) <= 1e-6);
        let one = best_capsule(&cone).unwrap().volume();
        println!(
            "cone: {} colliders, {:.5} m³ vs one capsule {one:.5} m³, hull {:.5} m³",
            fit.colliders.len(),
            fit.collider_volume_m3,
            fit.hull_volume_m3
        );
        assert_eq!(fit.colliders.len(), 2);
        assert!(
            fit.collider_volume_m3 - fit.hull_volume_m3
                < (1.0 - SPLIT_EXCESS_CUT) * (one - fit.hull_volume_m3)
        );
        // the whole hull is covered, not only its vertices: points on its side faces
        // (between neighbouring generators), at every height the cut may pass
        for k in 0..24 {
            for s in [0.1, 0.3, 0.45, 0.5, 0.55, 0.7, 0.9] {
                let g = |k: usize| cone[2 * (k % 24)] * (1.0 - s) + cone[2 * (k % 24) + 1] * s;
                for w in [0.0, 0.5] {
                    let p = g(k) * (1.0 - w) + g(k + 1) * w;
                    assert!(covered(&fit, &[p]) <= 1e-6, "{p}");
                }
            }
        }
    }

    #[test]
    fn degenerate_inputs() {
        assert!(fit_colliders(&[]).is_none());
        let one = fit_colliders(&[Vector3::new(1.0, 2.0, 3.0)]).unwrap();
        assert!(matches!(one.colliders[..], [Collider::Sphere { .. }]));
        // flat points: no hull volume, still covered
        let flat: Vec<Vector3<f64>> = (0..10)
            .map(|i| Vector3::new(f64::from(i) * 0.01, f64::from(i % 3) * 0.01, 0.0))
            .collect();
        let fit = fit_colliders(&flat).unwrap();
        assert_eq!(fit.hull_volume_m3, 0.0);
        assert!(covered(&fit, &flat) <= 1e-6);
    }
}
