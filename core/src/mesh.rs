//! Triangle meshes: the terrain surface as it is exported (`terrain.obj`) and evaluated.

use nalgebra::{Point3, Vector3};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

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

    /// Deterministic surface samples at about one per `spacing_m`² (a regular barycentric
    /// grid per triangle, so flat regions are covered evenly).
    pub fn sample_surface(&self, spacing_m: f64) -> Vec<Vector3<f64>> {
        let mut out = Vec::new();
        for f in &self.faces {
            let [a, b, c] = f.map(|i| self.vertices[i as usize].coords);
            let longest = (b - a).norm().max((c - b).norm()).max((a - c).norm());
            let n = ((longest / spacing_m).ceil() as usize).max(1);
            for i in 0..n {
                for j in 0..(n - i) {
                    // Centres of the sub-triangles pointing "up" in barycentric space.
                    let u = (i as f64 + 1.0 / 3.0) / n as f64;
                    let v = (j as f64 + 1.0 / 3.0) / n as f64;
                    out.push(a + (b - a) * u + (c - a) * v);
                }
            }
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

    #[test]
    fn samples_cover_the_surface() {
        let s = quad().sample_surface(0.05);
        // ~ area / spacing² samples, all on the quad.
        assert!(s.len() > 600, "{}", s.len());
        assert!(
            s.iter()
                .all(|p| p.z == 0.0 && (0.0..=1.0).contains(&p.x) && (0.0..=2.0).contains(&p.y))
        );
    }
}
