//! Voxel-grid downsampling.

use nalgebra::Vector3;
use rayon::slice::ParallelSliceMut;

/// One point per occupied voxel of edge `voxel_m`: the centroid of the points in it.
///
/// The grid is anchored half a voxel below the minimum corner of the points' bounding
/// box (the convention of Open3D's `voxel_down_sample`, which the reference Chamfer
/// evaluation uses), so the result moves with the cloud rather than with the world
/// origin. Non-finite points are ignored. The output is ordered by voxel index
/// (x, then y, then z) and each centroid sums its points in input order, so the result
/// is deterministic. A `voxel_m` that is not finite and positive returns the finite
/// points unchanged.
pub fn voxel_downsample(points: &[Vector3<f64>], voxel_m: f64) -> Vec<Vector3<f64>> {
    let finite = |p: &&Vector3<f64>| p.iter().all(|c| c.is_finite());
    if !(voxel_m.is_finite() && voxel_m > 0.0) {
        return points.iter().filter(finite).copied().collect();
    }
    let Some(min) = points
        .iter()
        .filter(finite)
        .copied()
        .reduce(|a, b| a.inf(&b))
    else {
        return Vec::new();
    };
    let origin = min - Vector3::repeat(0.5 * voxel_m);
    let inv = 1.0 / voxel_m;

    // (voxel key, input index): sorting the pair makes the grouping and the summation
    // order independent of the sort algorithm.
    let mut keyed: Vec<([i64; 3], usize)> = points
        .iter()
        .enumerate()
        .filter(|(_, p)| finite(p))
        .map(|(i, p)| {
            let r = (p - origin) * inv;
            // `as` saturates for absurd extents; such inputs are meaningless anyway.
            (
                [r.x.floor() as i64, r.y.floor() as i64, r.z.floor() as i64],
                i,
            )
        })
        .collect();
    keyed.par_sort_unstable();

    let mut out = Vec::new();
    let mut start = 0;
    while start < keyed.len() {
        let key = keyed[start].0;
        let mut end = start;
        let mut sum = Vector3::zeros();
        while end < keyed.len() && keyed[end].0 == key {
            sum += points[keyed[end].1];
            end += 1;
        }
        out.push(sum / (end - start) as f64);
        start = end;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geometry_voxel_downsample_counts_and_centroids() {
        // A 10 × 10 grid at 1 cm spacing; 3 cm voxels anchored at min − 1.5 cm bin the
        // offsets (in cm) as {0,1} {2,3,4} {5,6,7} {8,9}: 4 bins per axis, every point
        // at least 1/6 voxel from a boundary.
        let mut pts = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                pts.push(Vector3::new(
                    i as f64 * 0.01 + 0.0025,
                    j as f64 * 0.01 + 0.0025,
                    1.0,
                ));
            }
        }
        let ds = voxel_downsample(&pts, 0.03);
        assert_eq!(ds.len(), 16);
        assert!((ds[0] - Vector3::new(0.0075, 0.0075, 1.0)).norm() < 1e-12);
        assert!((ds[15] - Vector3::new(0.0875, 0.0875, 1.0)).norm() < 1e-12);
        // Ordered by voxel index: x first, then y.
        assert!((ds[1] - Vector3::new(0.0075, 0.0325, 1.0)).norm() < 1e-12);

        // Coarse voxels: everything in one.
        let one = voxel_downsample(&pts, 1.0);
        assert_eq!(one.len(), 1);
        let mean = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
        assert!((one[0] - mean).norm() < 1e-12);

        // Duplicates collapse; non-finite points are dropped.
        let mut dup = vec![Vector3::new(0.5, 0.5, 0.5); 100];
        dup.push(Vector3::new(f64::NAN, 0.0, 0.0));
        dup.push(Vector3::new(3.0, 0.5, 0.5));
        let ds = voxel_downsample(&dup, 0.02);
        assert_eq!(ds.len(), 2);
        assert_eq!(ds[0], Vector3::new(0.5, 0.5, 0.5));
        assert_eq!(ds[1], Vector3::new(3.0, 0.5, 0.5));

        assert!(voxel_downsample(&[], 0.02).is_empty());
        assert_eq!(voxel_downsample(&dup, 0.0).len(), 101);
    }

    #[test]
    fn geometry_voxel_downsample_is_deterministic_and_order_free() {
        let pts: Vec<_> = (0..5000)
            .map(|i| {
                let t = i as f64 * 0.013;
                Vector3::new(t.sin() * 2.0, (t * 1.7).cos(), t * 0.01)
            })
            .collect();
        let mut rev = pts.clone();
        rev.reverse();
        let a = voxel_downsample(&pts, 0.05);
        let b = voxel_downsample(&pts, 0.05);
        assert_eq!(a, b);
        let c = voxel_downsample(&rev, 0.05);
        assert_eq!(a.len(), c.len());
        for (p, q) in a.iter().zip(&c) {
            assert!((p - q).norm() < 1e-12);
        }
    }
}
