//! Convex pieces for collision: MuJoCo (like most physics engines) collides every mesh as
//! its convex hull, so a concave terrain polygon must be split into convex parts first.
//!
//! - [`convex_decomposition`]: Hertel–Mehlhorn. Ear-clip the polygon, then walk the
//!   triangulation's diagonals and remove each one whose removal leaves the merged part
//!   convex. Every remaining diagonal is essential at one of its ends (a reflex vertex),
//!   and each reflex vertex keeps at most two, so there are at most `2r + 1` parts for `r`
//!   reflex vertices: at most 4× the optimal count.
//! - [`convex_hull_3d`]: the hull of a point set (incremental), for volumes and checks.

use super::polygon::Polygon2;
use crate::mesh::TriangleMesh;
use nalgebra::{Point3, Vector3};
use std::collections::HashMap;

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// Relative tolerance on the sine of a turn: straight runs (180°) count as convex.
const TURN_EPS: f64 = 1e-9;

/// Whether the ring `idx` (indices into `pts`) is convex and counter-clockwise: no right
/// turn (collinear runs allowed) and one full turn in total.
fn ring_is_convex(pts: &[[f64; 2]], idx: &[usize]) -> bool {
    let n = idx.len();
    if n < 3 {
        return false;
    }
    let mut turning = 0.0;
    for k in 0..n {
        let (a, b, c) = (
            pts[idx[(k + n - 1) % n]],
            pts[idx[k]],
            pts[idx[(k + 1) % n]],
        );
        let (ab, bc) = (dist2(a, b).sqrt(), dist2(b, c).sqrt());
        let s = cross(a, b, c);
        if s < -TURN_EPS * ab * bc {
            return false;
        }
        let dot = (b[0] - a[0]) * (c[0] - b[0]) + (b[1] - a[1]) * (c[1] - b[1]);
        turning += s.atan2(dot);
    }
    // A simple convex ring turns exactly 2π; a self-overlapping "convex-looking" ring
    // (a pentagram) turns 4π or more.
    (turning - std::f64::consts::TAU).abs() < 0.5
}

/// Whether `poly` is convex (either orientation; collinear vertices allowed).
pub fn is_convex(poly: &Polygon2) -> bool {
    let mut p = poly.clone();
    p.make_ccw();
    let idx: Vec<usize> = (0..p.points.len()).collect();
    p.area() > 0.0 && ring_is_convex(&p.points, &idx)
}

/// The ring without repeated consecutive points (and without a repeated closing point),
/// counter-clockwise.
fn cleaned_ccw(poly: &Polygon2) -> Vec<[f64; 2]> {
    let scale = poly
        .points
        .iter()
        .fold(0.0f64, |m, p| m.max(p[0].abs()).max(p[1].abs()))
        .max(1e-300);
    let tol2 = (1e-12 * scale).powi(2);
    let mut pts: Vec<[f64; 2]> = Vec::with_capacity(poly.points.len());
    for p in &poly.points {
        if pts.last().is_none_or(|q| dist2(*q, *p) > tol2) {
            pts.push(*p);
        }
    }
    while pts.len() > 1
        && pts
            .first()
            .zip(pts.last())
            .is_some_and(|(a, b)| dist2(*a, *b) <= tol2)
    {
        pts.pop();
    }
    let mut out = Polygon2::new(pts);
    out.make_ccw();
    out.points
}

/// Joins two CCW parts across their shared diagonal: `a` holds the directed edge `i → j`,
/// `b` holds `j → i`.
fn merge_across(a: &[usize], b: &[usize], i: usize, j: usize) -> Option<Vec<usize>> {
    let (na, nb) = (a.len(), b.len());
    let ka = (0..na).find(|&k| a[k] == i && a[(k + 1) % na] == j)?;
    let kb = (0..nb).find(|&k| b[k] == j && b[(k + 1) % nb] == i)?;
    // a from j round to i, then b from i round to j without its two ends.
    let mut out: Vec<usize> = (0..na).map(|s| a[(ka + 1 + s) % na]).collect();
    out.extend((1..nb - 1).map(|s| b[(kb + 1 + s) % nb]));
    Some(out)
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// Hertel–Mehlhorn convex decomposition of a simple polygon (either orientation).
///
/// Returns counter-clockwise convex parts whose union is the polygon and whose interiors
/// are disjoint (their areas sum to the polygon's); a convex input comes back whole, as one
/// part. At most `2r + 1` parts for `r` reflex vertices (≤ 4× optimal). A degenerate input
/// (fewer than three distinct points, zero area) gives no parts.
pub fn convex_decomposition(poly: &Polygon2) -> Vec<Polygon2> {
    let pts = cleaned_ccw(poly);
    if pts.len() < 3 || Polygon2::new(pts.clone()).area() <= 0.0 {
        return Vec::new();
    }
    let all: Vec<usize> = (0..pts.len()).collect();
    if ring_is_convex(&pts, &all) {
        return vec![Polygon2::new(pts)];
    }
    let tris = Polygon2::new(pts.clone()).triangulate();
    let mut parts: Vec<Vec<usize>> = tris
        .iter()
        .map(|t| t.iter().map(|&i| i as usize).collect())
        .collect();
    let mut alive = vec![true; parts.len()];
    let mut parent: Vec<usize> = (0..parts.len()).collect();

    // Diagonals: edges two triangles share (in opposite directions), in triangulation order.
    let mut edge_tri: HashMap<(usize, usize), usize> = HashMap::new();
    for (t, tri) in parts.iter().enumerate() {
        for k in 0..3 {
            edge_tri.insert((tri[k], tri[(k + 1) % 3]), t);
        }
    }
    let mut diagonals = Vec::new();
    for (ta, tri) in parts.iter().enumerate() {
        for k in 0..3 {
            let (i, j) = (tri[k], tri[(k + 1) % 3]);
            if i < j
                && let Some(&tb) = edge_tri.get(&(j, i))
            {
                diagonals.push((i, j, ta, tb));
            }
        }
    }

    for (i, j, ta, tb) in diagonals {
        let (pa, pb) = (find(&mut parent, ta), find(&mut parent, tb));
        if pa == pb {
            continue;
        }
        let Some(merged) = merge_across(&parts[pa], &parts[pb], i, j) else {
            continue;
        };
        if ring_is_convex(&pts, &merged) {
            parts[pa] = merged;
            parts[pb].clear();
            alive[pb] = false;
            parent[pb] = pa;
        }
    }

    parts
        .into_iter()
        .zip(alive)
        .filter(|(ring, alive)| *alive && ring.len() >= 3)
        .map(|(ring, _)| Polygon2::new(ring.into_iter().map(|i| pts[i]).collect()))
        .filter(|p| p.area() > 0.0)
        .collect()
}

/// Convex hull of a 3D point set as a closed triangle mesh with outward normals (only the
/// hull's vertices are kept, at their exact f64 positions); `None` when the points do not
/// span a volume (fewer than four, or flat). The topology is parry's quickhull (on the
/// points rounded to f32, parry's precision); the vertices are mapped back to the input.
pub fn convex_hull_3d(points: &[Point3<f64>]) -> Option<TriangleMesh> {
    let pts: Vec<Point3<f64>> = points
        .iter()
        .filter(|p| p.coords.iter().all(|x| x.is_finite()))
        .copied()
        .collect();
    if pts.len() < 4 {
        return None;
    }
    let f32s: Vec<parry3d::math::Vector> = pts
        .iter()
        .map(|p| parry3d::math::Vector::new(p.x as f32, p.y as f32, p.z as f32))
        .collect();
    let (verts, tris) = parry3d::transformation::try_convex_hull(&f32s).ok()?;
    if tris.len() < 4 {
        return None;
    }
    // Back to the input points: the hull's vertices are input points (f32-rounded).
    let key = |v: &parry3d::math::Vector| [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
    let mut index = HashMap::new();
    for (i, v) in f32s.iter().enumerate() {
        index.entry(key(v)).or_insert(i);
    }
    let vertices: Vec<Point3<f64>> = verts
        .iter()
        .map(|v| index.get(&key(v)).map(|&i| pts[i]))
        .collect::<Option<_>>()?;
    let mut mesh = TriangleMesh {
        vertices,
        faces: tris,
    };
    if signed_volume(&mesh) < 0.0 {
        for f in &mut mesh.faces {
            f.swap(1, 2);
        }
    }
    // A flat set gives a hull of no volume.
    let (lo, hi) = pts.iter().fold(
        (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
    );
    let scale = (hi - lo).norm();
    if signed_volume(&mesh).abs() <= 1e-10 * scale.powi(3) {
        return None;
    }
    Some(mesh)
}

pub use crate::mesh::signed_volume;

/// Volume of the convex hull of `points` (0 when they span no volume).
pub fn hull_volume(points: &[Point3<f64>]) -> f64 {
    convex_hull_3d(points).map_or(0.0, |m| signed_volume(&m))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reflex_count(p: &Polygon2) -> usize {
        let mut q = p.clone();
        q.make_ccw();
        let n = q.points.len();
        (0..n)
            .filter(|&i| {
                cross(
                    q.points[(i + n - 1) % n],
                    q.points[i],
                    q.points[(i + 1) % n],
                ) < 0.0
            })
            .count()
    }

    /// Parts convex, CCW, areas summing to the polygon's, and every sample point of the
    /// polygon inside exactly one part (no overlap, no gap).
    fn check_decomposition(p: &Polygon2, parts: &[Polygon2]) {
        assert!(!parts.is_empty());
        for part in parts {
            assert!(is_convex(part), "not convex: {part:?}");
            assert!(part.signed_area() > 0.0, "not CCW: {part:?}");
        }
        let total: f64 = parts.iter().map(Polygon2::area).sum();
        assert!(
            (total - p.area()).abs() < 1e-9 * p.area().max(1.0),
            "{total} vs {}",
            p.area()
        );
        assert!(
            parts.len() <= 2 * reflex_count(p) + 1,
            "{} parts for {} reflex",
            parts.len(),
            reflex_count(p)
        );
        let (lo, hi) = p.points.iter().fold(
            ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
            |(lo, hi), q| {
                (
                    [lo[0].min(q[0]), lo[1].min(q[1])],
                    [hi[0].max(q[0]), hi[1].max(q[1])],
                )
            },
        );
        // An irrational-ish offset keeps samples off the edges.
        for i in 0..97 {
            for j in 0..89 {
                let s = [
                    lo[0] + (hi[0] - lo[0]) * (i as f64 + 0.3137) / 97.0,
                    lo[1] + (hi[1] - lo[1]) * (j as f64 + 0.2791) / 89.0,
                ];
                let inside = parts.iter().filter(|q| q.contains(s)).count();
                assert_eq!(inside, usize::from(p.contains(s)), "sample {s:?}");
            }
        }
    }

    #[test]
    fn convex_input_is_one_part() {
        let square = Polygon2::new(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
        assert_eq!(convex_decomposition(&square), vec![square.clone()]);
        // Clockwise, with a collinear vertex: still one part, returned CCW.
        let cw = Polygon2::new(vec![
            [0.0, 0.0],
            [0.0, 1.0],
            [1.0, 1.0],
            [1.0, 0.5],
            [1.0, 0.0],
        ]);
        let parts = convex_decomposition(&cw);
        assert_eq!(parts.len(), 1);
        assert!(parts[0].signed_area() > 0.0 && parts[0].points.len() == 5);
        assert!(convex_decomposition(&Polygon2::new(vec![[0.0, 0.0], [1.0, 0.0]])).is_empty());
    }

    #[test]
    fn l_shape_two_parts() {
        let l = Polygon2::new(vec![
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 1.0],
            [1.0, 1.0],
            [1.0, 2.0],
            [0.0, 2.0],
        ]);
        let parts = convex_decomposition(&l);
        assert_eq!(parts.len(), 2, "{parts:?}");
        check_decomposition(&l, &parts);
    }

    #[test]
    fn comb_and_star_parts_are_convex_and_cover() {
        // A comb: a 10 × 1 spine with five 1 × 3 teeth.
        let mut comb = vec![[0.0, 0.0], [10.0, 0.0]];
        for t in (0..5).rev() {
            let (x0, x1) = (2.0 * t as f64 + 1.0, 2.0 * t as f64 + 2.0);
            comb.extend([[x1, 1.0], [x1, 4.0], [x0, 4.0], [x0, 1.0]]);
        }
        comb.push([0.0, 1.0]);
        let comb = Polygon2::new(comb.into_iter().rev().collect()); // clockwise input
        assert!(comb.is_valid());
        let parts = convex_decomposition(&comb);
        check_decomposition(&comb, &parts);

        // A 7-pointed star (7 reflex vertices).
        let star = Polygon2::new(
            (0..14)
                .map(|k| {
                    let a = k as f64 * std::f64::consts::PI / 7.0;
                    let r = if k % 2 == 0 { 2.0 } else { 0.7 };
                    [r * a.cos() + 5.0, r * a.sin() - 3.0]
                })
                .collect(),
        );
        let parts = convex_decomposition(&star);
        check_decomposition(&star, &parts);

        // A wobbly 40-gon (star-shaped about its centre, many reflex vertices).
        let wobbly = Polygon2::new(
            (0..40)
                .map(|k| {
                    let a = k as f64 * std::f64::consts::TAU / 40.0;
                    let r = 1.0 + 0.35 * (5.0 * a).sin() + 0.2 * (13.0 * a).cos();
                    [r * a.cos(), r * a.sin()]
                })
                .collect(),
        );
        assert!(wobbly.is_valid());
        check_decomposition(&wobbly, &convex_decomposition(&wobbly));
    }

    #[test]
    fn hull_of_a_cube_with_inner_points() {
        let mut pts = Vec::new();
        for i in 0..8 {
            pts.push(Point3::new(
                f64::from(i & 1) + 3.0,
                f64::from((i >> 1) & 1) * 2.0,
                f64::from((i >> 2) & 1) * 0.5,
            ));
        }
        pts.push(Point3::new(3.5, 1.0, 0.25));
        pts.push(Point3::new(3.5, 0.0, 0.25)); // on a face
        let hull = convex_hull_3d(&pts).unwrap();
        assert!((signed_volume(&hull) - 1.0).abs() < 1e-12);
        assert_eq!(hull.vertices.len(), 8);
        let flat: Vec<Point3<f64>> = pts.iter().map(|p| Point3::new(p.x, p.y, 0.0)).collect();
        assert!(convex_hull_3d(&flat).is_none());
        assert_eq!(hull_volume(&flat), 0.0);
    }
}
