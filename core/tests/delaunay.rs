//! Property tests of `geometry::delaunay`: every check is exact (robust predicates) or against
//! an independent convex hull (parry3d), and `checker_rejects_broken_triangulations` shows the
//! checker can fail.

#![allow(clippy::unwrap_used, reason = "tests")]

use meshmimic_core::geometry::{Tetrahedralization, delaunay_3d, interaction_adjacency};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{HashMap, HashSet};

fn c3(p: &Point3<f64>) -> robust::Coord3D<f64> {
    robust::Coord3D {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

/// Exact, > 0 for positive signed volume.
fn orient(a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>, d: &Point3<f64>) -> f64 {
    -robust::orient3d(c3(a), c3(b), c3(c), c3(d))
}

fn volume(p: &[Point3<f64>], t: &[u32; 4]) -> f64 {
    let [a, b, c, d] = t.map(|i| p[i as usize]);
    (b - a).dot(&(c - a).cross(&(d - a))) / 6.0
}

/// Random points with f32-representable coordinates (so parry's f32 hull sees them exactly).
fn random_points(n: usize, seed: u64) -> Vec<Point3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let mut c = || f64::from(rng.random_range(-1.0f32..1.0));
            Point3::new(c(), c(), c())
        })
        .collect()
}

/// Convex-hull volume from parry3d's hull (f32 input must be exact: coordinates f32-representable).
fn hull_volume(points: &[Point3<f64>]) -> f64 {
    let v: Vec<parry3d::math::Vector> = points
        .iter()
        .map(|p| parry3d::math::Vector::new(p.x as f32, p.y as f32, p.z as f32))
        .collect();
    let (verts, faces) = parry3d::transformation::try_convex_hull(&v).unwrap();
    let o = verts[0];
    let o = Point3::new(f64::from(o.x), f64::from(o.y), f64::from(o.z));
    let vol: f64 = faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| {
                let q = verts[i as usize];
                Point3::new(f64::from(q.x), f64::from(q.y), f64::from(q.z))
            });
            (a - o).dot(&(b - o).cross(&(c - o))) / 6.0
        })
        .sum();
    vol.abs()
}

/// Full validity check of a Delaunay tetrahedralisation of `pts`:
/// indices valid, tets positively oriented (exact, so non-degenerate), no point strictly inside
/// any circumsphere (exact), every face shared by at most two tets lying on opposite sides,
/// every face used once a hull face (no point strictly outside it), the volumes summing to
/// `hull` (if given), and every distinct point a vertex.
fn check(pts: &[Point3<f64>], tri: &Tetrahedralization, hull: Option<f64>) -> Result<(), String> {
    let n = pts.len() as u32;
    let mut faces: HashMap<[u32; 3], Vec<(usize, u32)>> = HashMap::new();
    for (k, t) in tri.tets.iter().enumerate() {
        if t.iter().any(|&i| i >= n) {
            return Err(format!("tet {k} {t:?}: index out of range"));
        }
        let [a, b, c, d] = t.map(|i| &pts[i as usize]);
        if orient(a, b, c, d) <= 0.0 {
            return Err(format!("tet {k} {t:?}: not positively oriented"));
        }
        for (e, q) in pts.iter().enumerate() {
            if t.contains(&(e as u32)) {
                continue;
            }
            // robust wants robust-positive (our negative) orientation: swap c and d.
            if robust::insphere(c3(a), c3(b), c3(d), c3(c), c3(q)) > 0.0 {
                return Err(format!(
                    "tet {k} {t:?}: point {e} strictly inside circumsphere"
                ));
            }
        }
        for skip in 0..4 {
            let mut f: Vec<u32> = (0..4).filter(|&i| i != skip).map(|i| t[i]).collect();
            f.sort_unstable();
            faces
                .entry([f[0], f[1], f[2]])
                .or_default()
                .push((k, t[skip]));
        }
    }
    for (f, users) in &faces {
        let [a, b, c] = f.map(|i| &pts[i as usize]);
        match users.as_slice() {
            [(_, x)] => {
                let s = orient(a, b, c, &pts[*x as usize]);
                if pts.iter().any(|q| orient(a, b, c, q) * s < 0.0) {
                    return Err(format!("face {f:?} used once but not a hull face"));
                }
            }
            [(_, x), (_, y)] => {
                let sx = orient(a, b, c, &pts[*x as usize]);
                let sy = orient(a, b, c, &pts[*y as usize]);
                if sx * sy >= 0.0 {
                    return Err(format!("face {f:?}: both tets on the same side"));
                }
            }
            _ => return Err(format!("face {f:?} shared by {} tets", users.len())),
        }
    }
    if let Some(h) = hull {
        let v: f64 = tri.tets.iter().map(|t| volume(pts, t)).sum();
        if ((v - h) / h).abs() > 1e-9 {
            return Err(format!("volume {v} != hull volume {h}"));
        }
    }
    let used: HashSet<u32> = tri.tets.iter().flatten().copied().collect();
    let mut distinct: HashSet<[u64; 3]> = HashSet::new();
    for (i, p) in pts.iter().enumerate() {
        let key = [p.x, p.y, p.z].map(|c| (c + 0.0).to_bits());
        if distinct.insert(key) && !used.contains(&(i as u32)) {
            return Err(format!("point {i} (first of its position) is no vertex"));
        }
    }
    Ok(())
}

/// Named `delaunay` so that `cargo test -p meshmimic-core delaunay` selects these tests.
mod delaunay {
    use super::*;

    #[test]
    fn random_sets_have_empty_circumspheres() {
        for n in [5, 20, 150] {
            for seed in 0..6 {
                let pts = random_points(n, seed);
                let tri = delaunay_3d(&pts);
                assert!(!tri.tets.is_empty(), "n={n} seed={seed}");
                check(&pts, &tri, None).unwrap_or_else(|e| panic!("n={n} seed={seed}: {e}"));
            }
        }
    }

    #[test]
    fn random_sets_volume_equals_convex_hull() {
        for n in [5, 20, 150, 600] {
            for seed in 10..14 {
                let pts = random_points(n, seed);
                let tri = delaunay_3d(&pts);
                let h = hull_volume(&pts);
                let v: f64 = tri.tets.iter().map(|t| volume(&pts, t)).sum();
                assert!(((v - h) / h).abs() < 1e-9, "n={n} seed={seed}: {v} vs {h}");
            }
        }
    }

    #[test]
    fn random_sets_use_every_point_and_faces_are_manifold() {
        for seed in 20..26 {
            let pts = random_points(150, seed);
            let tri = delaunay_3d(&pts);
            let used: HashSet<u32> = tri.tets.iter().flatten().copied().collect();
            assert_eq!(used.len(), pts.len(), "seed={seed}");
            // Interior faces twice, hull faces once; Euler for a 3-ball: V - E + F - T = 1.
            let mut faces: HashMap<[u32; 3], usize> = HashMap::new();
            for t in &tri.tets {
                for skip in 0..4 {
                    let mut f: Vec<u32> = (0..4).filter(|&i| i != skip).map(|i| t[i]).collect();
                    f.sort_unstable();
                    *faces.entry([f[0], f[1], f[2]]).or_default() += 1;
                }
            }
            assert!(faces.values().all(|&c| c == 1 || c == 2));
            let hull_faces = faces.values().filter(|&&c| c == 1).count();
            assert_eq!(4 * tri.tets.len(), 2 * faces.len() - hull_faces);
            let (v, e, f, t) = (
                pts.len() as i64,
                tri.edges().len() as i64,
                faces.len() as i64,
                tri.tets.len() as i64,
            );
            assert_eq!(v - e + f - t, 1, "seed={seed}");
            check(&pts, &tri, Some(hull_volume(&pts))).unwrap();
        }
    }

    #[test]
    fn larger_random_set_is_valid() {
        let pts = random_points(1500, 99);
        let tri = delaunay_3d(&pts);
        check(&pts, &tri, Some(hull_volume(&pts))).unwrap();
    }

    #[test]
    fn edges_are_unique_sorted_and_match_tets() {
        let pts = random_points(40, 3);
        let tri = delaunay_3d(&pts);
        let e = tri.edges();
        assert!(e.windows(2).all(|w| w[0] < w[1]));
        assert!(e.iter().all(|&(i, j)| i < j));
        let mut want = HashSet::new();
        for t in &tri.tets {
            for i in 0..4 {
                for j in i + 1..4 {
                    want.insert((t[i].min(t[j]), t[i].max(t[j])));
                }
            }
        }
        assert_eq!(e.len(), want.len());
        assert!(e.iter().all(|x| want.contains(x)));
    }

    #[test]
    fn deterministic() {
        let mut pts = random_points(150, 5);
        pts.extend(grid(9, 15, 0.125));
        assert_eq!(delaunay_3d(&pts), delaunay_3d(&pts));
        assert_eq!(interaction_adjacency(&pts), interaction_adjacency(&pts));
    }

    fn grid(nx: usize, ny: usize, s: f64) -> Vec<Point3<f64>> {
        let mut v = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                v.push(Point3::new(i as f64 * s, j as f64 * s, 0.0));
            }
        }
        v
    }

    #[test]
    fn planar_grid_plus_points_above() {
        for seed in 0..4 {
            let mut pts = grid(15, 15, 0.125);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            for _ in 0..15 {
                let mut c = |lo: f32, hi: f32| f64::from(rng.random_range(lo..hi));
                pts.push(Point3::new(c(0.0, 1.75), c(0.0, 1.75), c(0.05, 1.5)));
            }
            // Also with the keypoints first (insertion order and index priority differ).
            for order in 0..2 {
                if order == 1 {
                    pts.rotate_right(15);
                }
                let tri = delaunay_3d(&pts);
                assert!(!tri.tets.is_empty());
                check(&pts, &tri, Some(hull_volume(&pts)))
                    .unwrap_or_else(|e| panic!("seed={seed} order={order}: {e}"));
            }
        }
    }

    #[test]
    fn cube_corners_cospherical() {
        let mut pts = Vec::new();
        for i in 0..8 {
            pts.push(Point3::new(
                f64::from(i & 1),
                f64::from((i >> 1) & 1),
                f64::from((i >> 2) & 1),
            ));
        }
        let tri = delaunay_3d(&pts);
        assert!(
            tri.tets.len() == 5 || tri.tets.len() == 6,
            "{}",
            tri.tets.len()
        );
        check(&pts, &tri, Some(1.0)).unwrap();
    }

    #[test]
    fn integer_lattice_and_cospherical_shell() {
        // 4 x 4 x 4 lattice: ties everywhere, exact volume 27.
        let mut pts = Vec::new();
        for k in 0..4 {
            for j in 0..4 {
                for i in 0..4 {
                    pts.push(Point3::new(f64::from(i), f64::from(j), f64::from(k)));
                }
            }
        }
        let tri = delaunay_3d(&pts);
        check(&pts, &tri, Some(27.0)).unwrap();

        // All integer points on the sphere of radius 5 (x² + y² + z² = 25): every 5 cospherical.
        let mut shell = Vec::new();
        for x in -5i32..=5 {
            for y in -5i32..=5 {
                for z in -5i32..=5 {
                    if x * x + y * y + z * z == 25 {
                        shell.push(Point3::new(f64::from(x), f64::from(y), f64::from(z)));
                    }
                }
            }
        }
        let tri = delaunay_3d(&shell);
        check(&shell, &tri, Some(hull_volume(&shell))).unwrap();
        // Plus the centre and a few lattice points inside.
        shell.extend(
            [[0, 0, 0], [1, 1, 1], [-2, 0, 1], [0, 3, 0]]
                .map(|[x, y, z]| Point3::new(f64::from(x), f64::from(y), f64::from(z))),
        );
        let tri = delaunay_3d(&shell);
        check(&shell, &tri, Some(hull_volume(&shell))).unwrap();
    }

    #[test]
    fn duplicate_points() {
        let mut pts = random_points(30, 7);
        for i in [0, 3, 3, 17, 29] {
            pts.push(pts[i]);
        }
        pts.insert(5, pts[12]);
        // -0.0 and 0.0 are the same point.
        pts.push(Point3::new(0.0, 0.0, 0.0));
        pts.push(Point3::new(-0.0, 0.0, -0.0));
        let tri = delaunay_3d(&pts);
        check(&pts, &tri, Some(hull_volume(&pts))).unwrap();
        let used: HashSet<u32> = tri.tets.iter().flatten().copied().collect();
        assert_eq!(used.len(), 31, "each distinct position exactly once");
        let adj = interaction_adjacency(&pts);
        assert_adjacency_ok(&adj);
        // A duplicate is linked to its representative and shares its neighbours.
        let dup = pts.len() - 1;
        let first = pts.len() - 2;
        assert!(adj[dup].contains(&(first as u32)));
        for &m in &adj[first] {
            if m as usize != dup {
                assert!(adj[dup].contains(&m));
            }
        }
    }

    fn assert_adjacency_ok(adj: &[Vec<u32>]) {
        for (i, l) in adj.iter().enumerate() {
            if adj.len() > 1 {
                assert!(!l.is_empty(), "point {i} has no neighbour");
            }
            assert!(
                l.windows(2).all(|w| w[0] < w[1]),
                "point {i}: not sorted/unique"
            );
            for &j in l {
                assert_ne!(j as usize, i);
                assert!(
                    adj[j as usize].contains(&(i as u32)),
                    "{i}-{j} not symmetric"
                );
            }
        }
    }

    #[test]
    fn adjacency_equals_tetrahedralisation_edges() {
        let pts = random_points(150, 1);
        let adj = interaction_adjacency(&pts);
        assert_adjacency_ok(&adj);
        let mut from_adj = Vec::new();
        for (i, l) in adj.iter().enumerate() {
            for &j in l {
                if (i as u32) < j {
                    from_adj.push((i as u32, j));
                }
            }
        }
        assert_eq!(from_adj, delaunay_3d(&pts).edges());
    }

    #[test]
    fn coplanar_only_gives_no_tets_and_knn_fallback() {
        let pts = grid(15, 15, 0.1);
        assert!(delaunay_3d(&pts).tets.is_empty());
        let adj = interaction_adjacency(&pts);
        assert_eq!(adj.len(), pts.len());
        assert_adjacency_ok(&adj);
        // Every point keeps its own 6 nearest, so at least 6 neighbours.
        assert!(adj.iter().all(|l| l.len() >= 6));
        // Tilted plane, non-axis-aligned.
        let tilted: Vec<_> = (0..50)
            .map(|i| {
                let (u, v) = (f64::from(i % 7), f64::from(i / 7));
                Point3::new(u + v, 2.0 * u - v, 3.0 * u)
            })
            .collect();
        assert!(delaunay_3d(&tilted).tets.is_empty());
        assert_adjacency_ok(&interaction_adjacency(&tilted));
    }

    #[test]
    fn collinear_only_gives_no_tets_and_knn_fallback() {
        let pts: Vec<_> = (0..20)
            .map(|i| Point3::new(f64::from(i), 2.0 * f64::from(i), -f64::from(i)))
            .collect();
        assert!(delaunay_3d(&pts).tets.is_empty());
        let adj = interaction_adjacency(&pts);
        assert_adjacency_ok(&adj);
        // Point 0's 6 nearest are 1..=6.
        assert_eq!(adj[0], vec![1, 2, 3, 4, 5, 6]);
        // All the same point.
        let same = vec![Point3::new(1.0, 2.0, 3.0); 5];
        assert!(delaunay_3d(&same).tets.is_empty());
        assert_adjacency_ok(&interaction_adjacency(&same));
    }

    #[test]
    fn fewer_than_four_points() {
        let all = random_points(3, 0);
        for n in 0..=3 {
            let pts = &all[..n];
            assert!(delaunay_3d(pts).tets.is_empty());
            assert!(delaunay_3d(pts).edges().is_empty());
            let adj = interaction_adjacency(pts);
            assert_eq!(adj.len(), n);
            assert_adjacency_ok(&adj);
        }
    }

    #[test]
    fn non_finite_points_do_not_panic() {
        let mut pts = random_points(20, 4);
        pts.push(Point3::new(f64::NAN, 0.0, 0.0));
        pts.push(Point3::new(0.0, f64::INFINITY, 0.0));
        let tri = delaunay_3d(&pts);
        let finite = &pts[..20];
        check(finite, &tri, Some(hull_volume(finite))).unwrap();
        assert_adjacency_ok(&interaction_adjacency(&pts));
    }

    #[test]
    fn checker_rejects_broken_triangulations() {
        let pts = random_points(20, 8);
        let good = delaunay_3d(&pts);
        let h = hull_volume(&pts);
        check(&pts, &good, Some(h)).unwrap();
        // A flipped tet.
        let mut bad = good.clone();
        bad.tets[0].swap(0, 1);
        assert!(check(&pts, &bad, Some(h)).is_err());
        // A missing tet.
        let mut bad = good.clone();
        bad.tets.pop();
        assert!(check(&pts, &bad, Some(h)).is_err());
        // A non-Delaunay (but valid) triangulation: the 2-3 configuration of a bipyramid where
        // the Delaunay answer is the 3-tet one (or vice versa), built by hand.
        let bp = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.3, 0.3, 1.0),
            Point3::new(0.3, 0.3, -1.0),
        ];
        let d = delaunay_3d(&bp);
        check(&bp, &d, Some(hull_volume(&bp))).unwrap();
        let two = Tetrahedralization {
            tets: vec![[0, 1, 2, 3], [0, 2, 1, 4]],
        };
        let three = Tetrahedralization {
            tets: vec![[0, 1, 4, 3], [1, 2, 4, 3], [2, 0, 4, 3]],
        };
        let ok2 = check(&bp, &two, Some(hull_volume(&bp))).is_ok();
        let ok3 = check(&bp, &three, Some(hull_volume(&bp))).is_ok();
        assert!(
            ok2 != ok3,
            "exactly one of the two triangulations is Delaunay"
        );
        assert_eq!(d.tets.len(), if ok2 { 2 } else { 3 });
    }
}
