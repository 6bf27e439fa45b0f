//! Nearest-neighbour queries on a kiddo k-d tree.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, Rotation3, Vector3};
use rayon::prelude::*;

/// A found neighbour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Neighbour {
    /// Index of the neighbour in the slice the index was built from.
    pub index: usize,
    /// Its Euclidean distance to the query (not squared).
    pub distance: f64,
}

/// A static point set indexed for nearest-neighbour queries (built once, queried many
/// times; queries are `&self` and thread-safe).
///
/// The tree stores the points in a fixed, generic rotated frame: sampled
/// terrain and scans are full of axis-aligned planes (every floor point has the same z),
/// and exact ties on a split axis unbalance the k-d tree badly (a 200k-point box corner
/// queried 10× slower). Distances do not change under rotation; the distance returned is
/// recomputed from the original coordinates.
#[derive(Clone)]
pub struct PointIndex {
    tree: ImmutableKdTree<f64, 3>,
    frame: Matrix3<f64>,
    /// The finite input points, in tree item order.
    points: Vec<Vector3<f64>>,
    /// For each stored point, its index in the caller's slice.
    source_index: Vec<usize>,
}

impl std::fmt::Debug for PointIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PointIndex")
            .field("len", &self.points.len())
            .finish()
    }
}

impl PointIndex {
    /// Builds the index. Non-finite points are left out (queries never return them).
    pub fn new(points: &[Vector3<f64>]) -> Self {
        let mut kept = Vec::with_capacity(points.len());
        let mut source_index = Vec::with_capacity(points.len());
        for (i, p) in points.iter().enumerate() {
            if p.iter().all(|c| c.is_finite()) {
                kept.push(*p);
                source_index.push(i);
            }
        }
        let frame = tree_frame();
        let coords: Vec<[f64; 3]> = kept.iter().map(|p| to_tree(&frame, p)).collect();
        Self {
            tree: ImmutableKdTree::new_from_slice(&coords),
            frame,
            points: kept,
            source_index,
        }
    }

    /// Number of indexed (finite) points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether no point is indexed.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Nearest indexed point to `query`; `None` when the index is empty or the query is
    /// not finite.
    pub fn nearest(&self, query: &Vector3<f64>) -> Option<Neighbour> {
        Some(self.nearest_stored(query)?.1)
    }

    /// Nearest neighbour together with its coordinates.
    pub fn nearest_point(&self, query: &Vector3<f64>) -> Option<(Vector3<f64>, Neighbour)> {
        let (k, n) = self.nearest_stored(query)?;
        Some((self.points[k], n))
    }

    /// Indices (into the caller's slice) of the `k` nearest points, nearest first.
    pub fn nearest_n(&self, query: &Vector3<f64>, k: usize) -> Vec<usize> {
        let Some(k) = std::num::NonZero::new(k) else {
            return Vec::new();
        };
        if self.points.is_empty() || !query.iter().all(|c| c.is_finite()) {
            return Vec::new();
        }
        self.tree
            .nearest_n::<SquaredEuclidean>(&to_tree(&self.frame, query), k)
            .into_iter()
            .filter_map(|n| usize::try_from(n.item).ok())
            .map(|i| self.source_index[i])
            .collect()
    }

    /// Indices (into the caller's slice) of the points within `radius` of `query`.
    pub fn within(&self, query: &Vector3<f64>, radius: f64) -> Vec<usize> {
        if self.points.is_empty() || !query.iter().all(|c| c.is_finite()) {
            return Vec::new();
        }
        self.tree
            .within_unsorted::<SquaredEuclidean>(&to_tree(&self.frame, query), radius * radius)
            .into_iter()
            .filter_map(|n| usize::try_from(n.item).ok())
            .map(|i| self.source_index[i])
            .collect()
    }

    fn nearest_stored(&self, query: &Vector3<f64>) -> Option<(usize, Neighbour)> {
        if self.points.is_empty() || !query.iter().all(|c| c.is_finite()) {
            return None;
        }
        let found = self
            .tree
            .nearest_one::<SquaredEuclidean>(&to_tree(&self.frame, query));
        let k = usize::try_from(found.item).ok()?;
        let p = self.points.get(k)?;
        Some((
            k,
            Neighbour {
                index: self.source_index[k],
                // Recomputed from the coordinates: exact, and independent of the tree's
                // internal arithmetic.
                distance: (p - query).norm(),
            },
        ))
    }
}

/// Euler angles (rad) of the rotation into the tree's frame: arbitrary, far from any
/// axis-aligned or 45° orientation.
const TREE_FRAME: [f64; 3] = [0.5134, -0.8251, 1.2907];

fn tree_frame() -> Matrix3<f64> {
    let [r, p, y] = TREE_FRAME;
    *Rotation3::from_euler_angles(r, p, y).matrix()
}

fn to_tree(frame: &Matrix3<f64>, p: &Vector3<f64>) -> [f64; 3] {
    let q = frame * p;
    [q.x, q.y, q.z]
}

/// Distance from every point of `from` to its nearest point in `to` (in parallel; the
/// output is in `from` order). Non-finite queries, or an empty `to`, give `NaN`.
pub fn nn_distances(from: &[Vector3<f64>], to: &PointIndex) -> Vec<f64> {
    from.par_iter()
        .map(|q| to.nearest(q).map_or(f64::NAN, |n| n.distance))
        .collect()
}

/// Mean Euclidean distance from the points of `from` to their nearest neighbours in
/// `to`. Non-finite points of `from` are skipped; `None` when nothing is left to average
/// or `to` is empty. The sum runs in `from` order, so the result is deterministic.
pub fn mean_nn_distance(from: &[Vector3<f64>], to: &PointIndex) -> Option<f64> {
    if to.is_empty() {
        return None;
    }
    let (sum, count) = nn_distances(from, to)
        .into_iter()
        .filter(|d| d.is_finite())
        .fold((0.0, 0usize), |(s, c), d| (s + d, c + 1));
    (count > 0).then(|| sum / count as f64)
}

#[cfg(test)]
#[allow(clippy::expect_used)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn brute(points: &[Vector3<f64>], q: &Vector3<f64>) -> f64 {
        points
            .iter()
            .map(|p| (p - q).norm())
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn geometry_nn_matches_brute_force_on_random_and_degenerate_sets() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let random: Vec<_> = (0..3000)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-0.5..0.5),
                )
            })
            .collect();
        // A flat grid: every point has z = 0 and x, y repeat — equal coordinates on
        // every axis the tree splits.
        let mut grid = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                grid.push(Vector3::new(i as f64 * 0.02, j as f64 * 0.02, 0.0));
            }
        }
        // Many exact duplicates.
        let mut dups = vec![Vector3::new(1.0, 1.0, 1.0); 200];
        dups.push(Vector3::new(0.0, 0.0, 0.0));

        for set in [&random, &grid, &dups] {
            let index = PointIndex::new(set);
            assert_eq!(index.len(), set.len());
            for _ in 0..300 {
                let q = Vector3::new(
                    rng.random_range(-2.5..2.5),
                    rng.random_range(-2.5..2.5),
                    rng.random_range(-1.0..1.0),
                );
                let n = index.nearest(&q).expect("non-empty");
                assert!((n.distance - brute(set, &q)).abs() < 1e-12);
                assert!(((set[n.index] - q).norm() - n.distance).abs() < 1e-12);
                let (p, _) = index.nearest_point(&q).expect("non-empty");
                assert_eq!(p, set[n.index]);
            }
        }
    }

    #[test]
    fn geometry_nn_mean_distance_and_edge_cases() {
        let a = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0)];
        let b = [
            Vector3::new(0.0, 0.0, 0.5),
            Vector3::new(1.0, 0.0, 0.25),
            Vector3::new(f64::NAN, 0.0, 0.0),
        ];
        let ib = PointIndex::new(&b);
        assert_eq!(ib.len(), 2);
        let m = mean_nn_distance(&a, &ib).expect("non-empty");
        assert!((m - 0.375).abs() < 1e-15);
        let n = ib.nearest(&a[1]).expect("non-empty");
        assert_eq!(n.index, 1);

        let empty = PointIndex::new(&[]);
        assert!(empty.is_empty());
        assert!(empty.nearest(&a[0]).is_none());
        assert!(mean_nn_distance(&a, &empty).is_none());
        assert!(mean_nn_distance(&[], &ib).is_none());
        assert!(ib.nearest(&Vector3::new(f64::NAN, 0.0, 0.0)).is_none());
    }
}
