//! Geometry helpers shared by the metrics, the quality figures and the pipeline.
//!
//! - [`Similarity`] and [`umeyama`]: the closed-form least-squares similarity (or rigid)
//!   transform between two corresponding point sets.
//! - [`voxel_downsample`]: one centroid per occupied voxel.
//! - [`PointIndex`]: a k-d tree (kiddo) for nearest-neighbour queries, and
//!   [`mean_nn_distance`] on top of it.
//! - [`icp_point_to_point`]: rigid ICP built from the two above.
//! - [`SignedDistance`]: the terrain-solid query used by the quality figures.
//! - [`point_segment_distance`]: distance from a point to a segment (capsules, bones).
//! - [`delaunay_3d`]: exact-predicate 3D Delaunay tetrahedralisation, and
//!   [`interaction_adjacency`] (the interaction-mesh graph) on top of it.
//!
//! Everything is in metres, z up, `f64`.

pub mod delaunay;
mod icp;
mod nn;
mod sdf;
mod similarity;
mod voxel;

pub use delaunay::{Tetrahedralization, delaunay_3d, interaction_adjacency};
pub use icp::{IcpOptions, IcpResult, icp_point_to_point};
pub use nn::{Neighbour, PointIndex, mean_nn_distance, nn_distances};
pub use sdf::{HalfSpaceGround, SignedDistance};
pub use similarity::{Similarity, umeyama};
pub use voxel::voxel_downsample;

/// Distance from `p` to the segment `a`–`b` (to `a` when the segment is a point).
pub fn point_segment_distance(
    p: &nalgebra::Vector3<f64>,
    a: &nalgebra::Vector3<f64>,
    b: &nalgebra::Vector3<f64>,
) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}
