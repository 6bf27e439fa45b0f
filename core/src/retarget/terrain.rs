//! The terrain as the robot stage sees it: the exact signed distance (and its gradient) of
//! the exported convex pieces, the same solids `scene.xml` gives MuJoCo.
//!
//! The paper's correction queries "a TSDF of the terrain"; a TSDF samples exactly this
//! function on a grid. The pieces are few (a ground box, a box or two, slabs), so the
//! exact function is as cheap as a grid lookup after an AABB cull, and has no
//! interpolation error at box edges, where the hands and feet of vaults and climbs are.

use crate::geometry::SignedDistance;
use crate::scene::export::ConvexPiece;
use nalgebra::{Point3, Vector3};
use parry3d::math::Vector as PVec;
use parry3d::query::PointQuery;
use parry3d::shape::ConvexPolyhedron;

struct Piece {
    hull: ConvexPolyhedron,
    /// For the ground box and slabs (thin solids under a surface): the surface plane.
    /// Inside them the distance is to that plane, so a deep point is always pushed out
    /// through the surface, never through the bottom of a 20 cm ground box.
    surface: Option<(Vector3<f64>, f64)>,
    /// Outward face planes (n, offset): inside iff n·p − offset ≤ 0 for all.
    planes: Vec<(Vector3<f64>, f64)>,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
}

/// Exact signed distance to a union of convex pieces (> 0 outside).
pub struct TerrainSdf {
    pieces: Vec<Piece>,
    /// Distances beyond this are reported as this (a cull, not an approximation of
    /// anything the solvers use: they only look closer).
    pub far_m: f64,
}

fn pvec(v: &Vector3<f64>) -> PVec {
    PVec::new(v.x as f32, v.y as f32, v.z as f32)
}

impl TerrainSdf {
    /// From the export's convex pieces (degenerate pieces are skipped).
    pub fn new(pieces: &[ConvexPiece]) -> Self {
        let mut out = Vec::new();
        for p in pieces {
            let pts: Vec<PVec> = p.vertices.iter().map(|v| pvec(&v.coords)).collect();
            let Ok((verts, tris)) = parry3d::transformation::try_convex_hull(&pts) else {
                continue;
            };
            let Some(hull) = ConvexPolyhedron::from_convex_hull(&pts) else {
                continue;
            };
            let v64: Vec<Vector3<f64>> = verts
                .iter()
                .map(|v| Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z)))
                .collect();
            let centroid = v64.iter().sum::<Vector3<f64>>() / v64.len().max(1) as f64;
            let mut planes: Vec<(Vector3<f64>, f64)> = Vec::new();
            for t in &tris {
                let [a, b, c] = t.map(|i| v64[i as usize]);
                let Some(mut n) = (b - a).cross(&(c - a)).try_normalize(1e-12) else {
                    continue;
                };
                if n.dot(&(centroid - a)) > 0.0 {
                    n = -n;
                }
                let off = n.dot(&a);
                if !planes
                    .iter()
                    .any(|(m, o)| (m - n).norm() < 1e-6 && (o - off).abs() < 1e-6)
                {
                    planes.push((n, off));
                }
            }
            let lo = p
                .vertices
                .iter()
                .fold(Vector3::repeat(f64::INFINITY), |m, v| m.inf(&v.coords));
            let hi = p
                .vertices
                .iter()
                .fold(Vector3::repeat(f64::NEG_INFINITY), |m, v| m.sup(&v.coords));
            use crate::scene::export::PieceKind;
            let surface = match p.kind {
                PieceKind::GroundBox | PieceKind::Slab => planes
                    .iter()
                    .copied()
                    .max_by(|a, b| a.0.z.total_cmp(&b.0.z)),
                PieceKind::Solid => None,
            };
            out.push(Piece {
                hull,
                surface,
                planes,
                lo,
                hi,
            });
        }
        Self {
            pieces: out,
            far_m: 1.0,
        }
    }

    /// Number of pieces.
    pub fn len(&self) -> usize {
        self.pieces.len()
    }

    /// True when there is no terrain.
    pub fn is_empty(&self) -> bool {
        self.pieces.is_empty()
    }

    /// Signed distance and its gradient (unit; zero when farther than `far_m` from all).
    pub fn distance_and_gradient(&self, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
        let mut best = (self.far_m, Vector3::zeros());
        for piece in &self.pieces {
            // Lower bound: distance to the piece's box.
            let d_box = (piece.lo - p)
                .sup(&(p - piece.hi))
                .sup(&Vector3::zeros())
                .norm();
            if d_box >= best.0 {
                continue;
            }
            let (d, g) = piece_distance(piece, p);
            if d < best.0 {
                best = (d, g);
            }
        }
        best
    }

    /// Signed distance only.
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        self.distance_and_gradient(p).0
    }
}

fn piece_distance(piece: &Piece, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
    // Inside (or on) every face plane: the distance is the nearest face's (exact for a
    // convex solid).
    let mut worst = (f64::NEG_INFINITY, Vector3::z());
    for (n, off) in &piece.planes {
        let s = n.dot(p) - off;
        if s > worst.0 {
            worst = (s, *n);
        }
    }
    if worst.0 <= 0.0 {
        if let Some((n, off)) = piece.surface {
            return (n.dot(p) - off, n);
        }
        return worst;
    }
    // Outside, over a face: the projection onto the worst plane lies in the piece, so the
    // distance is that plane's (exact; the common case above the ground or a box top).
    let foot = p - worst.1 * worst.0;
    if piece
        .planes
        .iter()
        .all(|(n, off)| n.dot(&foot) - off <= 1e-9)
    {
        return worst;
    }
    // Outside, past an edge or corner: GJK projection onto the hull.
    let proj = piece.hull.project_local_point(pvec(p), true);
    let q = Vector3::new(
        f64::from(proj.point.x),
        f64::from(proj.point.y),
        f64::from(proj.point.z),
    );
    let d = p - q;
    let dist = d.norm();
    // Where f32 rounding makes GJK's answer worse than the plane bound, keep the bound.
    if dist < worst.0 || dist < 1e-6 {
        return worst;
    }
    (dist, d / dist)
}

impl SignedDistance for TerrainSdf {
    fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        self.distance(p)
    }
}

/// Surface samples of the terrain mesh within the box `[lo, hi]`, voxel-thinned to
/// `spacing_m` (each voxel keeps the sample nearest its centroid, so samples stay on the
/// surface). Only samples a body can touch are kept: open to the side or above (not the
/// undersides of slabs and of the ground box, not faces buried in another piece).
pub fn surface_samples(
    mesh: &crate::mesh::TriangleMesh,
    sdf: &TerrainSdf,
    lo: &Vector3<f64>,
    hi: &Vector3<f64>,
    spacing_m: f64,
) -> Vec<Point3<f64>> {
    let dense = mesh.sample_surface(spacing_m * 0.5);
    let probes = [
        Vector3::z(),
        Vector3::x(),
        -Vector3::x(),
        Vector3::y(),
        -Vector3::y(),
    ];
    let inside: Vec<Vector3<f64>> = dense
        .into_iter()
        .filter(|p| (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k]))
        .filter(|p| probes.iter().any(|e| sdf.distance(&(p + e * 0.02)) > 0.015))
        .collect();
    thin(&inside, spacing_m)
}

/// The pieces' hulls as one triangle mesh (each piece closed on its own).
pub fn pieces_mesh(pieces: &[ConvexPiece]) -> crate::mesh::TriangleMesh {
    let mut out = crate::mesh::TriangleMesh {
        vertices: Vec::new(),
        faces: Vec::new(),
    };
    for p in pieces {
        let pts: Vec<PVec> = p.vertices.iter().map(|v| pvec(&v.coords)).collect();
        let Ok((verts, tris)) = parry3d::transformation::try_convex_hull(&pts) else {
            continue;
        };
        let base = out.vertices.len() as u32;
        out.vertices.extend(
            verts
                .iter()
                .map(|v| Point3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))),
        );
        out.faces
            .extend(tris.iter().map(|t| [t[0] + base, t[1] + base, t[2] + base]));
    }
    out
}

/// Keeps one point per voxel of `spacing_m`: the one nearest the voxel's centroid.
pub fn thin(points: &[Vector3<f64>], spacing_m: f64) -> Vec<Point3<f64>> {
    use std::collections::BTreeMap;
    let mut cells: BTreeMap<[i64; 3], (Vector3<f64>, usize, Vec<usize>)> = BTreeMap::new();
    for (i, p) in points.iter().enumerate() {
        let key = [0, 1, 2].map(|k| (p[k] / spacing_m).floor() as i64);
        let e = cells
            .entry(key)
            .or_insert((Vector3::zeros(), 0, Vec::new()));
        e.0 += p;
        e.1 += 1;
        e.2.push(i);
    }
    cells
        .values()
        .filter_map(|(sum, n, ids)| {
            let c = sum / *n as f64;
            ids.iter()
                .min_by(|a, b| {
                    (points[**a] - c)
                        .norm_squared()
                        .total_cmp(&(points[**b] - c).norm_squared())
                })
                .map(|i| Point3::from(points[*i]))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::export::PieceKind;

    fn cube(lo: [f64; 3], hi: [f64; 3]) -> ConvexPiece {
        let mut v = Vec::new();
        for &x in &[lo[0], hi[0]] {
            for &y in &[lo[1], hi[1]] {
                for &z in &[lo[2], hi[2]] {
                    v.push(Point3::new(x, y, z));
                }
            }
        }
        ConvexPiece {
            name: "c".into(),
            kind: PieceKind::Solid,
            vertices: v,
        }
    }

    #[test]
    fn box_distances_are_exact_inside_outside_and_at_edges() {
        let sdf = TerrainSdf::new(&[cube([0.0, 0.0, 0.0], [1.0, 1.0, 0.5])]);
        let cases = [
            (Vector3::new(0.5, 0.5, 0.7), 0.2, Vector3::z()),
            (Vector3::new(0.5, 0.5, 0.45), -0.05, Vector3::z()),
            (Vector3::new(0.5, 0.02, 0.25), -0.02, -Vector3::y()),
            // Past the top-front edge: the distance is to the edge.
            (
                Vector3::new(1.3, 0.5, 0.9),
                (0.3f64.powi(2) + 0.4f64.powi(2)).sqrt(),
                Vector3::new(0.6, 0.0, 0.8),
            ),
        ];
        for (p, d, g) in cases {
            let (dd, gg) = sdf.distance_and_gradient(&p);
            assert!((dd - d).abs() < 1e-5, "{p:?}: {dd} vs {d}");
            assert!((gg - g).norm() < 1e-4, "{p:?}: {gg:?} vs {g:?}");
        }
        // Gradient = finite difference of the distance.
        let p = Vector3::new(1.1, 0.3, 0.62);
        let (_, g) = sdf.distance_and_gradient(&p);
        for k in 0..3 {
            let mut e = Vector3::zeros();
            e[k] = 1e-4;
            let fd = (sdf.distance(&(p + e)) - sdf.distance(&(p - e))) / 2e-4;
            assert!((fd - g[k]).abs() < 1e-2, "axis {k}: {fd} vs {}", g[k]);
        }
    }

    #[test]
    fn union_takes_the_nearest_piece_and_thinning_keeps_surface_points() {
        let sdf = TerrainSdf::new(&[
            cube([-5.0, -5.0, -1.0], [5.0, 5.0, 0.0]),
            cube([1.0, -0.5, 0.0], [1.6, 0.5, 0.4]),
        ]);
        assert!((sdf.distance(&Vector3::new(0.0, 0.0, 0.3)) - 0.3).abs() < 1e-6);
        assert!((sdf.distance(&Vector3::new(1.3, 0.0, 0.5)) - 0.1).abs() < 1e-6);
        assert!((sdf.distance(&Vector3::new(0.9, 0.0, 0.2)) - 0.1).abs() < 1e-5);
        let pts: Vec<Vector3<f64>> = (0..100)
            .map(|i| Vector3::new(f64::from(i) * 0.01, 0.0, 0.0))
            .collect();
        let t = thin(&pts, 0.25);
        assert_eq!(t.len(), 4);
        assert!(t.iter().all(|p| p.y == 0.0 && p.z == 0.0));
    }
}
