//! Truncated signed distance fields (TSDF) on a dense voxel grid.
//!
//! The scene solid of the penetration loss (paper §3.2) and of the robot's TSDF-based
//! translation correction (§3.3): `d > 0` in free space, `d < 0` inside the solid,
//! clamped to `±truncation`. Queries are trilinear, with the analytic gradient of the
//! interpolant, so an optimiser sees one consistent, piecewise-smooth field.
//!
//! Two builders:
//!
//! - [`Tsdf::from_oriented_points`]: fusion of oriented surface samples (the background
//!   point cloud with normals toward the cameras). Each sample is a small oriented disc
//!   (surfel) that writes the signed distance to its tangent plane, `n·(x − p)`, into the
//!   voxels of a cylinder around it (radius `ρ` across, `±truncation` along `n`); a voxel
//!   stores the Gaussian-weighted mean of what it received, with weights
//!   `exp(−|x − p|² / 2σ²)`, `σ = ρ/2`. That is the implicit moving-least-squares
//!   surface (Shen et al. 2004; Kolluri 2005) evaluated in a narrow band; weighting by
//!   the full distance rather than only the tangential one makes the nearer surface win
//!   in concave corners, where a plain KinectFusion running mean blends two walls.
//!   The sum is accumulated relative to the smallest `|x − p|²` seen (online
//!   normalisation, as in a streaming softmax), so a large truncation cannot underflow.
//!   Work is split by 8³-voxel bricks: every brick gathers the samples whose cylinder
//!   overlaps it, so threads never write the same voxel and the result is deterministic.
//! - [`Tsdf::from_mesh`]: exact distances to the triangles in a narrow band, signed with
//!   the angle-weighted pseudo-normal of the closest feature (Bærentzen & Aanæs 2005), so
//!   it is right for closed solids and for open terrain sheets (below a ground polygon
//!   is inside). A bounding-volume hierarchy gives, per brick, the triangles that can be
//!   within the band; voxels of the brick beyond the band inherit their sign from a
//!   neighbour by flood fill, and bricks wholly beyond it take the sign of their centre.
//!
//! Voxels that no sample reached hold `+truncation` with weight 0: unobserved space is
//! treated as free. Consequently the field is reliable for penetrations shallower than
//! the truncation: deeper than that, behind a fused surface, it climbs back to
//! `+truncation` (a TSDF property, not a bug). [`Tsdf::from_mesh`] has no such limit
//! (every voxel is known).
//!
//! [`ScaledTsdf`] is the scale trick of DESIGN.md: a TSDF built once in π³ units serves
//! every metric scale α, `d_α(x) = α · d₁(x / α)`.
//!
//! Storage is brick-major (8×8×8 voxels contiguous), so the 8 corners of a trilinear
//! lookup are usually within two cache lines.

use crate::geometry::SignedDistance;
use crate::mesh::TriangleMesh;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Rotation3, Vector3};
use rayon::prelude::*;
use std::collections::HashMap;
use std::num::NonZero;

/// Edge of a storage brick, voxels.
const BRICK: usize = 8;
const BRICK_SHIFT: usize = 3;
const BRICK_MASK: usize = BRICK - 1;
/// Voxels in a brick.
const BRICK_VOXELS: usize = BRICK * BRICK * BRICK;
/// The largest grid any builder makes (voxels); ~4 GiB of values and weights.
const MAX_VOXELS: usize = 1 << 29;
/// Batch queries are split into chunks of this many points for the thread pool.
const QUERY_CHUNK: usize = 4096;

/// A dense grid of truncated signed distances (`f32`) and fusion weights.
///
/// Voxel `(i, j, k)` has its centre at `origin + voxel_size · (i, j, k)`; the field is
/// the trilinear interpolant of the centre values, defined on the box spanned by the
/// centres, and `+truncation` outside it.
#[derive(Clone)]
pub struct Tsdf {
    origin: Vector3<f64>,
    voxel_size: f64,
    inv_voxel: f64,
    dims: [usize; 3],
    /// Bricks along each axis (`ceil(dims / 8)`); voxels past `dims` are padding.
    bricks: [usize; 3],
    truncation: f64,
    /// The field outside the grid: the truncation as stored (`f32`), so that the
    /// border of the grid and the space beyond it read the same.
    outside: f64,
    values: Vec<f32>,
    weights: Vec<f32>,
}

impl std::fmt::Debug for Tsdf {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tsdf")
            .field("origin", &self.origin)
            .field("voxel_size", &self.voxel_size)
            .field("dims", &self.dims)
            .field("truncation", &self.truncation)
            .finish_non_exhaustive()
    }
}

impl Tsdf {
    // ------------------------------------------------------------------ construction

    /// A grid of unobserved voxels (`+truncation`, weight 0).
    fn blank(origin: Vector3<f64>, voxel_size: f64, dims: [usize; 3], truncation: f64) -> Self {
        assert!(
            voxel_size.is_finite() && voxel_size > 0.0,
            "Tsdf: voxel size must be finite and positive, got {voxel_size}"
        );
        assert!(
            truncation.is_finite() && truncation > 0.0,
            "Tsdf: truncation must be finite and positive, got {truncation}"
        );
        assert!(
            origin.iter().all(|c| c.is_finite()),
            "Tsdf: origin must be finite"
        );
        let dims = dims.map(|n| n.max(2));
        let bricks = dims.map(|n| n.div_ceil(BRICK));
        let voxels = bricks
            .iter()
            .try_fold(BRICK_VOXELS, |acc, &b| acc.checked_mul(b))
            .filter(|&v| v <= MAX_VOXELS);
        let Some(voxels) = voxels else {
            panic!("Tsdf: grid {dims:?} at voxel {voxel_size} is larger than {MAX_VOXELS} voxels");
        };
        Self {
            origin,
            voxel_size,
            inv_voxel: 1.0 / voxel_size,
            dims,
            bricks,
            truncation,
            outside: f64::from(truncation as f32),
            values: vec![truncation as f32; voxels],
            weights: vec![0.0; voxels],
        }
    }

    /// A grid covering the box `[min, max]` grown by `margin` on every side.
    fn covering(
        min: Vector3<f64>,
        max: Vector3<f64>,
        voxel_size: f64,
        margin: f64,
        truncation: f64,
    ) -> Self {
        let margin = if margin.is_finite() {
            margin.max(0.0)
        } else {
            0.0
        };
        let origin = min - Vector3::repeat(margin);
        let extent = max - min + Vector3::repeat(2.0 * margin);
        let dims = [0, 1, 2].map(|a| {
            let cells = (extent[a] / voxel_size).ceil();
            // Saturating: absurd extents are caught by the size check in `blank`.
            (cells.min(1e12) as usize).saturating_add(1)
        });
        Self::blank(origin, voxel_size, dims, truncation)
    }

    /// A grid filled from a function of the voxel centre (clamped to `±truncation`,
    /// weight 1): analytic solids, tests. `dims` are at least 2 per axis.
    ///
    /// # Panics
    /// If `voxel_size` or `truncation` is not finite and positive, `origin` is not
    /// finite, or the grid would exceed 2²⁹ voxels.
    pub fn from_fn(
        origin: Vector3<f64>,
        voxel_size: f64,
        dims: [usize; 3],
        truncation: f64,
        f: impl Fn(&Vector3<f64>) -> f64 + Sync,
    ) -> Self {
        let mut tsdf = Self::blank(origin, voxel_size, dims, truncation);
        let layout = tsdf.layout();
        let trunc = truncation;
        tsdf.values
            .par_chunks_mut(BRICK_VOXELS)
            .zip(tsdf.weights.par_chunks_mut(BRICK_VOXELS))
            .enumerate()
            .for_each(|(b, (values, weights))| {
                for (local, [i, j, k]) in layout.brick_voxels(b) {
                    let d = f(&layout.centre(i, j, k));
                    values[local] = (if d.is_nan() {
                        trunc
                    } else {
                        d.clamp(-trunc, trunc)
                    }) as f32;
                    weights[local] = 1.0;
                }
            });
        tsdf
    }

    /// Fuses oriented surface samples (normals toward free space) into a TSDF covering
    /// their bounding box grown by `margin` (use at least `truncation`).
    ///
    /// The surfel radius `ρ` is chosen from the data: twice the median nearest-neighbour
    /// spacing of the samples, at least 2 voxels and at most `max(2 voxels,
    /// 2·truncation)`; see [`Tsdf::from_oriented_points_with_radius`] and the module
    /// documentation for the method. Samples or normals that are not finite, and zero
    /// normals, are ignored; `normals` pairs with `points` by index (extra entries of
    /// the longer slice are ignored).
    ///
    /// # Panics
    /// As [`Tsdf::from_fn`].
    pub fn from_oriented_points(
        points: &[Vector3<f64>],
        normals: &[Vector3<f64>],
        voxel_size: f64,
        truncation: f64,
        margin: f64,
    ) -> Self {
        let samples = oriented_samples(points, normals);
        let spacing = median_spacing(&samples.iter().map(|s| s.0).collect::<Vec<_>>());
        let lo = 2.0 * voxel_size;
        let hi = lo.max(2.0 * truncation);
        let radius = (2.0 * spacing.unwrap_or(0.0)).clamp(lo, hi);
        Self::fuse(&samples, voxel_size, truncation, margin, radius)
    }

    /// [`Tsdf::from_oriented_points`] with an explicit surfel radius `splat_radius`
    /// (tangential support of each sample; holes wider than about twice it stay free
    /// space, and a surface's border is extended by about it). A radius that is not
    /// finite and positive falls back to 2 voxels.
    ///
    /// # Panics
    /// As [`Tsdf::from_fn`].
    pub fn from_oriented_points_with_radius(
        points: &[Vector3<f64>],
        normals: &[Vector3<f64>],
        voxel_size: f64,
        truncation: f64,
        margin: f64,
        splat_radius: f64,
    ) -> Self {
        let samples = oriented_samples(points, normals);
        let radius = if splat_radius.is_finite() && splat_radius > 0.0 {
            splat_radius
        } else {
            2.0 * voxel_size
        };
        Self::fuse(&samples, voxel_size, truncation, margin, radius)
    }

    fn fuse(
        samples: &[(Vector3<f64>, Vector3<f64>)],
        voxel_size: f64,
        truncation: f64,
        margin: f64,
        radius: f64,
    ) -> Self {
        let (min, max) = bounds(samples.iter().map(|s| &s.0));
        let mut tsdf = Self::covering(min, max, voxel_size, margin, truncation);
        if samples.is_empty() {
            return tsdf;
        }
        let layout = tsdf.layout();
        let trunc = truncation;
        let rho2 = radius * radius;
        let sigma = 0.5 * radius;
        let inv_two_sigma2 = 1.0 / (2.0 * sigma * sigma);
        let extent =
            |n: &Vector3<f64>| n.map(|c| trunc * c.abs() + radius * (1.0 - c * c).max(0.0).sqrt());

        // (brick, sample) pairs for every brick a sample's cylinder box overlaps, then
        // sorted so that each brick's samples are contiguous and in input order.
        let mut pairs: Vec<(u32, u32)> = samples
            .par_iter()
            .enumerate()
            .fold(Vec::new, |mut acc, (s, (p, n))| {
                if let Some([lo, hi]) = layout.voxel_range(p, &extent(n)) {
                    let blo = lo.map(|v| v >> BRICK_SHIFT);
                    let bhi = hi.map(|v| v >> BRICK_SHIFT);
                    for bk in blo[2]..=bhi[2] {
                        for bj in blo[1]..=bhi[1] {
                            for bi in blo[0]..=bhi[0] {
                                acc.push((layout.brick_id(bi, bj, bk) as u32, s as u32));
                            }
                        }
                    }
                }
                acc
            })
            .flatten()
            .collect();
        pairs.par_sort_unstable();
        let brick_count = layout.brick_count();
        let mut offsets = vec![0usize; brick_count + 1];
        for &(b, _) in &pairs {
            offsets[b as usize + 1] += 1;
        }
        for b in 0..brick_count {
            offsets[b + 1] += offsets[b];
        }

        tsdf.values
            .par_chunks_mut(BRICK_VOXELS)
            .zip(tsdf.weights.par_chunks_mut(BRICK_VOXELS))
            .enumerate()
            .for_each(|(b, (values, weights))| {
                let list = &pairs[offsets[b]..offsets[b + 1]];
                if list.is_empty() {
                    return;
                }
                let [bi, bj, bk] = layout.brick_coords(b);
                let base = [bi << BRICK_SHIFT, bj << BRICK_SHIFT, bk << BRICK_SHIFT];
                let top = [0, 1, 2].map(|a| (base[a] + BRICK).min(layout.dims[a]) - 1);
                // Per voxel: smallest |x − p|² so far, Σw and Σw·d relative to it, and
                // the tangential confidence.
                let mut nearest = [f64::INFINITY; BRICK_VOXELS];
                let mut sum_w = [0.0f64; BRICK_VOXELS];
                let mut sum_wd = [0.0f64; BRICK_VOXELS];
                let mut confidence = [0.0f64; BRICK_VOXELS];
                for &(_, s) in list {
                    let (p, n) = &samples[s as usize];
                    let Some([lo, hi]) = layout.voxel_range(p, &extent(n)) else {
                        continue;
                    };
                    let lo = [0, 1, 2].map(|a| lo[a].max(base[a]));
                    let hi = [0, 1, 2].map(|a| hi[a].min(top[a]));
                    for k in lo[2]..=hi[2] {
                        for j in lo[1]..=hi[1] {
                            let row = ((k & BRICK_MASK) << 6) | ((j & BRICK_MASK) << 3);
                            for i in lo[0]..=hi[0] {
                                let r = layout.centre(i, j, k) - p;
                                let d = n.dot(&r);
                                if d.abs() > trunc {
                                    continue;
                                }
                                let r2 = r.norm_squared();
                                let t2 = r2 - d * d;
                                if t2 > rho2 {
                                    continue;
                                }
                                let v = row | (i & BRICK_MASK);
                                if r2 >= nearest[v] {
                                    let w = ((nearest[v] - r2) * inv_two_sigma2).exp();
                                    sum_w[v] += w;
                                    sum_wd[v] += w * d;
                                } else {
                                    let rescale = ((r2 - nearest[v]) * inv_two_sigma2).exp();
                                    sum_w[v] = sum_w[v] * rescale + 1.0;
                                    sum_wd[v] = sum_wd[v] * rescale + d;
                                    nearest[v] = r2;
                                }
                                confidence[v] += 1.0 - 0.5 * t2 / rho2;
                            }
                        }
                    }
                }
                for v in 0..BRICK_VOXELS {
                    if confidence[v] > 0.0 {
                        values[v] = (sum_wd[v] / sum_w[v]).clamp(-trunc, trunc) as f32;
                        weights[v] = confidence[v] as f32;
                    }
                }
            });
        tsdf
    }

    /// Exact narrow-band signed distance to a triangle mesh: `|d| ≤ band` exactly (up
    /// to `f32`), `±band` beyond, over the vertices' bounding box grown by `margin`;
    /// the truncation is `band`. The sign is that of the angle-weighted pseudo-normal
    /// of the closest feature: faces must be consistently wound with normals toward
    /// free space (counter-clockwise seen from outside). Works for closed solids and
    /// for open sheets (the side the normals face is outside). Degenerate triangles are
    /// ignored; every voxel gets weight 1.
    ///
    /// # Panics
    /// As [`Tsdf::from_fn`].
    pub fn from_mesh(mesh: &TriangleMesh, voxel_size: f64, band: f64, margin: f64) -> Self {
        let triangles = MeshTriangles::new(mesh);
        let (min, max) = bounds(triangles.tris.iter().flat_map(|t| [&t.a, &t.b, &t.c]));
        MeshTsdfSteps::from_triangles(triangles, min, max, voxel_size, band, margin).whole()
    }

    /// As [`Tsdf::from_mesh`], over the given box only (a terrain's ground polygon may
    /// reach far beyond the region where distances are queried).
    pub fn from_mesh_in_box(
        mesh: &TriangleMesh,
        voxel_size: f64,
        band: f64,
        min: Vector3<f64>,
        max: Vector3<f64>,
    ) -> Self {
        MeshTsdfSteps::in_box(mesh, voxel_size, band, min, max).whole()
    }

    /// The union of two fields over one grid: the smaller value at every voxel (CSG
    /// union). Each field must be right on its own (closed, non-overlapping solids); the
    /// union is then right where one mesh of overlapping solids is not: a face of one solid
    /// inside another (a box's bottom on the ground) is no surface of the union.
    ///
    /// # Panics
    /// When the grids differ (origin, voxel size, dims or truncation).
    pub fn union_with(&mut self, other: &Tsdf) {
        assert!(
            self.origin == other.origin
                && self.voxel_size == other.voxel_size
                && self.dims == other.dims
                && self.truncation == other.truncation,
            "union of TSDFs over different grids"
        );
        for (a, b) in self.values.iter_mut().zip(&other.values) {
            *a = a.min(*b);
        }
        for (a, b) in self.weights.iter_mut().zip(&other.weights) {
            *a = a.max(*b);
        }
    }

    // ------------------------------------------------------------------ accessors

    /// World position of the centre of voxel `(0, 0, 0)`.
    pub fn origin(&self) -> Vector3<f64> {
        self.origin
    }

    /// Edge of a voxel (world units).
    pub fn voxel_size(&self) -> f64 {
        self.voxel_size
    }

    /// Voxels along x, y, z.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Stored distances are clamped to `±truncation`; outside the grid, and where
    /// unobserved, the field is `+truncation` (rounded to `f32`, as stored).
    pub fn truncation(&self) -> f64 {
        self.truncation
    }

    /// World position of the centre of voxel `(i, j, k)`.
    pub fn voxel_centre(&self, i: usize, j: usize, k: usize) -> Vector3<f64> {
        self.layout().centre(i, j, k)
    }

    /// Stored value of voxel `(i, j, k)`; `None` outside the grid.
    pub fn value(&self, i: usize, j: usize, k: usize) -> Option<f32> {
        self.in_grid(i, j, k)
            .then(|| self.values[self.index(i, j, k)])
    }

    /// Fusion weight of voxel `(i, j, k)` (0: unobserved); `None` outside the grid.
    pub fn weight(&self, i: usize, j: usize, k: usize) -> Option<f32> {
        self.in_grid(i, j, k)
            .then(|| self.weights[self.index(i, j, k)])
    }

    /// Number of voxels with a non-zero weight.
    pub fn observed_voxels(&self) -> usize {
        let layout = self.layout();
        (0..layout.brick_count())
            .into_par_iter()
            .map(|b| {
                layout
                    .brick_voxels(b)
                    .filter(|(local, _)| self.weights[b * BRICK_VOXELS + local] > 0.0)
                    .count()
            })
            .sum()
    }

    // ------------------------------------------------------------------ queries

    /// Trilinear signed distance at `p`; `+truncation` outside the grid (and for a
    /// point that is not finite).
    #[inline]
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        match self.locate(p) {
            Some((cell, f)) => {
                let c = self.corners(cell);
                trilinear(&c, f)
            }
            None => self.outside,
        }
    }

    /// Trilinear signed distance at `p` and the exact gradient of the trilinear
    /// interpolant (continuous inside a cell, may jump across cell faces);
    /// `(+truncation, 0)` outside the grid.
    #[inline]
    pub fn distance_and_gradient(&self, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
        match self.locate(p) {
            Some((cell, f)) => {
                let c = self.corners(cell);
                let (d, g) = trilinear_with_gradient(&c, f);
                (d, g * self.inv_voxel)
            }
            None => (self.outside, Vector3::zeros()),
        }
    }

    /// [`Tsdf::distance`] of every point, in parallel.
    ///
    /// # Panics
    /// If `out.len() != points.len()`.
    pub fn distances(&self, points: &[Vector3<f64>], out: &mut [f64]) {
        assert_eq!(points.len(), out.len(), "Tsdf::distances: length mismatch");
        batch_distances(points, out, |p| self.distance(p));
    }

    /// [`Tsdf::distance_and_gradient`] of every point, in parallel.
    ///
    /// # Panics
    /// If the three slices differ in length.
    pub fn distances_and_gradients(
        &self,
        points: &[Vector3<f64>],
        distances: &mut [f64],
        gradients: &mut [Vector3<f64>],
    ) {
        assert_eq!(points.len(), distances.len(), "Tsdf: length mismatch");
        assert_eq!(points.len(), gradients.len(), "Tsdf: length mismatch");
        batch_distances_and_gradients(points, distances, gradients, |p| {
            self.distance_and_gradient(p)
        });
    }

    // ------------------------------------------------------------------ internals

    fn layout(&self) -> Layout {
        Layout {
            origin: self.origin,
            voxel_size: self.voxel_size,
            inv_voxel: self.inv_voxel,
            dims: self.dims,
            bricks: self.bricks,
        }
    }

    fn in_grid(&self, i: usize, j: usize, k: usize) -> bool {
        i < self.dims[0] && j < self.dims[1] && k < self.dims[2]
    }

    #[inline]
    fn index(&self, i: usize, j: usize, k: usize) -> usize {
        let b = ((k >> BRICK_SHIFT) * self.bricks[1] + (j >> BRICK_SHIFT)) * self.bricks[0]
            + (i >> BRICK_SHIFT);
        (b * BRICK_VOXELS) | ((k & BRICK_MASK) << 6) | ((j & BRICK_MASK) << 3) | (i & BRICK_MASK)
    }

    /// The cell holding `p` (its lowest corner) and the fractional position in it.
    #[inline]
    fn locate(&self, p: &Vector3<f64>) -> Option<([usize; 3], [f64; 3])> {
        let g = (p - self.origin) * self.inv_voxel;
        let mut cell = [0usize; 3];
        let mut frac = [0.0f64; 3];
        for a in 0..3 {
            let x = g[a];
            let last = self.dims[a] - 1;
            // Also rejects NaN.
            if !(x >= 0.0 && x <= last as f64) {
                return None;
            }
            let i = (x as usize).min(last - 1);
            cell[a] = i;
            frac[a] = x - i as f64;
        }
        Some((cell, frac))
    }

    /// Values at the 8 corners of a cell, x fastest: 000 100 010 110 001 101 011 111.
    #[inline]
    fn corners(&self, [i, j, k]: [usize; 3]) -> [f64; 8] {
        let v = &self.values;
        if (i & BRICK_MASK) != BRICK_MASK
            && (j & BRICK_MASK) != BRICK_MASK
            && (k & BRICK_MASK) != BRICK_MASK
        {
            // All 8 corners in one brick.
            let base = self.index(i, j, k);
            let c = &v[base..base + 74];
            [c[0], c[1], c[8], c[9], c[64], c[65], c[72], c[73]].map(f64::from)
        } else {
            [
                (0, 0, 0),
                (1, 0, 0),
                (0, 1, 0),
                (1, 1, 0),
                (0, 0, 1),
                (1, 0, 1),
                (0, 1, 1),
                (1, 1, 1),
            ]
            .map(|(di, dj, dk)| f64::from(v[self.index(i + di, j + dj, k + dk)]))
        }
    }
}

impl SignedDistance for Tsdf {
    fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        self.distance(p)
    }
}

#[inline]
fn trilinear(c: &[f64; 8], [fx, fy, fz]: [f64; 3]) -> f64 {
    let c00 = c[0] + fx * (c[1] - c[0]);
    let c10 = c[2] + fx * (c[3] - c[2]);
    let c01 = c[4] + fx * (c[5] - c[4]);
    let c11 = c[6] + fx * (c[7] - c[6]);
    let c0 = c00 + fy * (c10 - c00);
    let c1 = c01 + fy * (c11 - c01);
    c0 + fz * (c1 - c0)
}

/// Value and gradient with respect to the fractional cell coordinates.
#[inline]
fn trilinear_with_gradient(c: &[f64; 8], [fx, fy, fz]: [f64; 3]) -> (f64, Vector3<f64>) {
    let dx00 = c[1] - c[0];
    let dx10 = c[3] - c[2];
    let dx01 = c[5] - c[4];
    let dx11 = c[7] - c[6];
    let c00 = c[0] + fx * dx00;
    let c10 = c[2] + fx * dx10;
    let c01 = c[4] + fx * dx01;
    let c11 = c[6] + fx * dx11;
    let c0 = c00 + fy * (c10 - c00);
    let c1 = c01 + fy * (c11 - c01);
    let d = c0 + fz * (c1 - c0);
    let gx0 = dx00 + fy * (dx10 - dx00);
    let gx1 = dx01 + fy * (dx11 - dx01);
    let gx = gx0 + fz * (gx1 - gx0);
    let gy = (c10 - c00) + fz * ((c11 - c01) - (c10 - c00));
    let gz = c1 - c0;
    (d, Vector3::new(gx, gy, gz))
}

// ---------------------------------------------------------------------- scale trick

/// The TSDF of the scene scaled by `alpha` about the origin, without rebuilding it:
/// `d_α(x) = α · d₁(x / α)`, `∇d_α(x) = ∇d₁(x / α)` (DESIGN.md "Math notes"). Build the
/// [`Tsdf`] once in π³ units; every candidate metric scale α reads it through this.
/// `alpha` must be positive.
#[derive(Clone, Copy, Debug)]
pub struct ScaledTsdf<'a> {
    pub tsdf: &'a Tsdf,
    pub alpha: f64,
}

impl<'a> ScaledTsdf<'a> {
    /// Wraps `tsdf` at scale `alpha`.
    pub fn new(tsdf: &'a Tsdf, alpha: f64) -> Self {
        Self { tsdf, alpha }
    }

    /// `α · d₁(x / α)`.
    #[inline]
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        self.alpha * self.tsdf.distance(&(p / self.alpha))
    }

    /// `(α · d₁(x / α), ∇d₁(x / α))`.
    #[inline]
    pub fn distance_and_gradient(&self, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
        let (d, g) = self.tsdf.distance_and_gradient(&(p / self.alpha));
        (self.alpha * d, g)
    }

    /// [`ScaledTsdf::distance`] of every point, in parallel.
    ///
    /// # Panics
    /// If `out.len() != points.len()`.
    pub fn distances(&self, points: &[Vector3<f64>], out: &mut [f64]) {
        assert_eq!(
            points.len(),
            out.len(),
            "ScaledTsdf::distances: length mismatch"
        );
        batch_distances(points, out, |p| self.distance(p));
    }
    /// [`ScaledTsdf::distance_and_gradient`] of every point, in parallel.
    ///
    /// # Panics
    /// If the three slices differ in length.
    pub fn distances_and_gradients(
        &self,
        points: &[Vector3<f64>],
        distances: &mut [f64],
        gradients: &mut [Vector3<f64>],
    ) {
        assert_eq!(points.len(), distances.len(), "ScaledTsdf: length mismatch");
        assert_eq!(points.len(), gradients.len(), "ScaledTsdf: length mismatch");
        batch_distances_and_gradients(points, distances, gradients, |p| {
            self.distance_and_gradient(p)
        });
    }
}

impl SignedDistance for ScaledTsdf<'_> {
    fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        self.distance(p)
    }
}

// ---------------------------------------------------------------------- grid layout

/// [`Tsdf::from_mesh_in_box`] a few bricks (8³ voxels) at a time, for a caller that must
/// return often (the studio in the browser): the same grid, bit for bit, whatever the
/// steps, since every brick is computed on its own.
pub struct MeshTsdfSteps {
    tsdf: Tsdf,
    triangles: MeshTriangles,
    /// `None` for a mesh without triangles (every voxel stays `+band`, weight 0).
    bvh: Option<Bvh>,
    band: f64,
    /// Bricks filled so far, in storage order.
    done: usize,
}

impl MeshTsdfSteps {
    /// The grid over `[min, max]`, nothing filled yet (see [`Tsdf::from_mesh_in_box`]).
    ///
    /// # Panics
    /// As [`Tsdf::from_fn`].
    pub fn in_box(
        mesh: &TriangleMesh,
        voxel_size: f64,
        band: f64,
        min: Vector3<f64>,
        max: Vector3<f64>,
    ) -> Self {
        Self::from_triangles(MeshTriangles::new(mesh), min, max, voxel_size, band, 0.0)
    }

    fn from_triangles(
        triangles: MeshTriangles,
        min: Vector3<f64>,
        max: Vector3<f64>,
        voxel_size: f64,
        band: f64,
        margin: f64,
    ) -> Self {
        let tsdf = Tsdf::covering(min, max, voxel_size, margin, band);
        let bvh = (!triangles.tris.is_empty()).then(|| Bvh::new(&triangles.tris));
        Self {
            tsdf,
            triangles,
            bvh,
            band,
            done: 0,
        }
    }

    /// Bricks in the grid.
    pub fn bricks(&self) -> usize {
        self.tsdf.values.len() / BRICK_VOXELS
    }

    /// Bricks filled so far.
    pub fn bricks_done(&self) -> usize {
        if self.bvh.is_none() {
            self.bricks()
        } else {
            self.done
        }
    }

    /// Fills up to `bricks` more bricks (in parallel); `true` when the grid is complete.
    pub fn step(&mut self, bricks: usize) -> bool {
        let total = self.bricks();
        let Some(bvh) = &self.bvh else {
            return true;
        };
        let start = self.done;
        let end = start.saturating_add(bricks.max(1)).min(total);
        let layout = self.tsdf.layout();
        let voxel_size = layout.voxel_size;
        let band = self.band;
        let half_diagonal = 0.5 * (BRICK - 1) as f64 * voxel_size * 3f64.sqrt();
        let band2 = band * band;
        // Flood fill of the sign beyond the band is exact when the band is wider than a
        // voxel step (no surface between two neighbours both beyond the band).
        let flood = band > voxel_size;
        let tris = &self.triangles.tris;
        let range = start * BRICK_VOXELS..end * BRICK_VOXELS;
        self.tsdf.values[range.clone()]
            .par_chunks_mut(BRICK_VOXELS)
            .zip(self.tsdf.weights[range].par_chunks_mut(BRICK_VOXELS))
            .enumerate()
            .for_each(|(i, (values, weights))| {
                let b = start + i;
                let [bi, bj, bk] = layout.brick_coords(b);
                let base = [bi << BRICK_SHIFT, bj << BRICK_SHIFT, bk << BRICK_SHIFT];
                let centre = layout.origin
                    + Vector3::new(base[0] as f64, base[1] as f64, base[2] as f64) * voxel_size
                    + Vector3::repeat(0.5 * (BRICK - 1) as f64 * voxel_size);
                let Some(hit) = bvh.nearest(tris, &centre, f64::INFINITY) else {
                    return;
                };
                if hit.d2.sqrt() > band + half_diagonal {
                    let v = (hit.sign * band) as f32;
                    for (local, _) in layout.brick_voxels(b) {
                        values[local] = v;
                        weights[local] = 1.0;
                    }
                    return;
                }
                let mut candidates = Vec::new();
                bvh.within(&centre, band + half_diagonal, &mut candidates);
                // 0: unknown (beyond the band), ±1: sign.
                let mut sign = [0i8; BRICK_VOXELS];
                let mut inside_grid = [false; BRICK_VOXELS];
                let mut in_band = [false; BRICK_VOXELS];
                for (local, [i, j, k]) in layout.brick_voxels(b) {
                    inside_grid[local] = true;
                    weights[local] = 1.0;
                    let x = layout.centre(i, j, k);
                    let mut best: Option<Hit> = None;
                    let mut best_d2 = band2;
                    for &t in &candidates {
                        let tri = &tris[t as usize];
                        if tri.aabb_distance2(&x) > best_d2 {
                            continue;
                        }
                        let (q, feature) = tri.closest(&x);
                        let d2 = (x - q).norm_squared();
                        if d2 <= best_d2 {
                            best_d2 = d2;
                            best = Some(Hit {
                                d2,
                                sign: tri.sign(&x, &q, feature),
                            });
                        }
                    }
                    if let Some(hit) = best {
                        values[local] = (hit.sign * hit.d2.sqrt()) as f32;
                        sign[local] = if hit.sign < 0.0 { -1 } else { 1 };
                        in_band[local] = true;
                    }
                }
                if flood {
                    flood_fill_signs(&mut sign, &inside_grid);
                }
                for (local, [i, j, k]) in layout.brick_voxels(b) {
                    if in_band[local] {
                        continue;
                    }
                    let s = match sign[local] {
                        0 => bvh
                            .nearest(tris, &layout.centre(i, j, k), f64::INFINITY)
                            .map_or(1.0, |h| h.sign),
                        s => f64::from(s),
                    };
                    values[local] = (s * band) as f32;
                }
            });
        self.done = end;
        end >= total
    }

    /// The grid (complete once [`Self::step`] said so).
    pub fn finish(self) -> Tsdf {
        self.tsdf
    }

    /// Every brick at once.
    fn whole(mut self) -> Tsdf {
        self.step(usize::MAX);
        self.tsdf
    }
}

/// The geometry of a grid, copied out so builders can borrow it while writing values.
#[derive(Clone, Copy)]
struct Layout {
    origin: Vector3<f64>,
    voxel_size: f64,
    inv_voxel: f64,
    dims: [usize; 3],
    bricks: [usize; 3],
}

impl Layout {
    #[inline]
    fn centre(&self, i: usize, j: usize, k: usize) -> Vector3<f64> {
        self.origin + Vector3::new(i as f64, j as f64, k as f64) * self.voxel_size
    }

    fn brick_count(&self) -> usize {
        self.bricks[0] * self.bricks[1] * self.bricks[2]
    }

    fn brick_id(&self, bi: usize, bj: usize, bk: usize) -> usize {
        (bk * self.bricks[1] + bj) * self.bricks[0] + bi
    }

    fn brick_coords(&self, b: usize) -> [usize; 3] {
        let [nx, ny, _] = self.bricks;
        [b % nx, (b / nx) % ny, b / (nx * ny)]
    }

    /// `(local index, [i, j, k])` of the voxels of brick `b` that lie in the grid.
    fn brick_voxels(&self, b: usize) -> impl Iterator<Item = (usize, [usize; 3])> + use<> {
        let [bi, bj, bk] = self.brick_coords(b);
        let base = [bi << BRICK_SHIFT, bj << BRICK_SHIFT, bk << BRICK_SHIFT];
        let n = [0, 1, 2].map(|a| (self.dims[a] - base[a]).min(BRICK));
        (0..n[2]).flat_map(move |dk| {
            (0..n[1]).flat_map(move |dj| {
                (0..n[0]).map(move |di| {
                    (
                        (dk << 6) | (dj << 3) | di,
                        [base[0] + di, base[1] + dj, base[2] + dk],
                    )
                })
            })
        })
    }

    /// Voxel index range (inclusive) of the voxel centres within the box
    /// `p ± extent`, clipped to the grid; `None` when empty.
    fn voxel_range(&self, p: &Vector3<f64>, extent: &Vector3<f64>) -> Option<[[usize; 3]; 2]> {
        if !p.iter().chain(extent.iter()).all(|c| c.is_finite()) {
            return None;
        }
        let mut lo = [0usize; 3];
        let mut hi = [0usize; 3];
        for a in 0..3 {
            let l = ((p[a] - extent[a] - self.origin[a]) * self.inv_voxel)
                .ceil()
                .max(0.0);
            let h = ((p[a] + extent[a] - self.origin[a]) * self.inv_voxel)
                .floor()
                .min((self.dims[a] - 1) as f64);
            if l.is_nan() || h.is_nan() || l > h {
                return None;
            }
            lo[a] = l as usize;
            hi[a] = h as usize;
        }
        Some([lo, hi])
    }
}

/// Spreads known signs (±1) to the unknown (0) voxels of a brick, 6-connected, in
/// breadth-first order; voxels outside the grid neither receive nor pass a sign.
fn flood_fill_signs(sign: &mut [i8; BRICK_VOXELS], inside: &[bool; BRICK_VOXELS]) {
    let mut queue: Vec<usize> = (0..BRICK_VOXELS).filter(|&v| sign[v] != 0).collect();
    let mut head = 0;
    while head < queue.len() {
        let v = queue[head];
        head += 1;
        let (i, j, k) = (v & 7, (v >> 3) & 7, v >> 6);
        let s = sign[v];
        let mut visit = |u: usize| {
            if inside[u] && sign[u] == 0 {
                sign[u] = s;
                queue.push(u);
            }
        };
        if i > 0 {
            visit(v - 1);
        }
        if i < 7 {
            visit(v + 1);
        }
        if j > 0 {
            visit(v - 8);
        }
        if j < 7 {
            visit(v + 8);
        }
        if k > 0 {
            visit(v - 64);
        }
        if k < 7 {
            visit(v + 64);
        }
    }
}

// ---------------------------------------------------------------------- point helpers

/// Finite samples with unit normals.
fn oriented_samples(
    points: &[Vector3<f64>],
    normals: &[Vector3<f64>],
) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    points
        .iter()
        .zip(normals)
        .filter(|(p, n)| p.iter().chain(n.iter()).all(|c| c.is_finite()))
        .filter_map(|(p, n)| {
            let len = n.norm();
            (len > 1e-12).then(|| (*p, n / len))
        })
        .collect()
}

/// Bounding box of some points; the unit box at the origin when there are none.
fn bounds<'a>(points: impl Iterator<Item = &'a Vector3<f64>>) -> (Vector3<f64>, Vector3<f64>) {
    let mut min = Vector3::repeat(f64::INFINITY);
    let mut max = Vector3::repeat(f64::NEG_INFINITY);
    for p in points {
        min = min.inf(p);
        max = max.sup(p);
    }
    if min.x <= max.x {
        (min, max)
    } else {
        (Vector3::zeros(), Vector3::zeros())
    }
}

/// Median distance from a sample of the points to their nearest other point.
fn median_spacing(points: &[Vector3<f64>]) -> Option<f64> {
    if points.len() < 2 {
        return None;
    }
    // A fixed, generic rotation: scans are full of axis-aligned planes, and exact ties
    // on a split axis unbalance the k-d tree (see `geometry::PointIndex`).
    let frame = Rotation3::from_euler_angles(0.4137, -0.9012, 1.1731);
    let coords: Vec<[f64; 3]> = points
        .par_iter()
        .map(|p| {
            let q = frame * p;
            [q.x, q.y, q.z]
        })
        .collect();
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&coords);
    let step = (coords.len() / 2048).max(1);
    let two = NonZero::new(2)?;
    let mut d: Vec<f64> = coords
        .par_iter()
        .step_by(step)
        .filter_map(|q| {
            let found = tree.nearest_n::<SquaredEuclidean>(q, two);
            found.get(1).map(|n| n.distance.sqrt())
        })
        .collect();
    if d.is_empty() {
        return None;
    }
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*m)
}

// ---------------------------------------------------------------------- mesh helpers

/// Closest feature of a triangle: the face, an edge (ab, bc, ca) or a vertex (a, b, c).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Feature {
    Face = 0,
    EdgeAb = 1,
    EdgeBc = 2,
    EdgeCa = 3,
    VertexA = 4,
    VertexB = 5,
    VertexC = 6,
}

/// A triangle with the pseudo-normals of its 7 features (indexed by [`Feature`]).
struct Triangle {
    a: Vector3<f64>,
    b: Vector3<f64>,
    c: Vector3<f64>,
    min: Vector3<f64>,
    max: Vector3<f64>,
    pseudo_normals: [Vector3<f64>; 7],
}

impl Triangle {
    fn centroid(&self) -> Vector3<f64> {
        (self.a + self.b + self.c) / 3.0
    }

    #[inline]
    fn aabb_distance2(&self, p: &Vector3<f64>) -> f64 {
        aabb_distance2(&self.min, &self.max, p)
    }

    /// Sign of `p` from the pseudo-normal of the feature holding its closest point `q`;
    /// on the surface (or on a degenerate feature) `+1`.
    #[inline]
    fn sign(&self, p: &Vector3<f64>, q: &Vector3<f64>, feature: Feature) -> f64 {
        if (p - q).dot(&self.pseudo_normals[feature as usize]) < 0.0 {
            -1.0
        } else {
            1.0
        }
    }

    /// Closest point of the triangle to `p` and its feature (Ericson, "Real-Time
    /// Collision Detection", §5.1.5, by Voronoi regions).
    #[inline]
    fn closest(&self, p: &Vector3<f64>) -> (Vector3<f64>, Feature) {
        let (a, b, c) = (&self.a, &self.b, &self.c);
        let ab = b - a;
        let ac = c - a;
        let ap = p - a;
        let d1 = ab.dot(&ap);
        let d2 = ac.dot(&ap);
        if d1 <= 0.0 && d2 <= 0.0 {
            return (*a, Feature::VertexA);
        }
        let bp = p - b;
        let d3 = ab.dot(&bp);
        let d4 = ac.dot(&bp);
        if d3 >= 0.0 && d4 <= d3 {
            return (*b, Feature::VertexB);
        }
        let vc = d1 * d4 - d3 * d2;
        if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
            let v = d1 / (d1 - d3);
            return (a + ab * v, Feature::EdgeAb);
        }
        let cp = p - c;
        let d5 = ab.dot(&cp);
        let d6 = ac.dot(&cp);
        if d6 >= 0.0 && d5 <= d6 {
            return (*c, Feature::VertexC);
        }
        let vb = d5 * d2 - d1 * d6;
        if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
            let w = d2 / (d2 - d6);
            return (a + ac * w, Feature::EdgeCa);
        }
        let va = d3 * d6 - d5 * d4;
        if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
            let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
            return (b + (c - b) * w, Feature::EdgeBc);
        }
        let denom = 1.0 / (va + vb + vc);
        let v = vb * denom;
        let w = vc * denom;
        (a + ab * v + ac * w, Feature::Face)
    }
}

#[inline]
fn aabb_distance2(min: &Vector3<f64>, max: &Vector3<f64>, p: &Vector3<f64>) -> f64 {
    let mut d2 = 0.0;
    for a in 0..3 {
        let e = (min[a] - p[a]).max(p[a] - max[a]).max(0.0);
        d2 += e * e;
    }
    d2
}

/// A face kept for the distance field: indices, corners, unit normal.
type KeptFace = ([u32; 3], [Vector3<f64>; 3], Vector3<f64>);

/// The non-degenerate triangles of a mesh with their pseudo-normals.
struct MeshTriangles {
    tris: Vec<Triangle>,
}

impl MeshTriangles {
    fn new(mesh: &TriangleMesh) -> Self {
        let nv = mesh.vertices.len();
        let corners = |f: &[u32; 3]| -> Option<[Vector3<f64>; 3]> {
            let [a, b, c] = f.map(|i| mesh.vertices.get(i as usize).map(|p| p.coords));
            let (a, b, c) = (a?, b?, c?);
            [a, b, c]
                .iter()
                .all(|p| p.iter().all(|x| x.is_finite()))
                .then_some([a, b, c])
        };
        // Faces kept, with their unit normals.
        let mut kept: Vec<KeptFace> = Vec::new();
        for f in &mesh.faces {
            let Some([a, b, c]) = corners(f) else {
                continue;
            };
            let cross = (b - a).cross(&(c - a));
            let scale = (b - a).norm_squared().max((c - a).norm_squared());
            let len = cross.norm();
            if !(len > 1e-12 * scale && len > 0.0) {
                continue;
            }
            kept.push((*f, [a, b, c], cross / len));
        }
        let mut vertex_normals = vec![Vector3::zeros(); nv];
        let mut edge_normals: HashMap<(u32, u32), Vector3<f64>> = HashMap::new();
        for (f, p, n) in &kept {
            for k in 0..3 {
                let (u, w) = (p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]);
                let cos = u.dot(&w) / (u.norm() * w.norm());
                vertex_normals[f[k] as usize] += n * cos.clamp(-1.0, 1.0).acos();
                let (i, j) = (f[k], f[(k + 1) % 3]);
                *edge_normals
                    .entry((i.min(j), i.max(j)))
                    .or_insert_with(Vector3::zeros) += n;
            }
        }
        let edge = |i: u32, j: u32| {
            edge_normals
                .get(&(i.min(j), i.max(j)))
                .copied()
                .unwrap_or_default()
        };
        let tris = kept
            .iter()
            .map(|(f, [a, b, c], n)| Triangle {
                a: *a,
                b: *b,
                c: *c,
                min: a.inf(b).inf(c),
                max: a.sup(b).sup(c),
                pseudo_normals: [
                    *n,
                    edge(f[0], f[1]),
                    edge(f[1], f[2]),
                    edge(f[2], f[0]),
                    vertex_normals[f[0] as usize],
                    vertex_normals[f[1] as usize],
                    vertex_normals[f[2] as usize],
                ],
            })
            .collect();
        Self { tris }
    }
}

/// Result of a nearest-triangle query: squared distance and the pseudo-normal sign.
#[derive(Clone, Copy, Debug)]
struct Hit {
    d2: f64,
    sign: f64,
}

/// A bounding-volume hierarchy over triangles (median split on the longest axis of the
/// centroids; leaves of at most 4).
struct Bvh {
    nodes: Vec<BvhNode>,
    /// Triangle indices in leaf order.
    order: Vec<u32>,
}

struct BvhNode {
    min: Vector3<f64>,
    max: Vector3<f64>,
    /// Leaf: `order[start..start + count]`; inner node (`count == 0`): children at
    /// `start` and `start + 1`.
    start: u32,
    count: u32,
}

const BVH_LEAF: usize = 4;

impl Bvh {
    fn new(tris: &[Triangle]) -> Self {
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let mut nodes = vec![BvhNode {
            min: Vector3::zeros(),
            max: Vector3::zeros(),
            start: 0,
            count: 0,
        }];
        // (node, range of `order`)
        let mut stack = vec![(0usize, 0usize, order.len())];
        while let Some((node, lo, hi)) = stack.pop() {
            let slice = &mut order[lo..hi];
            let (mut min, mut max) = (
                Vector3::repeat(f64::INFINITY),
                Vector3::repeat(f64::NEG_INFINITY),
            );
            let (mut cmin, mut cmax) = (min, max);
            for &t in slice.iter() {
                let t = &tris[t as usize];
                min = min.inf(&t.min);
                max = max.sup(&t.max);
                let c = t.centroid();
                cmin = cmin.inf(&c);
                cmax = cmax.sup(&c);
            }
            nodes[node].min = min;
            nodes[node].max = max;
            if slice.len() <= BVH_LEAF {
                nodes[node].start = lo as u32;
                nodes[node].count = slice.len() as u32;
                continue;
            }
            let axis = (cmax - cmin).imax();
            let mid = slice.len() / 2;
            slice.select_nth_unstable_by(mid, |&x, &y| {
                tris[x as usize].centroid()[axis].total_cmp(&tris[y as usize].centroid()[axis])
            });
            let left = nodes.len();
            for _ in 0..2 {
                nodes.push(BvhNode {
                    min: Vector3::zeros(),
                    max: Vector3::zeros(),
                    start: 0,
                    count: 0,
                });
            }
            nodes[node].start = left as u32;
            nodes[node].count = 0;
            stack.push((left, lo, lo + mid));
            stack.push((left + 1, lo + mid, hi));
        }
        Self { nodes, order }
    }

    /// Nearest triangle to `p` closer than `max_distance`, with its sign at `p`.
    fn nearest(&self, tris: &[Triangle], p: &Vector3<f64>, max_distance: f64) -> Option<Hit> {
        let mut best_d2 = max_distance * max_distance;
        let mut best: Option<Hit> = None;
        let mut stack: Vec<(u32, f64)> = Vec::with_capacity(64);
        let root = self.nodes.first()?;
        stack.push((0, aabb_distance2(&root.min, &root.max, p)));
        while let Some((n, lower)) = stack.pop() {
            if lower > best_d2 {
                continue;
            }
            let node = &self.nodes[n as usize];
            if node.count > 0 {
                let s = node.start as usize;
                for &t in &self.order[s..s + node.count as usize] {
                    let tri = &tris[t as usize];
                    if tri.aabb_distance2(p) > best_d2 {
                        continue;
                    }
                    let (q, feature) = tri.closest(p);
                    let d2 = (p - q).norm_squared();
                    if d2 <= best_d2 {
                        best_d2 = d2;
                        best = Some(Hit {
                            d2,
                            sign: tri.sign(p, &q, feature),
                        });
                    }
                }
            } else {
                let (l, r) = (node.start, node.start + 1);
                let dl =
                    aabb_distance2(&self.nodes[l as usize].min, &self.nodes[l as usize].max, p);
                let dr =
                    aabb_distance2(&self.nodes[r as usize].min, &self.nodes[r as usize].max, p);
                // Nearer child on top of the stack.
                if dl < dr {
                    stack.push((r, dr));
                    stack.push((l, dl));
                } else {
                    stack.push((l, dl));
                    stack.push((r, dr));
                }
            }
        }
        best
    }

    /// Appends the triangles whose bounding box is within `radius` of `p`, in index
    /// order.
    fn within(&self, p: &Vector3<f64>, radius: f64, out: &mut Vec<u32>) {
        let r2 = radius * radius;
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let Some(node) = self.nodes.get(n as usize) else {
                continue;
            };
            if aabb_distance2(&node.min, &node.max, p) > r2 {
                continue;
            }
            if node.count > 0 {
                let s = node.start as usize;
                out.extend_from_slice(&self.order[s..s + node.count as usize]);
            } else {
                stack.push(node.start);
                stack.push(node.start + 1);
            }
        }
        out.sort_unstable();
    }
}

/// Runs `f` over `points` in parallel chunks into `out` (lengths checked by the callers).
fn batch_distances(
    points: &[Vector3<f64>],
    out: &mut [f64],
    f: impl Fn(&Vector3<f64>) -> f64 + Sync,
) {
    out.par_chunks_mut(QUERY_CHUNK)
        .zip(points.par_chunks(QUERY_CHUNK))
        .for_each(|(out, points)| {
            for (o, p) in out.iter_mut().zip(points) {
                *o = f(p);
            }
        });
}

/// As [`batch_distances`], for distance-and-gradient queries.
fn batch_distances_and_gradients(
    points: &[Vector3<f64>],
    distances: &mut [f64],
    gradients: &mut [Vector3<f64>],
    f: impl Fn(&Vector3<f64>) -> (f64, Vector3<f64>) + Sync,
) {
    distances
        .par_chunks_mut(QUERY_CHUNK)
        .zip(gradients.par_chunks_mut(QUERY_CHUNK))
        .zip(points.par_chunks(QUERY_CHUNK))
        .for_each(|((d, g), points)| {
            for ((d, g), p) in d.iter_mut().zip(g.iter_mut()).zip(points) {
                (*d, *g) = f(p);
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const LO: [f64; 3] = [-0.5, -0.3, 0.0];
    const HI: [f64; 3] = [0.5, 0.3, 0.8];

    /// The box `[LO, HI]`, 12 triangles wound counter-clockwise seen from outside.
    /// Vertex `i` has x = HI if bit 0, y = HI if bit 1, z = HI if bit 2.
    fn box_mesh(scale: f64) -> TriangleMesh {
        let vertices = (0..8)
            .map(|i| {
                let pick = |bit: usize, a: usize| if i >> bit & 1 == 1 { HI[a] } else { LO[a] };
                Point3::new(pick(0, 0), pick(1, 1), pick(2, 2)) * scale
            })
            .collect();
        let faces = vec![
            [0, 2, 1], // z = lo
            [1, 2, 3],
            [4, 5, 6], // z = hi
            [5, 7, 6],
            [0, 4, 2], // x = lo
            [2, 4, 6],
            [1, 3, 5], // x = hi
            [3, 7, 5],
            [0, 1, 4], // y = lo
            [1, 5, 4],
            [2, 6, 3], // y = hi
            [3, 6, 7],
        ];
        TriangleMesh { vertices, faces }
    }

    /// Exact signed distance to the box scaled by `scale`.
    fn box_sdf(p: &Vector3<f64>, scale: f64) -> f64 {
        let lo = Vector3::from(LO) * scale;
        let hi = Vector3::from(HI) * scale;
        let c = (lo + hi) / 2.0;
        let h = (hi - lo) / 2.0;
        let q = (p - c).abs() - h;
        q.map(|x| x.max(0.0)).norm() + q.max().min(0.0)
    }

    /// Points on the box faces on a `spacing` grid (edges included), outward normals.
    fn box_samples(spacing: f64) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let (mut points, mut normals) = (Vec::new(), Vec::new());
        for axis in 0..3 {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let nu = ((HI[u] - LO[u]) / spacing).round() as usize;
            let nv = ((HI[v] - LO[v]) / spacing).round() as usize;
            for (side, value) in [(-1.0, LO[axis]), (1.0, HI[axis])] {
                for a in 0..=nu {
                    for b in 0..=nv {
                        let mut p = Vector3::zeros();
                        p[axis] = value;
                        p[u] = LO[u] + (HI[u] - LO[u]) * a as f64 / nu as f64;
                        p[v] = LO[v] + (HI[v] - LO[v]) * b as f64 / nv as f64;
                        let mut n = Vector3::zeros();
                        n[axis] = side;
                        points.push(p);
                        normals.push(n);
                    }
                }
            }
        }
        (points, normals)
    }

    fn random_point(rng: &mut ChaCha8Rng, pad: f64, scale: f64) -> Vector3<f64> {
        Vector3::new(
            rng.random_range(LO[0] - pad..HI[0] + pad),
            rng.random_range(LO[1] - pad..HI[1] + pad),
            rng.random_range(LO[2] - pad..HI[2] + pad),
        ) * scale
    }

    /// The quad `[-1, 2]² × {0}`, normal +z.
    fn ground_sheet() -> TriangleMesh {
        TriangleMesh {
            vertices: vec![
                Point3::new(-1.0, -1.0, 0.0),
                Point3::new(2.0, -1.0, 0.0),
                Point3::new(-1.0, 2.0, 0.0),
                Point3::new(2.0, 2.0, 0.0),
            ],
            faces: vec![[0, 1, 2], [1, 3, 2]],
        }
    }

    #[test]
    fn tsdf_box_mesh_is_wound_outward() {
        let mesh = box_mesh(1.0);
        let centre = Vector3::new(0.0, 0.0, 0.4);
        for f in &mesh.faces {
            let [a, b, c] = f.map(|i| mesh.vertices[i as usize].coords);
            let n = (b - a).cross(&(c - a));
            assert!(n.dot(&((a + b + c) / 3.0 - centre)) > 0.0, "face {f:?}");
        }
    }

    #[test]
    fn tsdf_from_mesh_box_sign_and_distance_at_known_points() {
        let v = 0.02;
        let band = 0.1;
        let tsdf = Tsdf::from_mesh(&box_mesh(1.0), v, band, 0.3);
        let cases = [
            ([0.0, 0.0, 0.4], -band),                // centre, deep inside
            ([0.55, 0.0, 0.4], 0.05),                // outside +x face
            ([-0.53, 0.0, 0.4], 0.03),               // outside −x face
            ([0.0, 0.34, 0.4], 0.04),                // outside +y face
            ([0.0, 0.0, 0.85], 0.05),                // above the top
            ([0.1, -0.1, -0.02], 0.02),              // below the bottom
            ([0.0, 0.0, 1.05], band),                // far above: truncated
            ([0.45, 0.0, 0.4], -0.05),               // inside, near +x face
            ([0.0, 0.0, 0.77], -0.03),               // inside, under the top
            ([0.55, 0.35, 0.4], 0.05 * 2f64.sqrt()), // outside an edge
            ([0.54, 0.33, 0.83], (0.0016f64 + 0.0009 + 0.0009).sqrt()), // corner
            ([0.45, 0.22, 0.4], -0.05),              // inside near an edge
            ([0.47, 0.27, 0.77], -0.03),             // inside near a corner
        ];
        for (p, want) in cases {
            let p = Vector3::from(p);
            let got = tsdf.distance(&p);
            assert!((got - want).abs() <= 0.5 * v, "at {p:?}: {got} vs {want}");
            assert_eq!(got.signum(), want.signum(), "sign at {p:?}");
        }
        // Every voxel centre holds the exact clamped distance (up to f32).
        let [nx, ny, nz] = tsdf.dims();
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let c = tsdf.voxel_centre(i, j, k);
                    let want = box_sdf(&c, 1.0).clamp(-band, band);
                    let got = f64::from(tsdf.value(i, j, k).unwrap());
                    assert!(
                        (got - want).abs() < 1e-6,
                        "voxel {i} {j} {k}: {got} vs {want}"
                    );
                    assert_eq!(tsdf.weight(i, j, k), Some(1.0));
                }
            }
        }
        // Trilinear between the centres: within half a voxel everywhere.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut worst: f64 = 0.0;
        for _ in 0..20_000 {
            let p = random_point(&mut rng, 0.25, 1.0);
            let want = box_sdf(&p, 1.0).clamp(-band, band);
            worst = worst.max((tsdf.distance(&p) - want).abs());
        }
        assert!(worst <= 0.5 * v, "worst trilinear error {worst}");
        // Outside the grid: +truncation.
        assert!((tsdf.distance(&Vector3::new(5.0, 0.0, 0.0)) - band).abs() < 1e-6);
        assert!((tsdf.distance(&Vector3::new(f64::NAN, 0.0, 0.0)) - band).abs() < 1e-6);
    }

    #[test]
    fn tsdf_from_oriented_points_box_within_a_voxel_near_the_surface() {
        let v = 0.02;
        let trunc = 0.1;
        let (points, normals) = box_samples(0.01);
        let tsdf = Tsdf::from_oriented_points(&points, &normals, v, trunc, 0.2);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut near, mut banded) = (0, 0);
        let mut worst: f64 = 0.0;
        for _ in 0..40_000 {
            let p = random_point(&mut rng, 0.12, 1.0);
            let exact = box_sdf(&p, 1.0);
            let got = tsdf.distance(&p);
            if exact.abs() <= 0.04 {
                near += 1;
                worst = worst.max((got - exact).abs());
            }
            if (v..=trunc - 2.0 * v).contains(&exact.abs()) {
                banded += 1;
                assert_eq!(
                    got.signum(),
                    exact.signum(),
                    "sign at {p:?}: {got} vs {exact}"
                );
            }
        }
        assert!(near > 1000 && banded > 1000, "{near} {banded}");
        assert!(worst <= v, "worst error near the surface {worst}");
        // Deep inside is unobserved: free space, weight 0.
        assert_eq!(
            tsdf.distance(&Vector3::new(0.0, 0.0, 0.4)),
            tsdf.distance(&Vector3::new(9.0, 0.0, 0.0))
        );
        assert!((tsdf.distance(&Vector3::new(0.0, 0.0, 0.4)) - trunc).abs() < 1e-6);
        let g = (Vector3::new(0.0, 0.0, 0.4) - tsdf.origin()) / v;
        let w = tsdf.weight(
            g.x.round() as usize,
            g.y.round() as usize,
            g.z.round() as usize,
        );
        assert_eq!(w, Some(0.0));
        assert!(tsdf.observed_voxels() > 0);
    }

    #[test]
    fn tsdf_ground_sheet_from_mesh_and_from_points() {
        let mesh = ground_sheet();
        let from_mesh = Tsdf::from_mesh(&mesh, 0.02, 0.2, 0.6);
        let mut points = Vec::new();
        for i in 0..=150 {
            for j in 0..=150 {
                points.push(Vector3::new(
                    -1.0 + 0.02 * i as f64,
                    -1.0 + 0.02 * j as f64,
                    0.0,
                ));
            }
        }
        let normals = vec![Vector3::z(); points.len()];
        let from_points = Tsdf::from_oriented_points(&points, &normals, 0.02, 0.2, 0.3);
        for (x, y) in [(0.5, 0.5), (0.013, 1.37), (-0.71, 1.9)] {
            for tsdf in [&from_mesh, &from_points] {
                let d = |z: f64| tsdf.distance(&Vector3::new(x, y, z));
                assert!((d(0.1) - 0.1).abs() < 1e-6, "{}", d(0.1));
                assert!((d(-0.05) + 0.05).abs() < 1e-6, "{}", d(-0.05));
                assert!((d(0.0)).abs() < 1e-6);
                assert!((d(0.25) - 0.2).abs() < 1e-6);
            }
            // Below the open sheet is inside, however deep.
            let below = from_mesh.distance(&Vector3::new(x, y, -0.5));
            assert!((below + 0.2).abs() < 1e-6, "{below}");
            let (_, g) = from_mesh.distance_and_gradient(&Vector3::new(x, y, 0.031));
            assert!((g - Vector3::z()).norm() < 1e-5, "{g:?}");
        }
        // Beyond the sheet's edge the plane extends: above positive, below negative.
        assert!(from_mesh.distance(&Vector3::new(2.3, 0.5, 0.05)) > 0.0);
        assert!(from_mesh.distance(&Vector3::new(2.3, 0.5, -0.05)) < 0.0);
    }

    #[test]
    fn tsdf_gradient_matches_finite_differences_and_face_normals() {
        let v = 0.02;
        let tsdf = Tsdf::from_mesh(&box_mesh(1.0), v, 0.1, 0.3);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let h = 1e-4 * v;
        let mut tested = 0;
        while tested < 2000 {
            let p = random_point(&mut rng, 0.15, 1.0);
            let g = (p - tsdf.origin()) / v;
            let frac_ok = g.iter().all(|c| (c - c.floor() - 0.5).abs() < 0.4);
            if !frac_ok {
                continue;
            }
            tested += 1;
            let (d, grad) = tsdf.distance_and_gradient(&p);
            assert_eq!(d, tsdf.distance(&p));
            for a in 0..3 {
                let mut e = Vector3::zeros();
                e[a] = h;
                let fd = (tsdf.distance(&(p + e)) - tsdf.distance(&(p - e))) / (2.0 * h);
                assert!(
                    (fd - grad[a]).abs() < 1e-5,
                    "axis {a} at {p:?}: {fd} vs {}",
                    grad[a]
                );
            }
        }
        // Near the middle of a face, the gradient is the face normal.
        for (p, n) in [
            ([0.0, 0.0, 0.83], [0.0, 0.0, 1.0]),
            ([0.0, 0.0, 0.77], [0.0, 0.0, 1.0]),
            ([0.52, 0.05, 0.4], [1.0, 0.0, 0.0]),
            ([-0.1, -0.33, 0.3], [0.0, -1.0, 0.0]),
            ([0.2, 0.1, -0.04], [0.0, 0.0, -1.0]),
        ] {
            let (_, g) = tsdf.distance_and_gradient(&Vector3::from(p));
            assert!((g - Vector3::from(n)).norm() < 1e-4, "at {p:?}: {g:?}");
        }
        // Outside the grid the gradient is zero.
        assert_eq!(
            tsdf.distance_and_gradient(&Vector3::new(9.0, 9.0, 9.0)),
            (f64::from(0.1f32), Vector3::zeros())
        );
    }

    #[test]
    fn tsdf_scaled_matches_grid_of_scaled_mesh() {
        let (v, band, margin) = (0.02, 0.1, 0.3);
        let alpha = 2.0;
        let unit = Tsdf::from_mesh(&box_mesh(1.0), v, band, margin);
        let scaled = ScaledTsdf::new(&unit, alpha);
        // Same lattice, scaled: must agree to f32 precision.
        let same = Tsdf::from_mesh(&box_mesh(alpha), alpha * v, alpha * band, alpha * margin);
        // Another lattice of the scaled mesh (finer, other origin): within a voxel.
        let other = Tsdf::from_mesh(&box_mesh(alpha), 0.03, alpha * band, 0.45);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..5000 {
            let p = random_point(&mut rng, 0.25, alpha);
            let (d, g) = scaled.distance_and_gradient(&p);
            let (d_same, g_same) = same.distance_and_gradient(&p);
            assert!((d - d_same).abs() < 1e-5, "at {p:?}: {d} vs {d_same}");
            assert!((g - g_same).norm() < 1e-3, "at {p:?}: {g:?} vs {g_same:?}");
            assert!((d - other.distance(&p)).abs() <= alpha * v, "at {p:?}");
            assert_eq!(d, scaled.signed_distance(&p));
            let exact = box_sdf(&p, alpha).clamp(-alpha * band, alpha * band);
            assert!((d - exact).abs() <= 0.5 * alpha * v);
        }
        // Near a face of the scaled box the gradient is its normal.
        let (d, g) = scaled.distance_and_gradient(&Vector3::new(0.1, 0.0, 1.66));
        assert!(
            (d - 0.06).abs() < 1e-5 && (g - Vector3::z()).norm() < 1e-4,
            "{d} {g:?}"
        );
        // Batch = scalar.
        let pts: Vec<_> = (0..1000)
            .map(|_| random_point(&mut rng, 0.3, alpha))
            .collect();
        let mut out = vec![0.0; pts.len()];
        scaled.distances(&pts, &mut out);
        let mut out2 = vec![0.0; pts.len()];
        let mut grads = vec![Vector3::zeros(); pts.len()];
        scaled.distances_and_gradients(&pts, &mut out2, &mut grads);
        for (i, p) in pts.iter().enumerate() {
            assert_eq!(out[i], scaled.distance(p));
            assert_eq!((out2[i], grads[i]), scaled.distance_and_gradient(p));
        }
    }

    #[test]
    fn tsdf_trilinear_reproduces_affine_functions() {
        let a = Vector3::new(0.7, -1.3, 0.45);
        let b = 0.25;
        let f = |p: &Vector3<f64>| a.dot(p) + b;
        // Odd dims: cells straddle brick boundaries on every axis.
        let tsdf = Tsdf::from_fn(Vector3::new(-1.0, 0.5, -0.2), 0.1, [19, 11, 21], 100.0, f);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let o = tsdf.origin();
        let hi = o + Vector3::new(1.8, 1.0, 2.0);
        let mut points = Vec::new();
        for _ in 0..20_000 {
            let p = Vector3::new(
                rng.random_range(o.x..hi.x),
                rng.random_range(o.y..hi.y),
                rng.random_range(o.z..hi.z),
            );
            let (d, g) = tsdf.distance_and_gradient(&p);
            assert!((d - f(&p)).abs() < 1e-5, "at {p:?}: {d} vs {}", f(&p));
            assert!((g - a).norm() < 1e-4, "{g:?}");
            points.push(p);
        }
        // The grid's far corner is inside; a hair beyond it is not.
        assert!((tsdf.distance(&hi) - f(&hi)).abs() < 1e-5);
        assert_eq!(tsdf.distance(&(hi + Vector3::repeat(1e-9))), 100.0); // exact in f32
        // Batch APIs agree with the scalar ones.
        let mut d = vec![0.0; points.len()];
        let mut g = vec![Vector3::zeros(); points.len()];
        tsdf.distances(&points, &mut d);
        let mut d2 = vec![0.0; points.len()];
        tsdf.distances_and_gradients(&points, &mut d2, &mut g);
        for (i, p) in points.iter().enumerate() {
            assert_eq!(d[i], tsdf.distance(p));
            assert_eq!((d2[i], g[i]), tsdf.distance_and_gradient(p));
            assert_eq!(d[i], tsdf.signed_distance(p));
        }
        // Values are clamped to the truncation.
        let clamped = Tsdf::from_fn(Vector3::zeros(), 0.1, [4, 4, 4], 0.05, f);
        assert_eq!(clamped.value(3, 0, 0), Some(0.05f32));
        assert_eq!(clamped.value(4, 0, 0), None);
    }

    /// A heightfield sheet over `[0, 3.5]²` (8×8 vertices, 98 triangles, normals up)
    /// and its height function.
    fn heightfield(seed: u64) -> (TriangleMesh, impl Fn(f64, f64) -> f64) {
        let (n, s) = (8usize, 0.5);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let h: Vec<f64> = (0..n * n).map(|_| rng.random_range(-0.3..0.3)).collect();
        let vertices = (0..n * n)
            .map(|v| Point3::new((v % n) as f64 * s, (v / n) as f64 * s, h[v]))
            .collect();
        let mut faces = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let v = |di: usize, dj: usize| ((j + dj) * n + i + di) as u32;
                faces.push([v(0, 0), v(1, 0), v(1, 1)]);
                faces.push([v(0, 0), v(1, 1), v(0, 1)]);
            }
        }
        let height = move |x: f64, y: f64| {
            let (gx, gy) = (x / s, y / s);
            let (i, j) = ((gx as usize).min(n - 2), (gy as usize).min(n - 2));
            let (fx, fy) = (gx - i as f64, gy - j as f64);
            let at = |di: usize, dj: usize| h[(j + dj) * n + i + di];
            if fx >= fy {
                at(0, 0) + fx * (at(1, 0) - at(0, 0)) + fy * (at(1, 1) - at(1, 0))
            } else {
                at(0, 0) + fy * (at(0, 1) - at(0, 0)) + fx * (at(1, 1) - at(0, 1))
            }
        };
        (TriangleMesh { vertices, faces }, height)
    }

    /// Brute-force distance to a mesh's triangles.
    fn brute_distance(mesh: &TriangleMesh, p: &Vector3<f64>) -> f64 {
        MeshTriangles::new(mesh)
            .tris
            .iter()
            .map(|t| (p - t.closest(p).0).norm())
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn tsdf_from_mesh_heightfield_matches_brute_force() {
        let (mesh, height) = heightfield(21);
        let (v, band) = (0.03, 0.12);
        let tsdf = Tsdf::from_mesh(&mesh, v, band, 0.5);
        let mut rng = ChaCha8Rng::seed_from_u64(22);
        let [nx, ny, nz] = tsdf.dims();
        let mut checked = 0;
        while checked < 20_000 {
            let (i, j, k) = (
                rng.random_range(0..nx),
                rng.random_range(0..ny),
                rng.random_range(0..nz),
            );
            let c = tsdf.voxel_centre(i, j, k);
            if !(0.0..=3.5).contains(&c.x) || !(0.0..=3.5).contains(&c.y) {
                continue;
            }
            let above = c.z - height(c.x, c.y);
            if above.abs() < 1e-9 {
                continue;
            }
            checked += 1;
            let want = (above.signum() * brute_distance(&mesh, &c)).clamp(-band, band);
            let got = f64::from(tsdf.value(i, j, k).unwrap());
            assert!((got - want).abs() < 1e-6, "voxel at {c:?}: {got} vs {want}");
        }
    }

    #[test]
    fn tsdf_from_mesh_sharp_ridge_signs_from_pseudo_normals() {
        // An open tent sheet: two faces rising steeply (slope 3) to a ridge at x = 0,
        // z = 0.3, normals up. Just above the ridge the closest feature is the ridge
        // edge, and either face's own normal alone gives the wrong sign on the
        // opposite side.
        let mesh = TriangleMesh {
            vertices: vec![
                Point3::new(-0.1, -1.0, 0.0),
                Point3::new(0.0, -1.0, 0.3),
                Point3::new(0.1, -1.0, 0.0),
                Point3::new(-0.1, 1.0, 0.0),
                Point3::new(0.0, 1.0, 0.3),
                Point3::new(0.1, 1.0, 0.0),
            ],
            faces: vec![[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]],
        };
        let tsdf = Tsdf::from_mesh(&mesh, 0.01, 0.1, 0.2);
        for x in [-0.03, -0.012, 0.012, 0.03] {
            for y in [-0.5, 0.0, 0.37] {
                let p = Vector3::new(x, y, 0.34);
                let d = tsdf.distance(&p);
                let want = brute_distance(&mesh, &p);
                assert!(
                    (d - want).abs() < 0.005,
                    "above ridge at {p:?}: {d} vs {want}"
                );
                // Inside, under the ridge.
                let q = Vector3::new(x * 0.3, y, 0.25);
                assert!(tsdf.distance(&q) < 0.0, "under ridge at {q:?}");
            }
        }
    }

    #[test]
    fn tsdf_degenerate_inputs() {
        let empty = Tsdf::from_oriented_points(&[], &[], 0.05, 0.1, 0.2);
        assert!((empty.distance(&Vector3::zeros()) - 0.1).abs() < 1e-6);
        assert_eq!(empty.observed_voxels(), 0);
        let empty_mesh = Tsdf::from_mesh(&TriangleMesh::default(), 0.05, 0.1, 0.2);
        assert!((empty_mesh.distance(&Vector3::zeros()) - 0.1).abs() < 1e-6);
        // Non-finite samples and zero normals are ignored; a lone sample still fuses.
        let p = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(f64::NAN, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
        ];
        let n = [Vector3::z(), Vector3::z(), Vector3::zeros()];
        let one = Tsdf::from_oriented_points(&p, &n, 0.05, 0.1, 0.2);
        assert!((one.distance(&Vector3::new(0.0, 0.0, 0.04)) - 0.04).abs() < 1e-6);
        assert!((one.distance(&Vector3::new(1.0, 0.0, 0.04)) - 0.1).abs() < 1e-6);
        // A mesh with a degenerate face and an out-of-range index.
        let mut mesh = ground_sheet();
        mesh.faces.push([0, 0, 1]);
        mesh.faces.push([0, 1, 99]);
        let t = Tsdf::from_mesh(&mesh, 0.05, 0.1, 0.2);
        assert!((t.distance(&Vector3::new(0.5, 0.5, 0.03)) - 0.03).abs() < 1e-6);
    }
}
