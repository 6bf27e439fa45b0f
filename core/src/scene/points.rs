//! Background points: every frame's depth back-projected with K and `cam_to_world`, minus
//! invalid, low-confidence, depth-edge and person pixels, voxel-downsampled, with oriented
//! normals.

use crate::bundle::{ClipMeta, MaskArrays, SceneArrays};
use crate::geometry::PointIndex;
use nalgebra::{Matrix3, Matrix4, SymmetricEigen, Vector3};
use rayon::prelude::*;
use rustc_hash::FxHashMap;
use serde::{Deserialize, Serialize};

/// Where a point came from: the frame and pixel of a representative sample of its voxel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelRef {
    pub frame: u32,
    pub u: u16,
    pub v: u16,
}

/// Settings of the back-projection. Lengths are relative to the scene's median depth, so
/// they work in π³'s arbitrary units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PointOptions {
    /// Use every `stride`-th pixel in u and v.
    pub stride: usize,
    /// Drop pixels whose confidence is below this (when the bundle has `conf`).
    pub min_conf: f32,
    /// A pixel is a depth edge when the second difference of inverse depth across it (in
    /// u or v), relative to its own inverse depth, exceeds this (a plane gives 0; 1 %
    /// depth noise gives σ ≈ 2.4 %).
    pub edge_relative_jump: f64,
    /// … or when the normals left/right or above/below it differ by more than this (°).
    pub edge_normal_deg: f64,
    /// Dilation of the person mask before dropping it, pixels.
    pub mask_dilate_px: usize,
    /// Voxel size as a fraction of the median depth.
    pub voxel_relative: f64,
    /// Neighbours used to estimate a normal.
    pub normal_neighbours: usize,
}

impl Default for PointOptions {
    fn default() -> Self {
        Self {
            stride: 2,
            min_conf: 1.0,
            edge_relative_jump: 0.07,
            edge_normal_deg: 60.0,
            mask_dilate_px: 3,
            voxel_relative: 1.0 / 150.0,
            normal_neighbours: 12,
        }
    }
}

/// The background point cloud in π³ world units.
#[derive(Clone, Debug, Default)]
pub struct ScenePoints {
    pub points: Vec<Vector3<f64>>,
    /// Unit normals, oriented towards the camera that saw the point.
    pub normals: Vec<Vector3<f64>>,
    pub source: Vec<PixelRef>,
    /// Median valid depth (π³ units): the length scale of the clip.
    pub median_depth: f64,
    /// Voxel size used, π³ units.
    pub voxel: f64,
    /// The `neighbour_k` nearest points of each point, nearest first (itself included),
    /// flat (`points.len() × neighbour_k`) as the normals were estimated from them; the
    /// plane segmentation takes its neighbour graph from here instead of querying a second
    /// k-d tree. Empty when not kept (fewer points than k, or points edited since).
    pub neighbours: Vec<u32>,
    pub neighbour_k: usize,
}

impl ScenePoints {
    /// The first `k` neighbours of every point (nearest first) from [`Self::neighbours`],
    /// when it holds at least `k` of each and matches the points.
    pub fn neighbour_graph(&self, k: usize) -> Option<Vec<Vec<usize>>> {
        let n = self.points.len();
        if k == 0 || k > self.neighbour_k || self.neighbours.len() != n * self.neighbour_k {
            return None;
        }
        Some(
            self.neighbours
                .chunks_exact(self.neighbour_k)
                .map(|c| c[..k].iter().map(|&j| j as usize).collect())
                .collect(),
        )
    }
}

/// A kept pixel: world point, the camera centre that saw it, the pixel.
type Sample = (Vector3<f64>, Vector3<f64>, PixelRef);
/// A voxel: sum of its points, their count, the first sample's camera and pixel.
type Cell = (Vector3<f64>, usize, Vector3<f64>, PixelRef);

/// Packed voxel keys: 21 bits an axis (2 million voxels, kilometres at any clip's voxel).
const KEY_BITS: u32 = 21;

/// Voxel downsample: per voxel of side `voxel`, the sum of its samples' points (added in
/// sample order: frames in order, each frame's samples in order), their count and the
/// first sample's camera and pixel; the voxels in (x, y, z) key order. The keys are made
/// and sorted in parallel (packed into a u64 with the sample's index, so the sort is
/// total and equal keys stay in sample order), then each voxel's run is summed in order:
/// the same sums as one hash map filled sample by sample, which was a third of the
/// back-projection (4 million samples on a 300-frame clip). Keys spanning more than
/// [`KEY_BITS`] an axis fall back to that map.
fn voxel_cells(per_frame: &[Vec<Sample>], voxel: f64) -> Vec<Cell> {
    let key = |p: &Vector3<f64>| {
        [
            (p.x / voxel).floor() as i64,
            (p.y / voxel).floor() as i64,
            (p.z / voxel).floor() as i64,
        ]
    };
    let flat: Vec<&Sample> = per_frame.iter().flatten().collect();
    let (lo, hi) = flat
        .par_iter()
        .map(|(p, _, _)| {
            let k = key(p);
            (k, k)
        })
        .reduce(
            || ([i64::MAX; 3], [i64::MIN; 3]),
            |(a, b), (c, d)| {
                (
                    [0, 1, 2].map(|i| a[i].min(c[i])),
                    [0, 1, 2].map(|i| b[i].max(d[i])),
                )
            },
        );
    let fits = flat.is_empty()
        || (0..3).all(|i| hi[i].checked_sub(lo[i]).is_some_and(|s| s < 1 << KEY_BITS));
    if !fits {
        let mut cells: FxHashMap<[i64; 3], Cell> = FxHashMap::default();
        for (p, c, src) in flat {
            let e = cells
                .entry(key(p))
                .or_insert((Vector3::zeros(), 0, *c, *src));
            e.0 += p;
            e.1 += 1;
        }
        let mut keyed: Vec<_> = cells.into_iter().collect();
        keyed.sort_by_key(|(k, _)| *k);
        return keyed.into_iter().map(|(_, cell)| cell).collect();
    }
    if flat.is_empty() {
        return Vec::new();
    }
    // Each axis as wide as its span needs; with the sample's index below the key when
    // both fit one u64, a radix sort of the u64s (a fifth of the time of sorting pairs).
    let axis_bits: Vec<u32> = (0..3)
        .map(|i| u64::BITS - ((hi[i] - lo[i]).max(0) as u64).leading_zeros())
        .collect();
    let key_bits: u32 = axis_bits.iter().sum();
    let index_bits = u64::BITS - (flat.len() as u64).leading_zeros();
    if key_bits + index_bits <= u64::BITS {
        let pack = |p: &Vector3<f64>| {
            let k = key(p);
            (0..3).fold(0u64, |acc, a| (acc << axis_bits[a]) | (k[a] - lo[a]) as u64)
        };
        let mut order: Vec<u64> = flat
            .par_iter()
            .enumerate()
            .map(|(i, (p, _, _))| (pack(p) << index_bits) | i as u64)
            .collect();
        radsort::sort(&mut order);
        let index = |o: u64| (o & ((1u64 << index_bits) - 1)) as usize;
        return order
            .chunk_by(|a, b| a >> index_bits == b >> index_bits)
            .map(|run| {
                let (_, c, src) = flat[index(run[0])];
                let mut sum = Vector3::zeros();
                for &o in run {
                    sum += flat[index(o)].0;
                }
                (sum, run.len(), *c, *src)
            })
            .collect();
    }
    let mut order: Vec<(u64, usize)> = flat
        .par_iter()
        .enumerate()
        .map(|(i, (p, _, _))| {
            let k = key(p);
            let packed = (0..3).fold(0u64, |acc, a| (acc << KEY_BITS) | (k[a] - lo[a]) as u64);
            (packed, i)
        })
        .collect();
    order.par_sort_unstable();
    order
        .chunk_by(|a, b| a.0 == b.0)
        .map(|run| {
            let (_, c, src) = flat[run[0].1];
            let mut sum = Vector3::zeros();
            for &(_, i) in run {
                sum += flat[i].0;
            }
            (sum, run.len(), *c, *src)
        })
        .collect()
}

pub(crate) fn mat4(m: &[[f64; 4]; 4]) -> Matrix4<f64> {
    Matrix4::from_fn(|r, c| m[r][c])
}

/// A mask's summed-area table: whether any pixel of a square is set, in O(1).
struct MaskArea {
    w: usize,
    h: usize,
    /// `sat[(y + 1) * (w + 1) + x + 1]`: set pixels in `[0, x] × [0, y]`.
    sat: Vec<u32>,
}

impl MaskArea {
    fn new(mask: &[u8], w: usize, h: usize) -> Self {
        let mut sat = vec![0u32; (w + 1) * (h + 1)];
        for y in 0..h {
            let mut row = 0u32;
            for x in 0..w {
                row += u32::from(mask[y * w + x] != 0);
                sat[(y + 1) * (w + 1) + x + 1] = sat[y * (w + 1) + x + 1] + row;
            }
        }
        Self { w, h, sat }
    }

    /// Whether a set pixel lies within `r` of (x, y) in both axes (the square dilation
    /// by `r`, clipped to the image).
    fn any_near(&self, x: usize, y: usize, r: usize) -> bool {
        let (x0, x1) = (x.saturating_sub(r), (x + r).min(self.w - 1) + 1);
        let (y0, y1) = (y.saturating_sub(r), (y + r).min(self.h - 1) + 1);
        let at = |x: usize, y: usize| self.sat[y * (self.w + 1) + x];
        at(x1, y1) + at(x0, y0) > at(x0, y1) + at(x1, y0)
    }
}

#[cfg(test)]
fn dilate(mask: &[u8], w: usize, h: usize, r: usize) -> Vec<bool> {
    // Separable square dilation.
    let mut tmp = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let (a, b) = (x.saturating_sub(r), (x + r).min(w - 1));
            tmp[y * w + x] = (a..=b).any(|xx| mask[y * w + xx] != 0);
        }
    }
    let mut out = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let (a, b) = (y.saturating_sub(r), (y + r).min(h - 1));
            out[y * w + x] = (a..=b).any(|yy| tmp[yy * w + x]);
        }
    }
    out
}

/// Back-projects, filters, downsamples and orients the background points of a clip.
pub fn background_points(
    meta: &ClipMeta,
    scene: &SceneArrays,
    masks: &MaskArrays,
    opt: &PointOptions,
) -> ScenePoints {
    let b = BackProjection::new(meta, scene, masks, opt);
    let per_frame: Vec<Vec<Sample>> = (0..meta.frames)
        .into_par_iter()
        .map(|t| b.frame_samples(t))
        .collect();
    b.finish(&per_frame)
}

/// [`background_points`] a few frames at a time (the browser's studio runs the scene stage
/// between repaints): [`Self::step`] back-projects the next frames, [`Self::finish`]
/// downsamples and orients them. The same points, bit for bit.
pub struct BackgroundPointsSteps {
    per_frame: Vec<Vec<Sample>>,
    /// The clip's median depth, found by the first step.
    median_depth: Option<f64>,
}

impl BackgroundPointsSteps {
    pub fn new() -> Self {
        Self {
            per_frame: Vec::new(),
            median_depth: None,
        }
    }

    /// Frames back-projected so far.
    pub fn frames_done(&self) -> usize {
        self.per_frame.len()
    }

    /// Every `stride`-th background sample of frames `from..` (π³ world, as f32): what a
    /// viewer draws while the stage is still under way.
    pub fn preview(&self, from: usize, stride: usize) -> Vec<[f32; 3]> {
        self.per_frame
            .get(from..)
            .unwrap_or_default()
            .iter()
            .flat_map(|f| f.iter().step_by(stride.max(1)))
            .map(|(p, _, _)| [p.x as f32, p.y as f32, p.z as f32])
            .collect()
    }

    /// Back-projects up to `frames` more frames; `true` when every frame is done.
    pub fn step(
        &mut self,
        meta: &ClipMeta,
        scene: &SceneArrays,
        masks: &MaskArrays,
        opt: &PointOptions,
        frames: usize,
    ) -> bool {
        let median = *self.median_depth.get_or_insert_with(|| median_depth(scene));
        let b = BackProjection::with_median(meta, scene, masks, opt, median);
        let start = self.per_frame.len();
        let end = start.saturating_add(frames.max(1)).min(meta.frames);
        let more: Vec<Vec<Sample>> = (start..end)
            .into_par_iter()
            .map(|t| b.frame_samples(t))
            .collect();
        self.per_frame.extend(more);
        self.per_frame.len() >= meta.frames
    }

    /// The downsampled, oriented points of the frames done (all of them, once
    /// [`Self::step`] said so).
    pub fn finish(
        &self,
        meta: &ClipMeta,
        scene: &SceneArrays,
        masks: &MaskArrays,
        opt: &PointOptions,
    ) -> ScenePoints {
        let median = self.median_depth.unwrap_or_else(|| median_depth(scene));
        BackProjection::with_median(meta, scene, masks, opt, median).finish(&self.per_frame)
    }
}

impl Default for BackgroundPointsSteps {
    fn default() -> Self {
        Self::new()
    }
}

/// The median valid depth of a sample of the clip's pixels (every 97th), π³ units.
fn median_depth(scene: &SceneArrays) -> f64 {
    let mut depths: Vec<f32> = scene
        .depth
        .iter()
        .step_by(97)
        .copied()
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    depths.sort_by(f32::total_cmp);
    depths.get(depths.len() / 2).map_or(1.0, |d| f64::from(*d))
}

/// What every frame's back-projection shares: the clip, the settings, the scale.
struct BackProjection<'a> {
    scene: &'a SceneArrays,
    masks: &'a MaskArrays,
    opt: &'a PointOptions,
    w: usize,
    h: usize,
    /// Median valid depth (a sample of the pixels), π³ units.
    median_depth: f64,
    voxel: f64,
    cos_edge: f64,
}

impl<'a> BackProjection<'a> {
    fn new(
        meta: &'a ClipMeta,
        scene: &'a SceneArrays,
        masks: &'a MaskArrays,
        opt: &'a PointOptions,
    ) -> Self {
        Self::with_median(meta, scene, masks, opt, median_depth(scene))
    }

    fn with_median(
        meta: &'a ClipMeta,
        scene: &'a SceneArrays,
        masks: &'a MaskArrays,
        opt: &'a PointOptions,
        median_depth: f64,
    ) -> Self {
        Self {
            scene,
            masks,
            opt,
            w: meta.depth_w(),
            h: meta.depth_h(),
            median_depth,
            voxel: median_depth * opt.voxel_relative,
            cos_edge: opt.edge_normal_deg.to_radians().cos(),
        }
    }

    /// Frame `t`'s kept samples (world point, camera centre, pixel).
    fn frame_samples(&self, t: usize) -> Vec<Sample> {
        let (w, h, scene, masks, cos_edge) =
            (self.w, self.h, self.scene, self.masks, self.cos_edge);
        let k = scene.intrinsics;
        let (fx, fy, cx, cy) = (k[0][0], k[1][1], k[0][2], k[1][2]);
        let stride = self.opt.stride.max(1);
        let depth = &scene.depth[t * w * h..(t + 1) * w * h];
        // Only the sampled pixels need the dilated mask: a summed-area table answers each
        // in O(1) (dilating the whole frame was a third of the back-projection).
        let person = MaskArea::new(&masks.person[t * w * h..(t + 1) * w * h], w, h);
        let r = self.opt.mask_dilate_px;
        let conf = scene.conf.as_ref().map(|c| &c[t * w * h..(t + 1) * w * h]);
        let m = mat4(&scene.world_from_camera[t]);
        let centre = m.fixed_view::<3, 1>(0, 3).into_owned();
        let valid = |x: usize, y: usize| {
            let d = depth[y * w + x];
            d.is_finite() && d > 0.0
        };
        let cam_point = |x: usize, y: usize| {
            let d = f64::from(depth[y * w + x]);
            Vector3::new((x as f64 - cx) / fx * d, (y as f64 - cy) / fy * d, d)
        };
        let mut out = Vec::new();
        for y in (1..h.saturating_sub(1)).step_by(stride) {
            for x in (1..w.saturating_sub(1)).step_by(stride) {
                let i = y * w + x;
                if !valid(x, y)
                    || person.any_near(x, y, r)
                    || conf.is_some_and(|c| c[i] < self.opt.min_conf)
                {
                    continue;
                }
                let d = f64::from(depth[i]);
                // Depth edge: inverse depth is affine in the pixel coordinates on a
                // plane, so its second difference across the pixel (in u and in v),
                // relative to the pixel's own inverse depth, is ~0 on any surface —
                // including ground seen at a grazing angle — and large across a jump.
                let mut edge = false;
                for (a, b) in [((x - 1, y), (x + 1, y)), ((x, y - 1), (x, y + 1))] {
                    if !valid(a.0, a.1) || !valid(b.0, b.1) {
                        edge = true;
                        break;
                    }
                    let ia = 1.0 / f64::from(depth[a.1 * w + a.0]);
                    let ib = 1.0 / f64::from(depth[b.1 * w + b.0]);
                    if (ia - 2.0 / d + ib).abs() * d > self.opt.edge_relative_jump {
                        edge = true;
                        break;
                    }
                }
                if edge {
                    continue;
                }
                // Normal discontinuity: one-sided normals on opposite sides disagree.
                let p = cam_point(x, y);
                let (l, r, u, dn) = (
                    cam_point(x - 1, y),
                    cam_point(x + 1, y),
                    cam_point(x, y - 1),
                    cam_point(x, y + 1),
                );
                let n1 = (r - p).cross(&(dn - p));
                let n2 = (l - p).cross(&(u - p));
                if n1.norm() > 0.0
                    && n2.norm() > 0.0
                    && n1.normalize().dot(&n2.normalize()) < cos_edge
                {
                    continue;
                }
                let pw = (m * p.push(1.0)).xyz();
                out.push((
                    pw,
                    centre,
                    PixelRef {
                        frame: t as u32,
                        u: x as u16,
                        v: y as u16,
                    },
                ));
            }
        }
        out
    }

    /// Voxel-downsampled, oriented points of the samples.
    fn finish(&self, per_frame: &[Vec<Sample>]) -> ScenePoints {
        let (voxel, median_depth, opt) = (self.voxel, self.median_depth, self.opt);
        let keyed = voxel_cells(per_frame, voxel);
        let mut points = Vec::with_capacity(keyed.len());
        let mut cams = Vec::with_capacity(keyed.len());
        let mut source = Vec::with_capacity(keyed.len());
        for (sum, n, c, src) in keyed {
            // A voxel seen by a single sample is most likely a floater.
            if n < 2 {
                continue;
            }
            points.push(sum / n as f64);
            cams.push(c);
            source.push(src);
        }
        let (normals, neighbours) = normals_and_neighbours(&points, &cams, opt.normal_neighbours);
        let k = opt.normal_neighbours.max(3);
        let keep = neighbours.iter().all(|nb| nb.len() == k) && u32::try_from(points.len()).is_ok();
        ScenePoints {
            neighbours: if keep {
                neighbours.iter().flatten().map(|&j| j as u32).collect()
            } else {
                Vec::new()
            },
            neighbour_k: if keep { k } else { 0 },
            points,
            normals,
            source,
            median_depth,
            voxel,
        }
    }
}

/// PCA normals over `k` nearest neighbours, oriented towards `towards[i]`.
pub fn estimate_normals(
    points: &[Vector3<f64>],
    towards: &[Vector3<f64>],
    k: usize,
) -> Vec<Vector3<f64>> {
    normals_and_neighbours(points, towards, k).0
}

/// [`estimate_normals`] and the neighbours each normal was estimated from (nearest first).
fn normals_and_neighbours(
    points: &[Vector3<f64>],
    towards: &[Vector3<f64>],
    k: usize,
) -> (Vec<Vector3<f64>>, Vec<Vec<usize>>) {
    let index = PointIndex::new(points);
    points
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let nb = index.nearest_n(p, k.max(3));
            let mean = nb.iter().fold(Vector3::zeros(), |s, j| s + points[*j]) / nb.len() as f64;
            let mut cov = Matrix3::zeros();
            for j in &nb {
                let d = points[*j] - mean;
                cov += d * d.transpose();
            }
            let eig = SymmetricEigen::new(cov);
            let (mut imin, mut vmin) = (0, f64::INFINITY);
            for (c, &ev) in eig.eigenvalues.iter().enumerate() {
                if ev < vmin {
                    vmin = ev;
                    imin = c;
                }
            }
            let mut n: Vector3<f64> = eig.eigenvectors.column(imin).into_owned();
            if n.dot(&(towards[i] - p)) < 0.0 {
                n = -n;
            }
            (n, nb)
        })
        .unzip()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The summed-area lookup is the square dilation, pixel for pixel.
    #[test]
    fn mask_area_is_the_square_dilation() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let (w, h) = (37, 23);
        for density in [0.0, 0.01, 0.1, 0.5] {
            let mask: Vec<u8> = (0..w * h)
                .map(|_| u8::from(rng.random_bool(density)))
                .collect();
            let area = MaskArea::new(&mask, w, h);
            for r in [0, 1, 3, 40] {
                let d = dilate(&mask, w, h, r);
                for y in 0..h {
                    for x in 0..w {
                        assert_eq!(area.any_near(x, y, r), d[y * w + x], "({x}, {y}) r {r}");
                    }
                }
            }
        }
    }

    /// The reference: one hash map filled sample by sample, then sorted by key.
    fn cells_by_map(per_frame: &[Vec<Sample>], voxel: f64) -> Vec<Cell> {
        let mut cells: std::collections::HashMap<(i64, i64, i64), Cell> = Default::default();
        for (p, c, src) in per_frame.iter().flatten() {
            let k = (
                (p.x / voxel).floor() as i64,
                (p.y / voxel).floor() as i64,
                (p.z / voxel).floor() as i64,
            );
            let e = cells.entry(k).or_insert((Vector3::zeros(), 0, *c, *src));
            e.0 += p;
            e.1 += 1;
        }
        let mut keyed: Vec<_> = cells.into_iter().collect();
        keyed.sort_by_key(|(k, _)| *k);
        keyed.into_iter().map(|(_, c)| c).collect()
    }

    fn frames(spread: f64, seed: u64) -> Vec<Vec<Sample>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..7)
            .map(|t| {
                (0..3000)
                    .map(|i| {
                        let p = Vector3::new(
                            rng.random_range(-1.0..1.0),
                            rng.random_range(-1.0..1.0),
                            rng.random_range(-0.2..0.2),
                        ) * spread;
                        let c = Vector3::new(f64::from(t), 0.0, 2.0);
                        (
                            p,
                            c,
                            PixelRef {
                                frame: t,
                                u: i as u16,
                                v: 0,
                            },
                        )
                    })
                    .collect()
            })
            .collect()
    }

    /// The sorted, packed-key voxel downsample gives bit for bit the cells (sums, counts,
    /// first camera and pixel, order) of the hash map it replaced, in each of its three
    /// ways: keys and index in one u64, keys beside the index, and the map for keys too
    /// far apart to pack.
    #[test]
    fn voxel_cells_equal_the_hash_map_bit_for_bit() {
        // One u64 (radix sort), (key, index) pairs (keys of 61 bits), the map (too far).
        for (spread, voxel) in [(1.0, 0.05), (3.0, 0.01), (1e5, 0.1), (1e7, 0.5)] {
            let f = frames(spread, 7);
            let got = voxel_cells(&f, voxel);
            let want = cells_by_map(&f, voxel);
            assert_eq!(got.len(), want.len(), "spread {spread}");
            for (g, w) in got.iter().zip(&want) {
                assert_eq!(g.0.map(f64::to_bits), w.0.map(f64::to_bits));
                assert_eq!((g.1, g.2, g.3), (w.1, w.2, w.3));
            }
            assert!(got.iter().any(|c| c.1 > 1) || spread > 1e4);
        }
        assert!(voxel_cells(&[], 0.1).is_empty());
    }
}
