//! Terrain export (DESIGN "Export folder"): `terrain.obj` / `terrain.stl` are the polygon
//! primitives triangulated, closed where they bound a solid; `scene.xml` carries the terrain
//! as **convex** pieces, because MuJoCo collides every mesh as its convex hull:
//!
//! - a ground polygon → a box (its outline's bounds + [`GROUND_MARGIN_M`],
//!   [`GROUND_THICKNESS_M`] thick) whose top is the ground plane (z = 0 in the export frame);
//! - a solid whose vertex set is convex → one piece, all its vertices;
//! - a non-convex solid → each convex part of its upward faces, extruded straight down to
//!   the solid's lowest point;
//! - any other open polygon → each convex part, extruded `slab_thickness_m` (5 cm by
//!   default) against its normal: a slab below its surface.
//!
//! Everything is in the export frame (z up, metres).

use super::convex::{convex_decomposition, convex_hull_3d, hull_volume, signed_volume};
use super::polygon::Polygon2;
use super::primitives::{PlanarPolygon, PrimitiveSet, SurfaceKind};
use crate::mesh::TriangleMesh;
use nalgebra::{Point3, Vector3};
use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Thickness of the slab under an open terrain polygon in `scene.xml` (DESIGN: 5 cm).
pub const DEFAULT_SLAB_THICKNESS_M: f64 = 0.05;
/// How far the ground box reaches past the ground polygon's bounds, each side.
pub const GROUND_MARGIN_M: f64 = 0.5;
/// Thickness of the ground box.
pub const GROUND_THICKNESS_M: f64 = 0.2;
/// Vertices closer than this are one vertex in the exported mesh.
pub const WELD_TOLERANCE_M: f64 = 1e-6;
/// Pieces below this volume (slivers) are left out: MuJoCo rejects flat meshes.
pub const MIN_PIECE_VOLUME_M3: f64 = 1e-9;

/// Errors writing export files.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("cannot write {}: {source}", .path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{count} triangles do not fit a binary STL (at most 2^32 − 1): {}", .path.display())]
    TooManyTriangles { path: PathBuf, count: usize },
    /// Data that must not reach the file (a NaN or infinite coordinate, a face index past
    /// the vertices), found before the file is created: `message` names the vertex, face or
    /// piece, what was expected and what was found.
    #[error("{message}: {}", .path.display())]
    Invalid { path: PathBuf, message: String },
}

/// Checks a mesh before it is written to `path`: every vertex finite (and, with
/// `f32_range`, within f32 range: binary STL stores f32), every face index below the
/// vertex count.
pub fn check_mesh(path: &Path, mesh: &TriangleMesh, f32_range: bool) -> Result<(), ExportError> {
    let invalid = |message: String| ExportError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    for (i, v) in mesh.vertices.iter().enumerate() {
        if !v.iter().all(|c| c.is_finite()) {
            return Err(invalid(format!(
                "terrain vertex {i}: expected finite coordinates, found ({}, {}, {})",
                v.x, v.y, v.z
            )));
        }
        if f32_range && !v.iter().all(|&c| (c as f32).is_finite()) {
            return Err(invalid(format!(
                "terrain vertex {i}: expected coordinates within the f32 range of binary STL, \
                 found ({}, {}, {})",
                v.x, v.y, v.z
            )));
        }
    }
    let n = mesh.vertices.len();
    if let Some((f, face)) = mesh
        .faces
        .iter()
        .enumerate()
        .find(|(_, f)| f.iter().any(|&i| i as usize >= n))
    {
        return Err(invalid(format!(
            "terrain face {f}: expected vertex indices < {n} (the vertex count), found {face:?}"
        )));
    }
    Ok(())
}

/// Checks the convex pieces before `scene.xml` is written to `path`: every vertex finite.
pub fn check_pieces(path: &Path, pieces: &[ConvexPiece]) -> Result<(), ExportError> {
    for p in pieces {
        if let Some((i, v)) = p
            .vertices
            .iter()
            .enumerate()
            .find(|(_, v)| !v.iter().all(|c| c.is_finite()))
        {
            return Err(ExportError::Invalid {
                path: path.to_path_buf(),
                message: format!(
                    "terrain piece \"{}\" vertex {i}: expected finite coordinates, found ({}, {}, {})",
                    p.name, v.x, v.y, v.z
                ),
            });
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Mesh utilities

/// Merges vertices closer than `tol` (the first of a cluster is kept) and drops the
/// triangles that collapse.
pub fn weld(mesh: &TriangleMesh, tol: f64) -> TriangleMesh {
    let tol = if tol > 0.0 { tol } else { WELD_TOLERANCE_M };
    let cell = |p: &Point3<f64>| -> [i64; 3] { [p.x, p.y, p.z].map(|c| (c / tol).floor() as i64) };
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    let mut out = TriangleMesh::default();
    let mut remap = Vec::with_capacity(mesh.vertices.len());
    for v in &mesh.vertices {
        let k = cell(v);
        let mut found = None;
        'search: for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let key = [k[0] + dx, k[1] + dy, k[2] + dz];
                    for &i in grid.get(&key).map_or(&[][..], Vec::as_slice) {
                        if (out.vertices[i as usize] - v).norm() <= tol {
                            found = Some(i);
                            break 'search;
                        }
                    }
                }
            }
        }
        let i = found.unwrap_or_else(|| {
            out.vertices.push(*v);
            let i = (out.vertices.len() - 1) as u32;
            grid.entry(k).or_default().push(i);
            i
        });
        remap.push(i);
    }
    out.faces = mesh
        .faces
        .iter()
        .map(|f| f.map(|i| remap[i as usize]))
        .filter(|f| f[0] != f[1] && f[1] != f[2] && f[2] != f[0])
        .collect();
    out
}

fn directed_edges(mesh: &TriangleMesh) -> HashMap<(u32, u32), usize> {
    let mut count = HashMap::new();
    for f in &mesh.faces {
        for k in 0..3 {
            *count.entry((f[k], f[(k + 1) % 3])).or_insert(0) += 1;
        }
    }
    count
}

/// Closed and consistently oriented: every edge is shared by exactly two triangles, which
/// run along it in opposite directions (weld first).
pub fn is_closed(mesh: &TriangleMesh) -> bool {
    let count = directed_edges(mesh);
    !count.is_empty()
        && count
            .iter()
            .all(|(&(a, b), &n)| n == 1 && count.get(&(b, a)) == Some(&1))
}

fn flip(mesh: &mut TriangleMesh) {
    for f in &mut mesh.faces {
        f.swap(1, 2);
    }
}

/// Unit normal of a (possibly non-planar) ring by Newell's method, zero when degenerate.
fn newell_normal(ring: &[Point3<f64>]) -> Vector3<f64> {
    let n = ring.len();
    let mut s = Vector3::zeros();
    for i in 0..n {
        let (a, b) = (ring[i], ring[(i + 1) % n]);
        s += Vector3::new(
            (a.y - b.y) * (a.z + b.z),
            (a.z - b.z) * (a.x + b.x),
            (a.x - b.x) * (a.y + b.y),
        );
    }
    let len = s.norm();
    if len > 0.0 { s / len } else { Vector3::zeros() }
}

/// Two unit axes with `u × v = n`.
fn frame(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = n.cross(&helper).normalize();
    (u, n.cross(&u))
}

/// Triangles of a ring of 3D points, projected on the plane of its Newell normal (so they
/// run with the ring's orientation); `None` when degenerate.
fn triangulate_ring(ring: &[Point3<f64>]) -> Option<Vec<[u32; 3]>> {
    let n = newell_normal(ring);
    if n == Vector3::zeros() {
        return None;
    }
    let (u, v) = frame(&n);
    let o = ring[0];
    let poly = Polygon2::new(
        ring.iter()
            .map(|p| [(p - o).dot(&u), (p - o).dot(&v)])
            .collect(),
    );
    let tris = poly.triangulate();
    let covered: f64 = tris
        .iter()
        .map(|t| Polygon2::new(t.iter().map(|&i| poly.points[i as usize]).collect()).area())
        .sum();
    (!tris.is_empty() && (covered - poly.area()).abs() <= 1e-9 * poly.area().max(1e-12))
        .then_some(tris)
}

/// Closes the holes of an open, consistently oriented mesh: its boundary edges are chained
/// into loops and each loop gets a cap (ear-clipped on its own best-fit plane, on the
/// loop's own vertices, so the result is watertight). `None` when the boundary does not
/// form loops or a loop cannot be triangulated.
fn cap_boundary_loops(mesh: &TriangleMesh) -> Option<TriangleMesh> {
    let count = directed_edges(mesh);
    if count.values().any(|&n| n > 1) {
        return None;
    }
    let mut out_edges: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    let mut degree: HashMap<u32, i64> = HashMap::new();
    for &(a, b) in count.keys() {
        if !count.contains_key(&(b, a)) {
            out_edges.entry(a).or_default().push(b);
            *degree.entry(a).or_insert(0) += 1;
            *degree.entry(b).or_insert(0) -= 1;
        }
    }
    if degree.values().any(|&d| d != 0) {
        return None;
    }
    for outs in out_edges.values_mut() {
        outs.sort_unstable();
    }
    let mut closed = mesh.clone();
    while let Some((&start, _)) = out_edges.iter().find(|(_, outs)| !outs.is_empty()) {
        let mut ring = vec![start];
        let mut cur = start;
        loop {
            let next = out_edges.get_mut(&cur).and_then(Vec::pop)?;
            if next == start {
                break;
            }
            ring.push(next);
            cur = next;
        }
        if ring.len() < 3 {
            return None;
        }
        // The cap runs against the boundary, so its edges pair with the mesh's.
        ring.reverse();
        let pts: Vec<Point3<f64>> = ring.iter().map(|&i| mesh.vertices[i as usize]).collect();
        let tris = triangulate_ring(&pts)?;
        closed
            .faces
            .extend(tris.iter().map(|t| t.map(|k| ring[k as usize])));
    }
    Some(closed)
}

/// `ring` with every point of `candidates` that lies on one of its edges (within `tol`,
/// strictly between the ends) inserted, so faces meeting at a T-junction share vertices.
fn split_edges(ring: &[Point3<f64>], candidates: &[Point3<f64>], tol: f64) -> Vec<Point3<f64>> {
    let n = ring.len();
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let (a, b) = (ring[i], ring[(i + 1) % n]);
        out.push(a);
        let ab = b - a;
        let len = ab.norm();
        if len <= 2.0 * tol {
            continue;
        }
        let dir = ab / len;
        let mut on: Vec<(f64, Point3<f64>)> = candidates
            .iter()
            .filter_map(|c| {
                let t = (c - a).dot(&dir);
                let off = ((c - a) - dir * t).norm();
                (t > tol && t < len - tol && off <= tol).then_some((t, *c))
            })
            .collect();
        on.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut last = f64::NEG_INFINITY;
        for (t, c) in on {
            if t - last > tol {
                out.push(c);
                last = t;
            }
        }
    }
    out
}

fn lowest_z(points: &[Point3<f64>]) -> f64 {
    points.iter().map(|p| p.z).fold(f64::INFINITY, f64::min)
}

/// 2D convex hull (monotone chain), counter-clockwise.
fn hull_2d(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let turn = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut h: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = h.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while h.len() >= start + 2 && turn(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
                h.pop();
            }
            h.push(q);
        }
        h.pop();
    }
    h
}

// ---------------------------------------------------------------------------------------
// Solids

/// The distinct vertices of a solid's faces.
fn solid_vertices(faces: &[&PlanarPolygon]) -> Vec<Point3<f64>> {
    let all = TriangleMesh {
        vertices: faces.iter().flat_map(|f| f.world_outline()).collect(),
        faces: Vec::new(),
    };
    weld(&all, WELD_TOLERANCE_M).vertices
}

/// Every face plane has all the solid's vertices on its inner (non-positive) side.
fn vertex_set_is_convex(faces: &[&PlanarPolygon], vertices: &[Point3<f64>]) -> bool {
    faces.iter().all(|f| {
        vertices
            .iter()
            .all(|p| f.plane_distance(p) <= WELD_TOLERANCE_M)
    })
}

/// A solid's faces as one watertight mesh with outward normals: faces triangulated (T-
/// junctions split), welded, and missing faces (a box standing on the ground without its
/// bottom) capped. Faces that do not meet up (a loose fit) fall back to the hull when the
/// solid is convex, else to the faces plus a flat bottom on the lowest plane (the 2D hull
/// of the open edges' points projected there), which is closed to the eye but not
/// watertight.
fn solid_mesh(faces: &[&PlanarPolygon]) -> TriangleMesh {
    let vertices = solid_vertices(faces);
    let mut raw = TriangleMesh::default();
    for f in faces {
        let ring = split_edges(&f.world_outline(), &vertices, WELD_TOLERANCE_M);
        let outline = Polygon2::new(ring.iter().map(|p| f.to_plane(p)).collect());
        let tris = outline.triangulate();
        raw.append(&TriangleMesh {
            vertices: ring,
            faces: tris,
        });
    }
    let mesh = weld(&raw, WELD_TOLERANCE_M);
    let oriented = |mut m: TriangleMesh| {
        if signed_volume(&m) < 0.0 {
            flip(&mut m);
        }
        m
    };
    if is_closed(&mesh) && signed_volume(&mesh).abs() > MIN_PIECE_VOLUME_M3 {
        return oriented(mesh);
    }
    if let Some(capped) = cap_boundary_loops(&mesh)
        && is_closed(&capped)
        && signed_volume(&capped).abs() > MIN_PIECE_VOLUME_M3
    {
        return oriented(capped);
    }
    if vertex_set_is_convex(faces, &vertices)
        && let Some(hull) = convex_hull_3d(&vertices)
    {
        return hull;
    }
    // Loose faces: add a downward cap under the open edges.
    let count = directed_edges(&mesh);
    let open: Vec<[f64; 2]> = count
        .keys()
        .filter(|(a, b)| !count.contains_key(&(*b, *a)))
        .flat_map(|&(a, b)| [a, b])
        .map(|i| {
            let p = mesh.vertices[i as usize];
            [p.x, p.y]
        })
        .collect();
    let ring = hull_2d(&open);
    let mut out = mesh;
    if ring.len() >= 3 {
        let z = lowest_z(&vertices);
        let base = out.vertices.len() as u32;
        // Clockwise seen from above: the cap faces down.
        out.vertices
            .extend(ring.iter().rev().map(|p| Point3::new(p[0], p[1], z)));
        let k = ring.len() as u32;
        out.faces
            .extend((1..k - 1).map(|i| [base, base + i, base + i + 1]));
    }
    out
}

/// The terrain surface for `terrain.obj` / `terrain.stl`: every polygon triangulated
/// (oriented with its normal), every solid closed (see the module docs), vertices within
/// [`WELD_TOLERANCE_M`] welded so closedness can be checked.
pub fn terrain_mesh(set: &PrimitiveSet) -> TriangleMesh {
    let mut mesh = TriangleMesh::default();
    for p in set.open_polygons() {
        mesh.append(&p.triangulate());
    }
    for s in &set.solids {
        let faces = set.solid_faces(s.id);
        if !faces.is_empty() {
            mesh.append(&solid_mesh(&faces));
        }
    }
    weld(&mesh, WELD_TOLERANCE_M)
}

// ---------------------------------------------------------------------------------------
// Files

/// Writes `mesh` as Wavefront OBJ, `comment` (any number of lines) as `#` lines on top.
/// Refuses (before creating the file) a mesh that [`check_mesh`] rejects.
pub fn write_obj(path: &Path, mesh: &TriangleMesh, comment: &str) -> Result<(), ExportError> {
    check_mesh(path, mesh, false)?;
    std::fs::write(path, mesh.to_obj(comment)).map_err(|source| ExportError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Binary STL: an 80-byte header naming MeshMimic, the triangle count (u32 LE), then per
/// triangle its unit normal and three vertices (f32 LE) and a zero attribute word.
/// `None` beyond u32::MAX triangles.
pub fn stl_bytes(mesh: &TriangleMesh) -> Option<Vec<u8>> {
    let count = u32::try_from(mesh.faces.len()).ok()?;
    let mut out = Vec::with_capacity(84 + 50 * mesh.faces.len());
    // Never starts with "solid" (readers take that for ASCII STL).
    let text = b"MeshMimic Studio terrain, binary STL, metres, z up";
    let mut header = [b' '; 80];
    header[..text.len()].copy_from_slice(text);
    out.extend_from_slice(&header);
    out.extend_from_slice(&count.to_le_bytes());
    for f in &mesh.faces {
        let [a, b, c] = f.map(|i| mesh.vertices[i as usize]);
        let n = (b - a).cross(&(c - a));
        let len = n.norm();
        let n = if len > 0.0 { n / len } else { Vector3::zeros() };
        for x in n
            .iter()
            .chain(a.coords.iter())
            .chain(b.coords.iter())
            .chain(c.coords.iter())
        {
            out.extend_from_slice(&(*x as f32).to_le_bytes());
        }
        out.extend_from_slice(&0u16.to_le_bytes());
    }
    Some(out)
}

/// Writes `mesh` as binary STL (see [`stl_bytes`]); refuses (before creating the file) a
/// mesh that [`check_mesh`] rejects.
pub fn write_stl(path: &Path, mesh: &TriangleMesh) -> Result<(), ExportError> {
    check_mesh(path, mesh, true)?;
    let bytes = stl_bytes(mesh).ok_or_else(|| ExportError::TooManyTriangles {
        path: path.to_path_buf(),
        count: mesh.faces.len(),
    })?;
    std::fs::write(path, bytes).map_err(|source| ExportError::Write {
        path: path.to_path_buf(),
        source,
    })
}

// ---------------------------------------------------------------------------------------
// Convex pieces

/// What a convex piece stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PieceKind {
    /// The ground: a box whose top is the ground plane.
    GroundBox,
    /// A closed solid (whole when convex, else a column under a convex part of its top).
    Solid,
    /// An open polygon's convex part, extruded below its surface.
    Slab,
}

/// A convex collision piece: a point set whose convex hull is the piece (MuJoCo takes the
/// hull of a mesh's vertices).
#[derive(Clone, Debug, PartialEq)]
pub struct ConvexPiece {
    /// Unique name, `terrain_<i>`: the MJCF mesh and geom name.
    pub name: String,
    pub kind: PieceKind,
    pub vertices: Vec<Point3<f64>>,
}

impl ConvexPiece {
    /// Volume of the hull, m³.
    pub fn volume(&self) -> f64 {
        hull_volume(&self.vertices)
    }

    /// Centre and half extents when the vertices are exactly the 8 corners of an
    /// axis-aligned box (then MJCF can use a `box` geom).
    pub fn axis_aligned_box(&self) -> Option<(Point3<f64>, Vector3<f64>)> {
        if self.vertices.len() != 8 {
            return None;
        }
        let (lo, hi) = self.vertices.iter().fold(
            (
                Vector3::repeat(f64::INFINITY),
                Vector3::repeat(f64::NEG_INFINITY),
            ),
            |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
        );
        let tol = 1e-9 * (hi - lo).norm().max(1.0);
        if !(0..3).all(|k| hi[k] - lo[k] > tol) {
            return None;
        }
        let mut corners = [false; 8];
        for p in &self.vertices {
            let mut code = 0;
            for k in 0..3 {
                if (p[k] - hi[k]).abs() <= tol {
                    code |= 1 << k;
                } else if (p[k] - lo[k]).abs() > tol {
                    return None;
                }
            }
            corners[code] = true;
        }
        corners
            .iter()
            .all(|c| *c)
            .then(|| (Point3::from((lo + hi) / 2.0), (hi - lo) / 2.0))
    }
}

/// The ground box under a ground polygon: its outline's xy bounds + margin when it is
/// horizontal (an axis-aligned box with the plane as top), else the in-plane bounds +
/// margin extruded against the normal.
fn ground_box(p: &PlanarPolygon) -> Vec<Point3<f64>> {
    let n = p.normal();
    let world = p.world_outline();
    let mut out = Vec::with_capacity(8);
    if n.x.abs() < 1e-9 && n.y.abs() < 1e-9 {
        let (lo, hi) = world.iter().fold(
            ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
            |(lo, hi), q| {
                (
                    [lo[0].min(q.x), lo[1].min(q.y)],
                    [hi[0].max(q.x), hi[1].max(q.y)],
                )
            },
        );
        let (lo, hi) = (
            lo.map(|c| c - GROUND_MARGIN_M),
            hi.map(|c| c + GROUND_MARGIN_M),
        );
        let top = p.origin.z;
        let bottom = if n.z >= 0.0 {
            top - GROUND_THICKNESS_M
        } else {
            top + GROUND_THICKNESS_M
        };
        for z in [top, bottom] {
            for (x, y) in [
                (lo[0], lo[1]),
                (hi[0], lo[1]),
                (hi[0], hi[1]),
                (lo[0], hi[1]),
            ] {
                out.push(Point3::new(x, y, z));
            }
        }
    } else {
        let (lo, hi) = p.outline.points.iter().fold(
            ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
            |(lo, hi), q| {
                (
                    [lo[0].min(q[0]), lo[1].min(q[1])],
                    [hi[0].max(q[0]), hi[1].max(q[1])],
                )
            },
        );
        let (lo, hi) = (
            lo.map(|c| c - GROUND_MARGIN_M),
            hi.map(|c| c + GROUND_MARGIN_M),
        );
        for depth in [0.0, GROUND_THICKNESS_M] {
            for (a, b) in [
                (lo[0], lo[1]),
                (hi[0], lo[1]),
                (hi[0], hi[1]),
                (lo[0], hi[1]),
            ] {
                out.push(p.to_world([a, b]) - n * depth);
            }
        }
    }
    out
}

/// Each convex part of an open polygon, extruded `thickness` against its normal.
fn slabs(p: &PlanarPolygon, thickness: f64) -> Vec<Vec<Point3<f64>>> {
    let n = p.normal();
    convex_decomposition(&p.outline)
        .iter()
        .map(|part| {
            let top: Vec<Point3<f64>> = part.points.iter().map(|q| p.to_world(*q)).collect();
            let bottom: Vec<Point3<f64>> = top.iter().map(|q| q - n * thickness).collect();
            top.into_iter().chain(bottom).collect()
        })
        .collect()
}

/// Whether a face faces up enough to be a top (≤ 60° from vertical).
fn faces_up(p: &PlanarPolygon) -> bool {
    p.normal().z > 0.5
}

/// Convex pieces for a solid: whole when its vertex set is convex; else columns under the
/// convex parts of its upward faces down to its lowest point; else (no upward face) slabs
/// of its faces.
fn solid_pieces(
    faces: &[&PlanarPolygon],
    slab_thickness_m: f64,
) -> Vec<(PieceKind, Vec<Point3<f64>>)> {
    let vertices = solid_vertices(faces);
    if vertex_set_is_convex(faces, &vertices) && hull_volume(&vertices) > MIN_PIECE_VOLUME_M3 {
        return vec![(PieceKind::Solid, vertices)];
    }
    let z_low = lowest_z(&vertices);
    let mut out = Vec::new();
    for f in faces.iter().filter(|f| faces_up(f)) {
        for part in convex_decomposition(&f.outline) {
            let top: Vec<Point3<f64>> = part.points.iter().map(|q| f.to_world(*q)).collect();
            let mut column = top.clone();
            column.extend(top.iter().map(|q| Point3::new(q.x, q.y, z_low)));
            out.push((PieceKind::Solid, weld_points(&column)));
        }
    }
    if out.is_empty() {
        for f in faces {
            out.extend(
                slabs(f, slab_thickness_m)
                    .into_iter()
                    .map(|v| (PieceKind::Slab, v)),
            );
        }
    }
    out
}

fn weld_points(points: &[Point3<f64>]) -> Vec<Point3<f64>> {
    let m = TriangleMesh {
        vertices: points.to_vec(),
        faces: Vec::new(),
    };
    weld(&m, WELD_TOLERANCE_M).vertices
}

/// The terrain as convex pieces for `scene.xml`, named `terrain_0`, `terrain_1`, … (ground
/// boxes first, then solids, then slabs); see the module docs for the rules. Slivers under
/// [`MIN_PIECE_VOLUME_M3`] are left out. A non-positive or non-finite `slab_thickness_m`
/// means [`DEFAULT_SLAB_THICKNESS_M`].
pub fn convex_pieces(set: &PrimitiveSet, slab_thickness_m: f64) -> Vec<ConvexPiece> {
    let thickness = if slab_thickness_m.is_finite() && slab_thickness_m > 0.0 {
        slab_thickness_m
    } else {
        DEFAULT_SLAB_THICKNESS_M
    };
    let usable =
        |p: &PlanarPolygon| p.outline.is_valid() && p.origin.coords.iter().all(|x| x.is_finite());
    let open: Vec<&PlanarPolygon> = set
        .open_polygons()
        .into_iter()
        .filter(|p| usable(p))
        .collect();

    let mut raw: Vec<(PieceKind, Vec<Point3<f64>>)> = Vec::new();
    for p in open.iter().filter(|p| p.kind == SurfaceKind::Ground) {
        raw.push((PieceKind::GroundBox, ground_box(p)));
    }
    for s in &set.solids {
        let faces: Vec<&PlanarPolygon> = set
            .solid_faces(s.id)
            .into_iter()
            .filter(|p| usable(p))
            .collect();
        if !faces.is_empty() {
            raw.extend(solid_pieces(&faces, thickness));
        }
    }
    for p in open.iter().filter(|p| p.kind != SurfaceKind::Ground) {
        raw.extend(
            slabs(p, thickness)
                .into_iter()
                .map(|v| (PieceKind::Slab, v)),
        );
    }
    raw.into_iter()
        .filter(|(_, v)| hull_volume(v) > MIN_PIECE_VOLUME_M3)
        .enumerate()
        .map(|(i, (kind, vertices))| ConvexPiece {
            name: format!("terrain_{i}"),
            kind,
            vertices,
        })
        .collect()
}

// ---------------------------------------------------------------------------------------
// MJCF

/// MJCF fragments for the terrain: `assets` goes inside `<asset>`, `bodies` inside
/// `<worldbody>` (static geoms, welded to the world).
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct MjcfTerrain {
    pub assets: String,
    pub bodies: String,
}

/// A number for MJCF: at most 6 decimals (µm), no trailing zeros, no `-0`.
fn num(x: f64) -> String {
    let s = format!("{x:.6}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" { "0".to_string() } else { s }
}

fn nums(v: impl IntoIterator<Item = f64>) -> String {
    v.into_iter().map(num).collect::<Vec<_>>().join(" ")
}

fn rgba(kind: PieceKind) -> &'static str {
    match kind {
        PieceKind::GroundBox => "0.55 0.55 0.55 1",
        PieceKind::Solid => "0.66 0.56 0.45 1",
        PieceKind::Slab => "0.45 0.6 0.7 1",
    }
}

/// Contact settings of every terrain geom.
const GEOM_CONTACT: &str = r#"contype="1" conaffinity="1" condim="3" friction="1 0.005 0.0001""#;

/// The pieces as MJCF: an axis-aligned box piece becomes a `box` geom; any other piece a
/// `<mesh>` asset (vertices only: MuJoCo takes their hull) and a `mesh` geom.
pub fn mjcf_terrain(pieces: &[ConvexPiece]) -> MjcfTerrain {
    let mut out = MjcfTerrain::default();
    for p in pieces {
        if let Some((c, h)) = p.axis_aligned_box() {
            let _ = writeln!(
                out.bodies,
                r#"    <geom name="{}" type="box" pos="{}" size="{}" {GEOM_CONTACT} rgba="{}"/>"#,
                p.name,
                nums(c.coords.iter().copied()),
                nums(h.iter().copied()),
                rgba(p.kind)
            );
        } else {
            let _ = writeln!(
                out.assets,
                r#"    <mesh name="{}" vertex="{}"/>"#,
                p.name,
                nums(p.vertices.iter().flat_map(|v| [v.x, v.y, v.z]))
            );
            let _ = writeln!(
                out.bodies,
                r#"    <geom name="{0}" type="mesh" mesh="{0}" {GEOM_CONTACT} rgba="{1}"/>"#,
                p.name,
                rgba(p.kind)
            );
        }
    }
    out
}

/// A complete minimal MJCF holding only the terrain (for tests and inspection).
pub fn scene_xml_terrain_only(pieces: &[ConvexPiece]) -> String {
    let m = mjcf_terrain(pieces);
    format!(
        "<mujoco model=\"meshmimic_terrain\">\n  <asset>\n{}  </asset>\n  <worldbody>\n{}  </worldbody>\n</mujoco>\n",
        m.assets, m.bodies
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::primitives::{PrimitiveEdit, PrimitiveId, SolidId};

    fn l_outline() -> Polygon2 {
        Polygon2::new(vec![
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 1.0],
            [1.0, 1.0],
            [1.0, 2.0],
            [0.0, 2.0],
        ])
    }

    fn horizontal(
        set: &mut PrimitiveSet,
        z: f64,
        outline: Polygon2,
        kind: SurfaceKind,
    ) -> PrimitiveId {
        let id = set.allocate_id();
        let mut p = PlanarPolygon::new(
            id,
            Point3::new(0.0, 0.0, z),
            Vector3::z(),
            Vector3::x(),
            outline,
        );
        p.kind = kind;
        set.insert(p).unwrap();
        id
    }

    /// A face through world `corners` (CCW seen from outside: the normal is their Newell
    /// normal).
    fn face(
        set: &mut PrimitiveSet,
        corners: &[Point3<f64>],
        kind: SurfaceKind,
        solid: Option<SolidId>,
    ) -> PrimitiveId {
        let id = set.allocate_id();
        let n = newell_normal(corners);
        let mut p = PlanarPolygon::new(
            id,
            corners[0],
            n,
            corners[1] - corners[0],
            Polygon2::default(),
        );
        p.outline = Polygon2::new(corners.iter().map(|c| p.to_plane(c)).collect());
        assert!(p.outline.signed_area() > 0.0);
        p.kind = kind;
        p.solid = solid;
        set.insert(p).unwrap();
        id
    }

    /// Top + walls over `ring` (CCW from above) from z = 0 to `h`, no bottom.
    fn open_prism(set: &mut PrimitiveSet, ring: &[[f64; 2]], h: f64) -> SolidId {
        let s = set.allocate_solid();
        let top: Vec<Point3<f64>> = ring.iter().map(|p| Point3::new(p[0], p[1], h)).collect();
        face(set, &top, SurfaceKind::Top, Some(s));
        for i in 0..ring.len() {
            let (a, b) = (ring[i], ring[(i + 1) % ring.len()]);
            let wall = [
                Point3::new(a[0], a[1], 0.0),
                Point3::new(b[0], b[1], 0.0),
                Point3::new(b[0], b[1], h),
                Point3::new(a[0], a[1], h),
            ];
            face(set, &wall, SurfaceKind::Wall, Some(s));
        }
        s
    }

    fn prism_volume(piece: &ConvexPiece) -> f64 {
        // Top ring then bottom ring: area × thickness.
        let k = piece.vertices.len() / 2;
        let top = &piece.vertices[..k];
        let n = newell_normal(top);
        let (u, v) = frame(&n);
        let area = Polygon2::new(
            top.iter()
                .map(|p| [p.coords.dot(&u), p.coords.dot(&v)])
                .collect(),
        )
        .area();
        area * (piece.vertices[0] - piece.vertices[k]).norm()
    }

    #[test]
    fn l_slab_pieces_are_convex_and_hold_the_l_volume() {
        let mut set = PrimitiveSet::new();
        horizontal(&mut set, 0.3, l_outline(), SurfaceKind::Top);
        let pieces = convex_pieces(&set, DEFAULT_SLAB_THICKNESS_M);
        assert_eq!(pieces.len(), 2);
        let mut total = 0.0;
        for p in &pieces {
            assert_eq!(p.kind, PieceKind::Slab);
            assert_eq!(p.vertices.len() % 2, 0);
            // Below the surface, 5 cm thick.
            assert!(
                p.vertices
                    .iter()
                    .all(|v| (v.z - 0.3).abs() < 1e-12 || (v.z - 0.25).abs() < 1e-12)
            );
            let v = prism_volume(p);
            assert!(
                (v - p.volume()).abs() < 1e-12,
                "prism {v} vs hull {}",
                p.volume()
            );
            // Convex: every vertex is on the hull.
            assert_eq!(
                convex_hull_3d(&p.vertices).unwrap().vertices.len(),
                p.vertices.len()
            );
            total += v;
        }
        assert!((total - 3.0 * 0.05).abs() < 1e-12, "{total}");
        assert_eq!(pieces[0].name, "terrain_0");
        assert_eq!(pieces[1].name, "terrain_1");
    }

    #[test]
    fn extruded_box_is_one_solid_piece() {
        let mut set = PrimitiveSet::new();
        let sq = Polygon2::new(vec![[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]);
        let id = horizontal(&mut set, 0.4, sq, SurfaceKind::Top);
        set.apply(&PrimitiveEdit::Extrude { id, depth: 0.4 })
            .unwrap();
        let pieces = convex_pieces(&set, 0.05);
        assert_eq!(pieces.len(), 1);
        assert_eq!(pieces[0].kind, PieceKind::Solid);
        assert_eq!(pieces[0].vertices.len(), 8);
        assert!((pieces[0].volume() - 0.4).abs() < 1e-12);
        let mesh = terrain_mesh(&set);
        assert!(is_closed(&mesh));
        assert_eq!(mesh.vertices.len(), 8);
        assert!((signed_volume(&mesh) - 0.4).abs() < 1e-12);
    }

    #[test]
    fn box_without_bottom_is_closed_on_export() {
        let mut set = PrimitiveSet::new();
        let ring = [[1.0, 2.0], [1.6, 2.0], [1.6, 2.5], [1.0, 2.5]];
        open_prism(&mut set, &ring, 0.4);
        assert!(
            !is_closed(&weld(&set.to_mesh(), WELD_TOLERANCE_M)),
            "the input is open"
        );
        let mesh = terrain_mesh(&set);
        assert!(
            is_closed(&mesh),
            "every edge shared by two faces in opposite directions"
        );
        let vol = signed_volume(&mesh);
        assert!((vol - 0.6 * 0.5 * 0.4).abs() < 1e-12, "{vol}");
        // The cap is the bottom, facing down.
        let extra: Vec<_> = mesh
            .faces
            .iter()
            .filter(|f| f.iter().all(|&i| mesh.vertices[i as usize].z.abs() < 1e-12))
            .collect();
        assert_eq!(extra.len(), 2);
        for f in extra {
            let [a, b, c] = f.map(|i| mesh.vertices[i as usize]);
            assert!((b - a).cross(&(c - a)).z < 0.0);
        }
        // Convex: one piece, its 8 corners.
        let pieces = convex_pieces(&set, 0.05);
        assert_eq!(pieces.len(), 1);
        assert_eq!(
            (pieces[0].kind, pieces[0].vertices.len()),
            (PieceKind::Solid, 8)
        );
        assert!((pieces[0].volume() - 0.12).abs() < 1e-12);

        // Walls only (no top, no bottom): both ends are capped.
        let mut walls = set.clone();
        let top = walls
            .polygons
            .iter()
            .find(|p| p.kind == SurfaceKind::Top)
            .unwrap()
            .id;
        walls.apply(&PrimitiveEdit::Delete { id: top }).unwrap();
        let mesh = terrain_mesh(&walls);
        assert!(is_closed(&mesh));
        assert!((signed_volume(&mesh) - 0.12).abs() < 1e-12);
    }

    #[test]
    fn non_convex_solid_becomes_columns() {
        let mut set = PrimitiveSet::new();
        // An L-shaped block 0.3 high, with a T-junction: the top has an extra vertex on an
        // edge that the walls do not.
        let ring = [
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 1.0],
            [1.0, 1.0],
            [1.0, 2.0],
            [0.0, 2.0],
        ];
        let s = open_prism(&mut set, &ring, 0.3);
        let top = set
            .polygons
            .iter()
            .find(|p| p.kind == SurfaceKind::Top)
            .unwrap()
            .clone();
        let mut pts = top.outline.points.clone();
        pts.insert(1, top.to_plane(&Point3::new(1.0, 0.0, 0.3)));
        set.apply(&PrimitiveEdit::SetOutline {
            id: top.id,
            outline: Polygon2::new(pts),
        })
        .unwrap();
        let mesh = terrain_mesh(&set);
        assert!(is_closed(&mesh));
        assert!((signed_volume(&mesh) - 0.9).abs() < 1e-12);
        let pieces = convex_pieces(&set, 0.05);
        assert!(pieces.len() >= 2 && pieces.iter().all(|p| p.kind == PieceKind::Solid));
        let total: f64 = pieces.iter().map(ConvexPiece::volume).sum();
        assert!((total - 0.9).abs() < 1e-12, "{total}");
        assert!(pieces.iter().all(|p| {
            p.vertices
                .iter()
                .all(|v| v.z.abs() < 1e-12 || (v.z - 0.3).abs() < 1e-12)
        }));
        assert_eq!(set.solid_faces(s).len(), 7);
    }

    #[test]
    fn ground_is_a_box_with_its_top_at_the_plane() {
        let mut set = PrimitiveSet::new();
        horizontal(&mut set, 0.0, l_outline(), SurfaceKind::Ground);
        let pieces = convex_pieces(&set, 0.05);
        assert_eq!(pieces.len(), 1);
        assert_eq!(pieces[0].kind, PieceKind::GroundBox);
        let (c, h) = pieces[0].axis_aligned_box().unwrap();
        assert!((c - Point3::new(1.0, 1.0, -0.1)).norm() < 1e-12, "{c}");
        assert!((h - Vector3::new(1.5, 1.5, 0.1)).norm() < 1e-12, "{h}");
        let xml = mjcf_terrain(&pieces);
        assert!(xml.assets.is_empty());
        assert!(
            xml.bodies
                .contains(r#"type="box" pos="1 1 -0.1" size="1.5 1.5 0.1""#),
            "{}",
            xml.bodies
        );

        // A tilted ground: a mesh box, its top still the plane.
        let mut set = PrimitiveSet::new();
        let id = set.allocate_id();
        let n = Vector3::new(0.1, 0.0, 1.0).normalize();
        let mut p = PlanarPolygon::new(id, Point3::origin(), n, Vector3::x(), l_outline());
        p.kind = SurfaceKind::Ground;
        set.insert(p.clone()).unwrap();
        let pieces = convex_pieces(&set, 0.05);
        assert!(pieces[0].axis_aligned_box().is_none());
        assert!(
            pieces[0]
                .vertices
                .iter()
                .all(|v| p.plane_distance(v) < 1e-12)
        );
        assert!((pieces[0].volume() - 3.0 * 3.0 * GROUND_THICKNESS_M).abs() < 1e-9);
        assert!(
            mjcf_terrain(&pieces)
                .assets
                .contains("<mesh name=\"terrain_0\"")
        );
    }

    fn read_stl(bytes: &[u8]) -> (String, Vec<[[f32; 3]; 4]>) {
        let header = String::from_utf8_lossy(&bytes[..80]).to_string();
        let n = u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as usize;
        assert_eq!(bytes.len(), 84 + 50 * n);
        let f = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
        let tris = (0..n)
            .map(|t| {
                let o = 84 + 50 * t;
                assert_eq!(&bytes[o + 48..o + 50], &[0, 0]);
                std::array::from_fn(|k| std::array::from_fn(|j| f(o + 12 * k + 4 * j)))
            })
            .collect();
        (header, tris)
    }

    #[test]
    fn stl_and_obj_round_trip() {
        let mut set = PrimitiveSet::new();
        open_prism(
            &mut set,
            &[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
            0.5,
        );
        horizontal(
            &mut set,
            0.0,
            Polygon2::new(vec![[-3.0, -3.0], [3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]]),
            SurfaceKind::Ground,
        );
        let mesh = terrain_mesh(&set);
        let dir = tempfile::tempdir().unwrap();
        let stl = dir.path().join("terrain.stl");
        write_stl(&stl, &mesh).unwrap();
        let (header, tris) = read_stl(&std::fs::read(&stl).unwrap());
        assert!(header.starts_with("MeshMimic"));
        assert_eq!(tris.len(), mesh.faces.len());
        for (t, f) in tris.iter().zip(&mesh.faces) {
            let [a, b, c] = f.map(|i| mesh.vertices[i as usize]);
            let n = (b - a).cross(&(c - a)).normalize();
            for k in 0..3 {
                assert!((f64::from(t[0][k]) - n[k]).abs() < 1e-6);
                assert!((f64::from(t[1][k]) - a[k]).abs() < 1e-6);
            }
        }
        let obj = dir.path().join("terrain.obj");
        write_obj(&obj, &mesh, "MeshMimic terrain\nexport frame").unwrap();
        let back = TriangleMesh::read_obj(&obj).unwrap();
        assert_eq!(back.faces, mesh.faces);
        assert!(
            std::fs::read_to_string(&obj)
                .unwrap()
                .starts_with("# MeshMimic terrain\n# export frame\n")
        );

        let missing = dir.path().join("no_such_dir").join("terrain.stl");
        let e = write_stl(&missing, &mesh).unwrap_err().to_string();
        assert!(e.contains("no_such_dir"), "{e}");
    }

    /// The test scene: ground, an L-shaped step (open polygon → slabs), a box solid.
    fn sample_scene() -> PrimitiveSet {
        let mut set = PrimitiveSet::new();
        horizontal(
            &mut set,
            0.0,
            Polygon2::new(vec![[-2.0, -2.0], [4.0, -2.0], [4.0, 4.0], [-2.0, 4.0]]),
            SurfaceKind::Ground,
        );
        horizontal(&mut set, 0.15, l_outline(), SurfaceKind::Top);
        let sq = Polygon2::new(vec![[2.5, 2.5], [3.5, 2.5], [3.5, 3.1], [2.5, 3.1]]);
        let id = horizontal(&mut set, 0.4, sq, SurfaceKind::Top);
        set.apply(&PrimitiveEdit::Extrude { id, depth: 0.4 })
            .unwrap();
        set
    }

    /// Balanced tags, attribute quotes paired.
    fn check_xml(xml: &str) {
        let mut stack: Vec<String> = Vec::new();
        let mut rest = xml;
        while let Some(start) = rest.find('<') {
            let end = rest[start..].find('>').unwrap() + start;
            let tag = &rest[start + 1..end];
            assert_eq!(tag.matches('"').count() % 2, 0, "{tag}");
            let name: String = tag
                .trim_start_matches('/')
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if tag.starts_with('/') {
                assert_eq!(stack.pop().as_deref(), Some(name.as_str()), "closing {tag}");
            } else if !tag.ends_with('/') {
                stack.push(name);
            }
            rest = &rest[end + 1..];
        }
        assert!(stack.is_empty(), "unclosed {stack:?}");
    }

    #[test]
    fn mjcf_is_well_formed() {
        let pieces = convex_pieces(&sample_scene(), 0.05);
        let kinds: Vec<PieceKind> = pieces.iter().map(|p| p.kind).collect();
        assert_eq!(
            kinds,
            [
                PieceKind::GroundBox,
                PieceKind::Solid,
                PieceKind::Slab,
                PieceKind::Slab
            ]
        );
        let xml = scene_xml_terrain_only(&pieces);
        check_xml(&xml);
        assert!(xml.starts_with("<mujoco model=\"meshmimic_terrain\">"));
        // The box solid is axis-aligned: a box geom; the slabs are meshes.
        assert_eq!(xml.matches("type=\"box\"").count(), 2);
        assert_eq!(xml.matches("<mesh ").count(), 2);
        assert_eq!(xml.matches("type=\"mesh\"").count(), 2);
        assert_eq!(xml.matches("friction=\"1 0.005 0.0001\"").count(), 4);
        assert_eq!(num(-0.0000001), "0");
        assert_eq!(num(1.25), "1.25");
        assert_eq!(num(-2.0), "-2");
    }

    /// With MESHMIMIC_MUJOCO=1: MuJoCo (python `mujoco`) loads the terrain-only scene, and
    /// each piece, as a free body of density 1, weighs its hull volume.
    #[test]
    fn mujoco_loads_the_terrain() {
        if std::env::var("MESHMIMIC_MUJOCO").as_deref() != Ok("1") {
            eprintln!("skipped: set MESHMIMIC_MUJOCO=1 (needs python3 with mujoco)");
            return;
        }
        let pieces = convex_pieces(&sample_scene(), 0.05);
        let dir = tempfile::tempdir().unwrap();
        let scene = dir.path().join("scene.xml");
        std::fs::write(&scene, scene_xml_terrain_only(&pieces)).unwrap();
        // Each piece as a mesh in a free body: MuJoCo's mass = its hull volume.
        let mut assets = String::new();
        let mut bodies = String::new();
        for p in &pieces {
            let _ = writeln!(
                assets,
                r#"<mesh name="{}" vertex="{}"/>"#,
                p.name,
                nums(p.vertices.iter().flat_map(|v| [v.x, v.y, v.z]))
            );
            let _ = writeln!(
                bodies,
                r#"<body name="{0}"><freejoint/><geom type="mesh" mesh="{0}" density="1"/></body>"#,
                p.name
            );
        }
        let mass = dir.path().join("mass.xml");
        std::fs::write(
            &mass,
            format!("<mujoco><asset>{assets}</asset><worldbody>{bodies}</worldbody></mujoco>"),
        )
        .unwrap();
        let script = "import sys, mujoco\n\
                      m = mujoco.MjModel.from_xml_path(sys.argv[1])\n\
                      print('geoms', m.ngeom)\n\
                      w = mujoco.MjModel.from_xml_path(sys.argv[2])\n\
                      print(' '.join(repr(float(w.body(i).mass[0])) for i in range(1, w.nbody)))\n";
        let out = std::process::Command::new("python3")
            .args(["-c", script])
            .arg(&scene)
            .arg(&mass)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{}\n{stdout}",
            String::from_utf8_lossy(&out.stderr)
        );
        let mut lines = stdout.lines();
        assert_eq!(
            lines.next(),
            Some(format!("geoms {}", pieces.len()).as_str())
        );
        let masses: Vec<f64> = lines
            .next()
            .unwrap()
            .split_whitespace()
            .map(|s| s.parse().unwrap())
            .collect();
        assert_eq!(masses.len(), pieces.len());
        for (p, m) in pieces.iter().zip(masses) {
            assert!(
                (m - p.volume()).abs() < 1e-6 * p.volume().max(1e-3),
                "{}: mujoco {m} vs {}",
                p.name,
                p.volume()
            );
        }
    }

    /// `terrain.obj` / `terrain.stl` are refused before they are created when a vertex is
    /// not finite (or a face points past the vertices); the error names the file, the
    /// vertex and the value.
    #[test]
    fn terrain_writers_refuse_non_finite_vertices() {
        let dir = tempfile::tempdir().unwrap();
        let mut set = PrimitiveSet::new();
        horizontal(&mut set, 0.3, l_outline(), SurfaceKind::Top);
        let good = terrain_mesh(&set);
        let mut mesh = good.clone();
        mesh.vertices[2].z = f64::NAN;
        let obj = dir.path().join("terrain.obj");
        let stl = dir.path().join("terrain.stl");
        for e in [
            write_obj(&obj, &mesh, "test").unwrap_err(),
            write_stl(&stl, &mesh).unwrap_err(),
        ] {
            let msg = e.to_string();
            assert!(
                msg.contains("terrain vertex 2: expected finite coordinates, found (")
                    && msg.contains(", NaN)")
                    && msg.contains("terrain."),
                "{msg}"
            );
        }
        // Finite in f64 but not in the f32 of binary STL.
        let mut mesh = good.clone();
        mesh.vertices[0].x = 1e39;
        let msg = write_stl(&stl, &mesh).unwrap_err().to_string();
        assert!(
            msg.contains("terrain vertex 0") && msg.contains("f32 range"),
            "{msg}"
        );
        let mut mesh = good.clone();
        mesh.faces[1][0] = mesh.vertices.len() as u32;
        let msg = write_obj(&obj, &mesh, "").unwrap_err().to_string();
        assert!(
            msg.contains("terrain face 1: expected vertex indices <"),
            "{msg}"
        );
        assert!(!obj.exists() && !stl.exists());
        write_obj(&obj, &good, "test").unwrap();
        write_stl(&stl, &good).unwrap();
    }

    /// `scene.xml` is refused before it is created when a convex piece has a non-finite
    /// vertex or the MJCF would hold a NaN or an infinity.
    #[test]
    fn scene_xml_refuses_non_finite_terrain() {
        use crate::export::scene::write_scene_xml;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scene.xml");
        let robot = crate::robot::RobotModel::g1();
        let mut set = PrimitiveSet::new();
        horizontal(&mut set, 0.3, l_outline(), SurfaceKind::Top);
        let good = convex_pieces(&set, DEFAULT_SLAB_THICKNESS_M);
        let mut pieces = good.clone();
        pieces[1].vertices[3].y = f64::INFINITY;
        let msg = write_scene_xml(&path, &robot, &pieces, "test")
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("terrain piece \"terrain_1\" vertex 3: expected finite coordinates")
                && msg.contains("inf")
                && msg.contains("scene.xml"),
            "{msg}"
        );
        assert!(!path.exists());
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert!(left.is_empty(), "files left behind: {left:?}");
        write_scene_xml(&path, &robot, &good, "test").unwrap();
        let xml = std::fs::read_to_string(&path).unwrap();
        assert!(xml.contains("terrain_1") && !xml.contains("NaN"));
    }
}
