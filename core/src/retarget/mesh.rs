//! The interaction mesh of one frame: the human keypoints (scaled to the robot) and the
//! terrain samples, tetrahedralised (Delaunay), with uniform-weight Laplacian coordinates.
//!
//! Vertices `0..K` are keypoints, `K..` terrain samples (constants). The robot side uses the
//! same topology with its own keypoints; the energy is `Σ_i w_i ‖(L V_r)_i − (L V_h)_i‖²`
//! over the rows that involve a keypoint (rows of samples whose neighbours are all samples
//! are constant and dropped).

use crate::geometry::delaunay::interaction_adjacency;
use nalgebra::{DMatrix, Point3, Vector3};

/// One Laplacian row that involves the keypoints.
#[derive(Clone, Debug, PartialEq)]
pub struct LaplacianRow {
    /// The row's vertex when it is a keypoint.
    pub keypoint: Option<usize>,
    /// Keypoint neighbours, each with coefficient `−1/deg`.
    pub neighbours: Vec<usize>,
    pub inv_degree: f64,
    /// Constant part from sample vertices: `[i ≥ K] s_i − Σ_{j ∈ N(i), j ≥ K} s_j / deg`,
    /// minus the human's Laplacian coordinate: the residual is
    /// `[keypoint] P_i − Σ_j P_j / deg + constant`.
    pub constant: Vector3<f64>,
    pub weight: f64,
}

/// The interaction mesh of one frame.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct InteractionMesh {
    pub rows: Vec<LaplacianRow>,
    /// Vertex count (keypoints + samples) and tetrahedralisation edge count.
    pub vertices: usize,
    pub edges: usize,
    /// Number of keypoints (vertices `0..keypoints`).
    pub keypoints: usize,
}

impl InteractionMesh {
    /// Builds the mesh from the human keypoints (robot scale), their row weights, and the
    /// terrain samples.
    pub fn new(keypoints: &[Vector3<f64>], weights: &[f64], samples: &[Point3<f64>]) -> Self {
        let k = keypoints.len();
        let points: Vec<Point3<f64>> = keypoints
            .iter()
            .map(|p| Point3::from(*p))
            .chain(samples.iter().copied())
            .collect();
        let adjacency = interaction_adjacency(&points);
        let edges = adjacency.iter().map(Vec::len).sum::<usize>() / 2;
        let mut rows = Vec::new();
        for (i, nbrs) in adjacency.iter().enumerate() {
            if nbrs.is_empty() {
                continue;
            }
            let involves = i < k || nbrs.iter().any(|&j| (j as usize) < k);
            if !involves {
                continue;
            }
            let inv = 1.0 / nbrs.len() as f64;
            let mut constant = Vector3::zeros();
            let mut human = points[i].coords;
            let mut kp = Vec::new();
            if i >= k {
                constant += points[i].coords;
            }
            for &j in nbrs {
                let j = j as usize;
                human -= points[j].coords * inv;
                if j < k {
                    kp.push(j);
                } else {
                    constant -= points[j].coords * inv;
                }
            }
            rows.push(LaplacianRow {
                keypoint: (i < k).then_some(i),
                neighbours: kp,
                inv_degree: inv,
                constant: constant - human,
                weight: if i < k { weights[i] } else { 1.0 },
            });
        }
        Self {
            rows,
            vertices: points.len(),
            edges,
            keypoints: k,
        }
    }

    /// `M = Σ_r w_r c_r c_rᵀ` over the rows, with `c_r` the row's coefficients on the
    /// keypoints (1 on its own keypoint, `−1/deg` on keypoint neighbours): the Gauss–Newton
    /// matrix is `Σ_kl M_kl J_kᵀ J_l`.
    pub fn keypoint_gram(&self) -> DMatrix<f64> {
        let k = self.keypoints;
        let mut m = DMatrix::zeros(k, k);
        for r in &self.rows {
            let mut c: Vec<(usize, f64)> =
                r.neighbours.iter().map(|&j| (j, -r.inv_degree)).collect();
            if let Some(i) = r.keypoint {
                c.push((i, 1.0));
            }
            for &(a, ca) in &c {
                for &(b, cb) in &c {
                    m[(a, b)] += r.weight * ca * cb;
                }
            }
        }
        m
    }

    /// The residual of every row for robot keypoints `p`.
    pub fn residuals(&self, p: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        self.rows
            .iter()
            .map(|r| {
                let mut v = r.constant;
                if let Some(i) = r.keypoint {
                    v += p[i];
                }
                for &j in &r.neighbours {
                    v -= p[j] * r.inv_degree;
                }
                v
            })
            .collect()
    }

    /// `Σ_i w_i ‖r_i‖²`.
    pub fn energy(&self, p: &[Vector3<f64>]) -> f64 {
        self.residuals(p)
            .iter()
            .zip(&self.rows)
            .map(|(r, row)| row.weight * r.norm_squared())
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn human_pose_has_zero_energy_and_a_moved_keypoint_costs() {
        let kps = vec![
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.2, 0.1, 0.5),
            Vector3::new(-0.1, 0.2, 0.1),
        ];
        let samples: Vec<Point3<f64>> = (0..5)
            .flat_map(|i| {
                (0..5).map(move |j| {
                    Point3::new(f64::from(i) * 0.3 - 0.6, f64::from(j) * 0.3 - 0.6, 0.0)
                })
            })
            .collect();
        let m = InteractionMesh::new(&kps, &[1.0; 3], &samples);
        assert!(m.energy(&kps) < 1e-20);
        // A rigid translation of the keypoints alone is NOT free: the samples anchor them.
        let moved: Vec<_> = kps
            .iter()
            .map(|p| p + Vector3::new(0.0, 0.0, 0.05))
            .collect();
        assert!(m.energy(&moved) > 1e-4);
        // Energy is quadratic in a keypoint's displacement.
        let e = |s: f64| {
            let mut p = kps.clone();
            p[1].x += s;
            m.energy(&p)
        };
        let (e1, e2) = (e(0.01), e(0.02));
        assert!((e2 / e1 - 4.0).abs() < 1e-9, "{e1} {e2}");
    }
}
