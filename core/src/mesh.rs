//! Triangle meshes: the terrain surface as it is exported (`terrain.obj`) and evaluated;
//! robot meshes read from Wavefront OBJ and STL (binary and ASCII) files.

use nalgebra::{Point3, Vector3};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Area-weighted vertex normals of `verts` for `faces` whose indices start at `offset`; a
/// vertex no triangle uses (or only degenerate ones) gets +z.
pub fn vertex_normals(verts: &[Point3<f64>], faces: &[[u32; 3]], offset: u32) -> Vec<Vector3<f64>> {
    let mut n = vec![Vector3::zeros(); verts.len()];
    for f in faces {
        let [a, b, c] = f.map(|i| (i - offset) as usize);
        let fn_ = (verts[b] - verts[a]).cross(&(verts[c] - verts[a]));
        n[a] += fn_;
        n[b] += fn_;
        n[c] += fn_;
    }
    n.into_iter()
        .map(|v| {
            let l = v.norm();
            if l > 0.0 { v / l } else { Vector3::z() }
        })
        .collect()
}

/// Signed volume enclosed by a closed mesh (positive when its normals point outwards).
pub fn signed_volume(mesh: &TriangleMesh) -> f64 {
    // About the first vertex, for precision far from the origin.
    let Some(o) = mesh.vertices.first().copied() else {
        return 0.0;
    };
    mesh.faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| mesh.vertices[i as usize] - o);
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum()
}

/// An indexed triangle mesh, metres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangleMesh {
    pub vertices: Vec<Point3<f64>>,
    pub faces: Vec<[u32; 3]>,
}

/// Errors reading a Wavefront OBJ file.
#[derive(Debug, thiserror::Error)]
pub enum ObjError {
    #[error("cannot read: {source}: {}", .path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("line {line}: {message}: {}", .path.display())]
    Parse {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

/// Errors reading an STL file.
#[derive(Debug, thiserror::Error)]
pub enum StlError {
    #[error("cannot read: {source}: {}", .path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{message}: {}", .path.display())]
    Parse { path: PathBuf, message: String },
}

/// Size of a binary STL's header (80 bytes) and triangle count (u32).
const STL_HEADER: usize = 84;
/// Size of one binary STL triangle: normal, 3 corners (12 f32) and a u16.
const STL_TRIANGLE: usize = 50;

impl TriangleMesh {
    /// Appends another mesh.
    pub fn append(&mut self, other: &TriangleMesh) {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.faces
            .extend(other.faces.iter().map(|f| f.map(|i| i + base)));
    }

    /// Total surface area, m².
    pub fn area(&self) -> f64 {
        self.faces.iter().map(|f| self.triangle_area(f)).sum()
    }

    fn triangle_area(&self, f: &[u32; 3]) -> f64 {
        let [a, b, c] = f.map(|i| self.vertices[i as usize]);
        0.5 * (b - a).cross(&(c - a)).norm()
    }

    /// Deterministic surface samples at about one per `spacing_m`² (rows across each
    /// triangle, [`sample_triangle`], so flat regions are covered evenly and the count
    /// follows the area, whatever the triangles' shape).
    pub fn sample_surface(&self, spacing_m: f64) -> Vec<Vector3<f64>> {
        let mut out = Vec::new();
        for f in &self.faces {
            sample_triangle(
                f.map(|i| self.vertices[i as usize].coords),
                spacing_m,
                &mut out,
            );
        }
        out
    }

    /// Wavefront OBJ text (`v x y z`, `f i j k` one-based).
    pub fn to_obj(&self, comment: &str) -> String {
        let mut s = String::with_capacity(self.vertices.len() * 32 + self.faces.len() * 24);
        for line in comment.lines() {
            let _ = writeln!(s, "# {line}");
        }
        for v in &self.vertices {
            let _ = writeln!(s, "v {:.6} {:.6} {:.6}", v.x, v.y, v.z);
        }
        for f in &self.faces {
            let _ = writeln!(s, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1);
        }
        s
    }

    /// Reads a triangle or polygon OBJ (polygons are fanned); other records are ignored.
    pub fn read_obj(path: &Path) -> Result<Self, ObjError> {
        let text = std::fs::read_to_string(path).map_err(|source| ObjError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse_obj(&text, path)
    }

    /// [`TriangleMesh::read_obj`] of OBJ text already in memory; `path` names it in errors.
    pub fn parse_obj(text: &str, path: &Path) -> Result<Self, ObjError> {
        let mut mesh = TriangleMesh::default();
        let err = |line: usize, message: String| ObjError::Parse {
            path: path.to_path_buf(),
            line,
            message,
        };
        for (ln, line) in text.lines().enumerate() {
            let mut it = line.split_whitespace();
            match it.next() {
                Some("v") => {
                    let xyz: Result<Vec<f64>, _> = it.take(3).map(str::parse::<f64>).collect();
                    match xyz {
                        Ok(v) if v.len() == 3 && v.iter().all(|x| x.is_finite()) => {
                            mesh.vertices.push(Point3::new(v[0], v[1], v[2]))
                        }
                        _ => {
                            return Err(err(
                                ln + 1,
                                format!("expected `v x y z` with finite numbers, found `{line}`"),
                            ));
                        }
                    }
                }
                Some("f") => {
                    let mut idx = Vec::new();
                    for tok in it {
                        let first = tok.split('/').next().unwrap_or("");
                        let i: i64 = first
                            .parse()
                            .map_err(|_| err(ln + 1, format!("bad face index `{tok}`")))?;
                        let n = mesh.vertices.len() as i64;
                        let i = if i < 0 { n + i } else { i - 1 };
                        if i < 0 || i >= n {
                            return Err(err(ln + 1, format!("face index {tok} outside 1..={n}")));
                        }
                        idx.push(i as u32);
                    }
                    if idx.len() < 3 {
                        return Err(err(
                            ln + 1,
                            format!("a face needs 3 indices, found {}", idx.len()),
                        ));
                    }
                    for k in 1..idx.len() - 1 {
                        mesh.faces.push([idx[0], idx[k], idx[k + 1]]);
                    }
                }
                _ => {}
            }
        }
        Ok(mesh)
    }

    /// Reads a binary or ASCII STL file (see [`TriangleMesh::parse_stl`]).
    pub fn read_stl(path: &Path) -> Result<Self, StlError> {
        let bytes = std::fs::read(path).map_err(|source| StlError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse_stl(&bytes, path)
    }

    /// An STL file's triangles, corners shared where they are bit-identical (STL repeats
    /// them per triangle). Binary when the size is exactly 84 + 50 × the header's triangle
    /// count (a binary header may itself start with `solid`), ASCII when the text starts with
    /// `solid`; anything else is an error naming what was found. `path` names it in errors.
    pub fn parse_stl(bytes: &[u8], path: &Path) -> Result<Self, StlError> {
        let err = |message: String| StlError::Parse {
            path: path.to_path_buf(),
            message,
        };
        let mut builder = StlBuilder::default();
        let count = bytes
            .get(80..STL_HEADER)
            .and_then(|b| <[u8; 4]>::try_from(b).ok())
            .map(|b| u32::from_le_bytes(b) as usize);
        let binary_len = count.and_then(|n| n.checked_mul(STL_TRIANGLE)?.checked_add(STL_HEADER));
        if binary_len == Some(bytes.len()) {
            for tri in bytes[STL_HEADER..].chunks_exact(STL_TRIANGLE) {
                let f = |k: usize| {
                    let o = 12 + 4 * k;
                    f32::from_le_bytes([tri[o], tri[o + 1], tri[o + 2], tri[o + 3]])
                };
                let corners = [0, 1, 2].map(|c| [f(3 * c), f(3 * c + 1), f(3 * c + 2)]);
                if corners.iter().flatten().any(|x| !x.is_finite()) {
                    return Err(err(format!(
                        "binary STL triangle {}: expected finite corners, found {corners:?}",
                        builder.faces.len()
                    )));
                }
                builder.triangle(corners);
            }
            return Ok(builder.finish());
        }
        let text = std::str::from_utf8(bytes)
            .ok()
            .filter(|t| t.trim_start().starts_with("solid"));
        let Some(text) = text else {
            return Err(err(match count {
                Some(n) => format!(
                    "expected a binary STL of 84 + 50 × {n} bytes (its header's triangle count) \
                     or ASCII text starting with `solid`, found {} bytes",
                    bytes.len()
                ),
                None => format!(
                    "expected an STL file (binary: at least 84 bytes; ASCII: `solid …`), found {} bytes",
                    bytes.len()
                ),
            }));
        };
        let mut loop_corners: Vec<[f32; 3]> = Vec::new();
        for (ln, line) in text.lines().enumerate() {
            let mut it = line.split_whitespace();
            match it.next() {
                Some("vertex") => {
                    let xyz: Vec<f32> = it.filter_map(|t| t.parse::<f32>().ok()).collect();
                    match xyz[..] {
                        [x, y, z] if xyz.iter().all(|v| v.is_finite()) => {
                            loop_corners.push([x, y, z]);
                        }
                        _ => {
                            return Err(err(format!(
                                "line {}: expected `vertex x y z` with finite numbers, found `{}`",
                                ln + 1,
                                line.trim()
                            )));
                        }
                    }
                }
                Some("endloop") => {
                    if loop_corners.len() < 3 {
                        return Err(err(format!(
                            "line {}: a facet needs 3 vertices, found {}",
                            ln + 1,
                            loop_corners.len()
                        )));
                    }
                    for k in 1..loop_corners.len() - 1 {
                        builder.triangle([loop_corners[0], loop_corners[k], loop_corners[k + 1]]);
                    }
                    loop_corners.clear();
                }
                _ => {}
            }
        }
        Ok(builder.finish())
    }
}

/// Indexes STL corners: bit-identical corners become one vertex.
#[derive(Default)]
struct StlBuilder {
    index: std::collections::HashMap<[u32; 3], u32>,
    vertices: Vec<Point3<f64>>,
    faces: Vec<[u32; 3]>,
}

impl StlBuilder {
    fn triangle(&mut self, corners: [[f32; 3]; 3]) {
        let face = corners.map(|c| {
            // -0.0 and 0.0 are the same corner.
            let key = c.map(|x| if x == 0.0 { 0 } else { x.to_bits() });
            *self.index.entry(key).or_insert_with(|| {
                self.vertices.push(Point3::new(
                    f64::from(c[0]),
                    f64::from(c[1]),
                    f64::from(c[2]),
                ));
                (self.vertices.len() - 1) as u32
            })
        });
        self.faces.push(face);
    }

    fn finish(self) -> TriangleMesh {
        TriangleMesh {
            vertices: self.vertices,
            faces: self.faces,
        }
    }
}

/// Samples of one triangle about `spacing` apart. A well-shaped triangle gets the regular
/// barycentric grid (centres of the `n²` sub-triangles pointing "up", `n` = longest edge /
/// spacing): 1–3 samples per spacing² (2 for a right isosceles one). That grid's count grows with the longest edge
/// squared, not with the area: a ground polygon's sliver, 40 m long and centimetres wide,
/// would get 3.6 million samples at 1.5 cm (a 300-frame clip's evaluation asked for
/// billions and was killed at 24 GB). A triangle whose grid would hold over four times its
/// area's worth gets rows instead, parallel to its longest edge, `spacing` apart across
/// it, each row's span cut into pieces about `spacing` long at whose midpoints the samples
/// lie; a triangle thinner than `spacing` gets its centroid. (The grid stays where it
/// fits: the retargeter's terrain samples come from here, and its results move with them.)
fn sample_triangle(corners: [Vector3<f64>; 3], spacing: f64, out: &mut Vec<Vector3<f64>>) {
    let edge = |k: usize| (corners[(k + 1) % 3] - corners[k]).norm();
    // `a → b` the longest edge, `c` the apex.
    let k = (0..3)
        .max_by(|&i, &j| edge(i).total_cmp(&edge(j)))
        .unwrap_or(0);
    let (a, b, c) = (corners[k], corners[(k + 1) % 3], corners[(k + 2) % 3]);
    let base = b - a;
    let len = base.norm();
    let centroid = (a + b + c) / 3.0;
    if !(spacing > 0.0 && len.is_finite() && len > 0.0) {
        if centroid.iter().all(|x| x.is_finite()) {
            out.push(centroid);
        }
        return;
    }
    let u = base / len;
    let across = (c - a) - u * (c - a).dot(&u);
    let height = across.norm();
    if !(height.is_finite() && height > 0.0) {
        out.push(centroid);
        return;
    }
    let grid = ((len / spacing).ceil() as usize).max(1);
    let area_worth = 0.5 * len * height / (spacing * spacing);
    if (grid as f64) * (grid as f64 + 1.0) / 2.0 <= 4.0 * area_worth + 8.0 {
        // The corners in their given order (the grid's layout depends on it).
        let [a, b, c] = corners;
        for i in 0..grid {
            for j in 0..(grid - i) {
                let s = (i as f64 + 1.0 / 3.0) / grid as f64;
                let t = (j as f64 + 1.0 / 3.0) / grid as f64;
                out.push(a + (b - a) * s + (c - a) * t);
            }
        }
        return;
    }
    let v = across / height;
    // The apex's position along the base.
    let apex = (c - a).dot(&u);
    let rows = ((height / spacing).ceil() as usize).max(1);
    let start = out.len();
    for r in 0..rows {
        // Height of this row, and the triangle's span along it.
        let y = (r as f64 + 0.5) * height / rows as f64;
        let f = y / height;
        let (x0, x1) = (apex * f, len + (apex - len) * f);
        let span = x1 - x0;
        // NaN spans are skipped too.
        if span.is_nan() || span <= 0.0 {
            continue;
        }
        let n = ((span / spacing).ceil() as usize).max(1);
        for m in 0..n {
            let x = x0 + (m as f64 + 0.5) * span / n as f64;
            out.push(a + u * x + v * y);
        }
    }
    if out.len() == start {
        out.push(centroid);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> TriangleMesh {
        TriangleMesh {
            vertices: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(1.0, 2.0, 0.0),
                Point3::new(0.0, 2.0, 0.0),
            ],
            faces: vec![[0, 1, 2], [0, 2, 3]],
        }
    }

    #[test]
    fn obj_round_trip_and_area() {
        let m = quad();
        assert!((m.area() - 2.0).abs() < 1e-12);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("q.obj");
        std::fs::write(&p, m.to_obj("test")).unwrap();
        assert_eq!(TriangleMesh::read_obj(&p).unwrap(), m);
        std::fs::write(&p, "v 0 0 0\nf 1 2 3\n").unwrap();
        let e = TriangleMesh::read_obj(&p).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("outside"), "{e}");
    }

    /// Binary STL bytes of `tris` (corners), with `header` at the start of the 80 bytes.
    fn binary_stl(header: &[u8], tris: &[[[f32; 3]; 3]]) -> Vec<u8> {
        let mut b = vec![0u8; 80];
        b[..header.len()].copy_from_slice(header);
        b.extend_from_slice(&(tris.len() as u32).to_le_bytes());
        for t in tris {
            b.extend_from_slice(&[0u8; 12]);
            for c in t {
                for x in c {
                    b.extend_from_slice(&x.to_le_bytes());
                }
            }
            b.extend_from_slice(&[0u8; 2]);
        }
        b
    }

    #[test]
    fn stl_binary_and_ascii_read_the_same_indexed_mesh() {
        let tris = [
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0]],
            [[0.0, 0.0, 0.0], [1.0, 2.0, 0.0], [0.0, 2.0, 0.0]],
        ];
        let p = Path::new("quad.stl");
        // A binary header may start with "solid" (some exporters write it there).
        for header in [&b""[..], b"solid quad"] {
            let m = TriangleMesh::parse_stl(&binary_stl(header, &tris), p).unwrap();
            assert_eq!(m, quad());
        }
        let ascii = "solid quad\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   \
                     vertex 1 2 0\n  endloop\n endfacet\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   \
                     vertex 1 2 0\n   vertex -0 2 0\n  endloop\n endfacet\nendsolid quad\n";
        assert_eq!(
            TriangleMesh::parse_stl(ascii.as_bytes(), p).unwrap(),
            quad()
        );
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("q.stl");
        std::fs::write(&f, binary_stl(b"", &tris)).unwrap();
        assert_eq!(TriangleMesh::read_stl(&f).unwrap(), quad());
    }

    #[test]
    fn stl_errors_say_what_was_expected() {
        let p = Path::new("bad.stl");
        // A header claiming 10^9 triangles in a 134-byte file: no allocation, an error.
        let mut b = binary_stl(b"", &[[[0.0; 3]; 3]]);
        b[80..84].copy_from_slice(&1_000_000_000u32.to_le_bytes());
        let e = TriangleMesh::parse_stl(&b, p).unwrap_err().to_string();
        assert!(
            e.contains("84 + 50 × 1000000000") && e.contains("134 bytes") && e.ends_with("bad.stl"),
            "{e}"
        );
        let e = TriangleMesh::parse_stl(b"solid x\nvertex 1 2\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("vertex x y z"), "{e}");
        let e = TriangleMesh::parse_stl(b"xyz", p).unwrap_err().to_string();
        assert!(e.contains("found 3 bytes"), "{e}");
        let nan = binary_stl(b"", &[[[f32::NAN, 0.0, 0.0], [0.0; 3], [0.0; 3]]]);
        let e = TriangleMesh::parse_stl(&nan, p).unwrap_err().to_string();
        assert!(e.contains("finite corners"), "{e}");
    }

    #[test]
    fn samples_cover_the_surface() {
        let s = quad().sample_surface(0.05);
        // One to a few per spacing² (area 2 m²: 800 at one each; the grid of these two
        // right triangles, hypotenuse √5, gives 2070), all on the quad.
        assert!((800..=2_100).contains(&s.len()), "{}", s.len());
        assert!(s.iter().all(|p| p.z.abs() < 1e-12
            && (0.0..=1.0).contains(&p.x)
            && (0.0..=2.0).contains(&p.y)));
        // Every point of the quad has a sample within the spacing.
        for i in 0..=20 {
            for j in 0..=40 {
                let q = Vector3::new(f64::from(i) * 0.05, f64::from(j) * 0.05, 0.0);
                let d = s
                    .iter()
                    .map(|p| (p - q).norm())
                    .fold(f64::INFINITY, f64::min);
                assert!(d < 0.05, "({i}, {j}): nearest sample {d}");
            }
        }
    }

    /// A 40 m sliver 1 cm wide gets samples in proportion to its area (~ 0.2 m²), not to
    /// its length squared (the barycentric grid's 3.6 million at 1.5 cm), and they lie on it.
    #[test]
    fn a_long_sliver_gets_samples_in_proportion_to_its_area() {
        let m = TriangleMesh {
            vertices: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(40.0, 0.0, 0.0),
                Point3::new(20.0, 0.01, 0.0),
            ],
            faces: vec![[0, 1, 2]],
        };
        let s = m.sample_surface(0.015);
        assert!((1_300..=3_000).contains(&s.len()), "{}", s.len());
        assert!(s.iter().all(|p| {
            let half = if p.x <= 20.0 {
                p.x / 20.0
            } else {
                (40.0 - p.x) / 20.0
            } * 0.01;
            p.y >= 0.0 && p.y <= half + 1e-12
        }));
        // A triangle smaller than the spacing still has one sample, its centroid.
        let tiny = TriangleMesh {
            vertices: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(0.001, 0.0, 0.0),
                Point3::new(0.0, 0.001, 0.0),
            ],
            faces: vec![[0, 1, 2]],
        };
        assert_eq!(tiny.sample_surface(0.015).len(), 1);
    }
}
