//! Planar polygon primitives from the background points, the up axis and the ground, box
//! solids, and the export frame.
//!
//! 1. **Segmentation** by region growing over the k-nearest-neighbour graph: seeds in order
//!    of normal coherence; a neighbour joins when its normal is within
//!    [`FitOptions::normal_angle_deg`] of the region's plane normal and it lies within
//!    [`FitOptions::plane_distance_voxels`] of the plane (refitted by PCA as it grows).
//!    Region growing rather than RANSAC because it keeps coplanar but separate surfaces
//!    (two box tops at one height, ground on both sides of a box) apart by connectivity.
//! 2. **Merging** of near-duplicates: similar normals, plane offsets and touching points.
//! 3. **Outlines**: inliers projected into the plane, rasterised, closed, the outer boundary
//!    traced and simplified — concave where the data is concave; holes are not kept.
//! 4. **Up and ground**: of the regions whose normal is within
//!    [`FitOptions::up_max_deg`] of the cameras' mean "up" (−y of the OpenCV cameras), the
//!    lowest one with at least a third of the largest one's points is the ground; its
//!    normal is the up axis.
//! 5. **Ground patches**: a horizontal region near the ground plane with no wall along it
//!    joins the ground's polygon ([`GROUND_BAND_VOXELS`]): one floor, one polygon.
//! 6. **Solids**: a horizontal polygon above the ground is a box top: it is made exactly
//!    horizontal and extruded down to the ground (replacing the walls fitted along its
//!    outline), so it exports closed.
//!
//! All lengths are relative to the point cloud's voxel size, so the fit works in π³'s
//! arbitrary units.

use super::points::ScenePoints;
use super::polygon::outline_of_disks;
use super::primitives::{PlanarPolygon, PrimitiveEdit, PrimitiveId, PrimitiveSet, SurfaceKind};
use crate::geometry::PointIndex;
use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{HashSet, VecDeque};

/// Settings of the primitive fit (lengths in voxels of the point cloud).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FitOptions {
    /// Neighbours in the region-growing graph.
    pub neighbours: usize,
    /// Max angle between a point's normal and its region's normal, degrees.
    pub normal_angle_deg: f64,
    /// Max distance of a point to its region's plane, voxels.
    pub plane_distance_voxels: f64,
    /// Smallest region kept, points.
    pub min_region_points: usize,
    /// Regions merge when their normals are within this angle, degrees …
    pub merge_angle_deg: f64,
    /// … their planes within this distance, voxels, and their points touch.
    pub merge_offset_voxels: f64,
    /// Raster cell of the outline, voxels.
    pub outline_cell_voxels: f64,
    /// Morphological closing of the outline raster, cells.
    pub outline_close_cells: usize,
    /// Douglas–Peucker tolerance of the outline, voxels.
    pub simplify_voxels: f64,
    /// The ground's normal must be within this angle of the cameras' up, degrees.
    pub up_max_deg: f64,
    /// Horizontal / vertical tolerance for classifying tops and walls, degrees.
    pub orientation_tolerance_deg: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            neighbours: 10,
            normal_angle_deg: 15.0,
            plane_distance_voxels: 1.5,
            min_region_points: 60,
            merge_angle_deg: 8.0,
            merge_offset_voxels: 2.5,
            outline_cell_voxels: 2.0,
            outline_close_cells: 2,
            simplify_voxels: 2.5,
            up_max_deg: 30.0,
            orientation_tolerance_deg: 15.0,
        }
    }
}

/// A fitted plane region.
#[derive(Clone, Debug)]
pub struct Region {
    pub points: Vec<usize>,
    pub centroid: Vector3<f64>,
    pub normal: Vector3<f64>,
}

/// The result of the fit, in π³ world units.
#[derive(Clone, Debug)]
pub struct SceneFit {
    pub primitives: PrimitiveSet,
    /// Unit up axis (π³ world).
    pub up: Vector3<f64>,
    /// `up · x` on the ground plane.
    pub ground_offset: f64,
    /// The ground polygon, if one was found.
    pub ground: Option<PrimitiveId>,
    /// Regions behind the polygons (before solids were rebuilt), for diagnostics.
    pub regions: Vec<Region>,
}

fn fit_plane(
    points: &[Vector3<f64>],
    idx: &[usize],
    normals: &[Vector3<f64>],
) -> (Vector3<f64>, Vector3<f64>) {
    let c = idx.iter().fold(Vector3::zeros(), |s, &i| s + points[i]) / idx.len().max(1) as f64;
    let mut cov = Matrix3::zeros();
    for &i in idx {
        let d = points[i] - c;
        cov += d * d.transpose();
    }
    let eig = SymmetricEigen::new(cov);
    let k = (0..3)
        .min_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]))
        .unwrap_or(0);
    let mut n: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
    let agree: f64 = idx.iter().map(|&i| normals[i].dot(&n)).sum();
    if agree < 0.0 {
        n = -n;
    }
    (c, n)
}

/// Region growing (see the module docs).
pub fn segment_planes(cloud: &ScenePoints, opt: &FitOptions) -> Vec<Region> {
    let pts = &cloud.points;
    let nrm = &cloud.normals;
    let n = pts.len();
    if n == 0 {
        return Vec::new();
    }
    // The normals' neighbours when the cloud kept them (the k nearest, nearest first: the
    // first k + 1 of them are the k + 1 nearest), else a k-d tree of its own.
    let graph: Vec<Vec<usize>> = cloud
        .neighbour_graph(opt.neighbours + 1)
        .unwrap_or_else(|| {
            let index = PointIndex::new(pts);
            pts.par_iter()
                .map(|p| index.nearest_n(p, opt.neighbours + 1))
                .collect()
        });
    let coherence: Vec<f64> = (0..n)
        .map(|i| {
            graph[i]
                .iter()
                .map(|&j| nrm[i].dot(&nrm[j]).abs())
                .sum::<f64>()
                / graph[i].len().max(1) as f64
        })
        .collect();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| coherence[b].total_cmp(&coherence[a]));
    let cos_t = opt.normal_angle_deg.to_radians().cos();
    let dist_t = opt.plane_distance_voxels * cloud.voxel;
    let mut label = vec![usize::MAX; n];
    const SMALL: usize = usize::MAX - 1;
    let mut regions = Vec::new();
    for &seed in &order {
        if label[seed] != usize::MAX {
            continue;
        }
        let id = regions.len();
        let mut members = vec![seed];
        label[seed] = id;
        let (mut c, mut nr) = (pts[seed], nrm[seed]);
        let mut queue = VecDeque::from([seed]);
        let mut since_refit = 0;
        while let Some(i) = queue.pop_front() {
            for &j in &graph[i] {
                if label[j] != usize::MAX {
                    continue;
                }
                if nrm[j].dot(&nr).abs() >= cos_t && (pts[j] - c).dot(&nr).abs() <= dist_t {
                    label[j] = id;
                    members.push(j);
                    queue.push_back(j);
                    since_refit += 1;
                    if since_refit >= members.len().max(20) / 2 {
                        (c, nr) = fit_plane(pts, &members, nrm);
                        since_refit = 0;
                    }
                }
            }
        }
        if members.len() < opt.min_region_points {
            for &m in &members {
                label[m] = SMALL;
            }
            continue;
        }
        let (c, nr) = fit_plane(pts, &members, nrm);
        regions.push(Region {
            points: members,
            centroid: c,
            normal: nr,
        });
    }
    merge_regions(cloud, regions, opt)
}

/// A region's points hashed into cells as wide as the touch distance: whether any lies
/// within that distance of a query is exact from the 27 cells around it, and a merge adds
/// the absorbed region's points (a k-d tree of the merged region had to be rebuilt: the
/// ground absorbing 40 fragments rebuilt a tree of up to 200 k points 40 times, and its
/// queries were a quarter of the scene stage).
struct TouchGrid {
    cell: f64,
    cells: rustc_hash::FxHashMap<[i64; 3], Vec<u32>>,
}

impl TouchGrid {
    fn new(cell: f64) -> Self {
        Self {
            cell,
            cells: Default::default(),
        }
    }

    fn key(&self, p: &Vector3<f64>) -> [i64; 3] {
        [p.x, p.y, p.z].map(|c| (c / self.cell).floor() as i64)
    }

    fn add(&mut self, points: &[Vector3<f64>], members: &[usize]) {
        for &i in members {
            let k = self.key(&points[i]);
            self.cells.entry(k).or_default().push(i as u32);
        }
    }

    /// Whether a point of the grid lies within `within` (at most the cell) of `q`.
    fn touches(&self, points: &[Vector3<f64>], q: &Vector3<f64>, within: f64) -> bool {
        let [x, y, z] = self.key(q);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(v) = self.cells.get(&[x + dx, y + dy, z + dz])
                        && v.iter().any(|&i| (points[i as usize] - q).norm() <= within)
                    {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// Merges coplanar regions that touch, a pair at a time, rescanning from the first pair
/// after each merge (the order decides which region absorbs which). A pair's answer only
/// changes when one of its regions does, so each region's [`TouchGrid`] is built once
/// (and grows by what it absorbs) and a pair found apart is not asked again until one
/// side is merged: on a real-motion clip with a shattered ground (42 ground regions)
/// rebuilding on every rescan was a fifth of the whole scene stage.
fn merge_regions(cloud: &ScenePoints, regions: Vec<Region>, opt: &FitOptions) -> Vec<Region> {
    let cos_m = opt.merge_angle_deg.to_radians().cos();
    let off = opt.merge_offset_voxels * cloud.voxel;
    let touch = 3.0 * cloud.voxel;
    // Each region with an id that changes when it absorbs another, and its grid.
    let mut regions: Vec<(usize, Region, Option<TouchGrid>)> = regions
        .into_iter()
        .enumerate()
        .map(|(id, r)| (id, r, None))
        .collect();
    let mut next_id = regions.len();
    let mut apart: HashSet<(usize, usize)> = HashSet::new();
    loop {
        let mut merged = false;
        'outer: for a in 0..regions.len() {
            for b in (a + 1)..regions.len() {
                let ((ida, ra, _), (idb, rb, _)) = (&regions[a], &regions[b]);
                let key = (*ida, *idb);
                if ra.normal.dot(&rb.normal) < cos_m
                    || (rb.centroid - ra.centroid).dot(&ra.normal).abs() > off
                    || (ra.centroid - rb.centroid).dot(&rb.normal).abs() > off
                    || apart.contains(&key)
                {
                    continue;
                }
                if regions[a].2.is_none() {
                    let mut grid = TouchGrid::new(touch);
                    grid.add(&cloud.points, &regions[a].1.points);
                    regions[a].2 = Some(grid);
                }
                let (ra, rb) = (&regions[a], &regions[b].1);
                let Some(ia) = ra.2.as_ref() else {
                    continue;
                };
                let step = (rb.points.len() / 400).max(1);
                let touches = rb
                    .points
                    .iter()
                    .step_by(step)
                    .any(|&i| ia.touches(&cloud.points, &cloud.points[i], touch));
                if !touches {
                    apart.insert(key);
                    continue;
                }
                let mut pts = regions[a].1.points.clone();
                pts.extend_from_slice(&regions[b].1.points);
                let (c, n) = fit_plane(&cloud.points, &pts, &cloud.normals);
                let mut grid = regions[a].2.take();
                if let Some(g) = &mut grid {
                    g.add(&cloud.points, &regions[b].1.points);
                }
                regions[a] = (
                    next_id,
                    Region {
                        points: pts,
                        centroid: c,
                        normal: n,
                    },
                    grid,
                );
                next_id += 1;
                regions.remove(b);
                merged = true;
                break 'outer;
            }
        }
        if !merged {
            return regions.into_iter().map(|(_, r, _)| r).collect();
        }
    }
}

/// A horizontal region within this many voxels of the ground plane, with no wall rising
/// along its outline, is a piece of the ground: depth error bends a real floor by a few
/// percent of the distance (a 2 % field is 10–20 cm at 5–10 m), so region growing breaks
/// one floor into patches a few centimetres above and below it. Each patch used to export
/// as a ground box at its own height, grown by [`super::export::GROUND_MARGIN_M`] on every
/// side: on the real-motion benchmark's climb0 a 0.23 m² patch 5.4 cm up became a
/// 1.9 × 1.4 m step under the person's last strides (7 cm of penetration).
pub const GROUND_BAND_VOXELS: f64 = 5.0;

/// A region's polygon as the fit made it, before it joins the set.
struct Fitted {
    polygon: PlanarPolygon,
    /// The region's points in its plane, and the splat radius of each.
    flat: Vec<[f64; 2]>,
    radii: Vec<f64>,
    /// Height of the region's centroid above the ground plane.
    height: f64,
}

/// Fits the primitives. `camera_up` is the cameras' mean up direction in π³ world
/// (−y of the OpenCV cameras); it picks the ground and orients the up axis.
pub fn fit_primitives(cloud: &ScenePoints, camera_up: Vector3<f64>, opt: &FitOptions) -> SceneFit {
    let regions = segment_planes(cloud, opt);
    let (ground_region, up, ground_offset) = ground_plane(cloud, &regions, camera_up, opt);
    let tol = opt.orientation_tolerance_deg.to_radians();
    let mut set = PrimitiveSet::new();
    // One id per region in region order, also for a region whose outline then fails.
    let ids: Vec<PrimitiveId> = regions.iter().map(|_| set.allocate_id()).collect();
    let mut fitted: Vec<Option<Fitted>> = regions
        .par_iter()
        .zip(&ids)
        .map(|(r, &id)| fit_region(cloud, r, id, up, ground_offset, opt))
        .collect();
    let horizontal = |r: &Region| r.normal.dot(&up).abs() >= tol.cos();
    let band = GROUND_BAND_VOXELS * cloud.voxel;
    let near = 3.0 * cloud.voxel;
    let mut walls = Vec::new();
    for (ri, f) in fitted.iter().enumerate() {
        if let Some(f) = f
            && !horizontal(&regions[ri])
            && regions[ri].normal.dot(&up).abs() <= tol.sin()
        {
            walls.push((f.polygon.id, ri));
        }
    }
    // Kinds; a low horizontal patch is a box top when walls run along it, else ground.
    let mut kinds = vec![SurfaceKind::Other; regions.len()];
    let mut fragments = Vec::new();
    for (ri, f) in fitted.iter().enumerate() {
        let Some(f) = f else { continue };
        kinds[ri] = if Some(ri) == ground_region {
            SurfaceKind::Ground
        } else if horizontal(&regions[ri]) {
            let low = f.height.abs() <= band;
            if low
                && (f.height <= near
                    || walls_along_top(
                        cloud,
                        &regions,
                        &walls,
                        &f.polygon,
                        f.height,
                        up,
                        ground_offset,
                    )
                    .is_empty())
            {
                fragments.push(ri);
                SurfaceKind::Ground
            } else {
                SurfaceKind::Top
            }
        } else if regions[ri].normal.dot(&up).abs() <= tol.sin() {
            SurfaceKind::Wall
        } else {
            SurfaceKind::Other
        };
    }
    let merged = ground_region
        .is_some_and(|g| merge_ground_fragments(&mut fitted, g, &fragments, cloud, &regions, opt));
    let mut ground = None;
    let mut tops = Vec::new();
    for (ri, f) in fitted.into_iter().enumerate() {
        let Some(mut f) = f else { continue };
        if merged && fragments.contains(&ri) {
            continue;
        }
        f.polygon.kind = kinds[ri];
        let id = f.polygon.id;
        if set.insert(f.polygon).is_err() {
            continue;
        }
        if Some(ri) == ground_region {
            ground = Some(id);
        }
        if kinds[ri] == SurfaceKind::Top {
            tops.push((id, f.height));
        }
    }
    walls.retain(|(id, _)| set.get(*id).is_some());
    // Boxes: every top above the ground becomes a prism down to the ground, replacing the
    // walls fitted along its outline. Something holds a top up, and an open sheet is no
    // solid: its signed distance calls everything below its plane inside, out past its
    // edges, so a person standing beside a box read as 13 cm deep in it (climb0 of the
    // real-motion benchmark: its 0.19 m box top had no wall found, and 138 of 165 frames
    // over 2 cm were beside that top).
    for (top_id, height) in tops {
        let Some(top) = set.get(top_id).cloned() else {
            continue;
        };
        if height <= near {
            continue;
        }
        let adjacent = walls_along_top(cloud, &regions, &walls, &top, height, up, ground_offset);
        let mut edits: Vec<PrimitiveEdit> = adjacent
            .iter()
            .map(|w| PrimitiveEdit::Delete { id: *w })
            .collect();
        edits.push(PrimitiveEdit::Extrude {
            id: top_id,
            depth: height,
        });
        let _ = set.apply(&PrimitiveEdit::Batch(edits));
    }
    SceneFit {
        primitives: set,
        up,
        ground_offset,
        ground,
        regions,
    }
}

/// The ground region, the up axis and the ground's offset along it. Ground: the lowest of
/// the substantial near-horizontal regions (at least a third of the largest one's points)
/// — the floor, not a table or a box top; its normal, toward the cameras' up, is up.
fn ground_plane(
    cloud: &ScenePoints,
    regions: &[Region],
    camera_up: Vector3<f64>,
    opt: &FitOptions,
) -> (Option<usize>, Vector3<f64>, f64) {
    let cam_up = camera_up.normalize();
    let cos_up = opt.up_max_deg.to_radians().cos();
    let horizontal: Vec<usize> = (0..regions.len())
        .filter(|&i| regions[i].normal.dot(&cam_up).abs() >= cos_up)
        .collect();
    let largest = horizontal
        .iter()
        .map(|&i| regions[i].points.len())
        .max()
        .unwrap_or(0);
    let ground_region = horizontal
        .iter()
        .copied()
        .filter(|&i| regions[i].points.len() * 3 >= largest)
        .min_by(|&a, &b| {
            regions[a]
                .centroid
                .dot(&cam_up)
                .total_cmp(&regions[b].centroid.dot(&cam_up))
        });
    let up = match ground_region {
        Some(g) => {
            let n = regions[g].normal;
            if n.dot(&cam_up) < 0.0 { -n } else { n }
        }
        None => cam_up,
    };
    let ground_offset = ground_region.map_or_else(
        || {
            cloud
                .points
                .iter()
                .map(|p| p.dot(&up))
                .fold(f64::INFINITY, f64::min)
        },
        |g| regions[g].centroid.dot(&up),
    );
    (ground_region, up, ground_offset)
}

/// One region's polygon: horizontal planes get exactly `up` as their normal (and their
/// points' mean height), the outline is the region's points splatted as disks.
fn fit_region(
    cloud: &ScenePoints,
    r: &Region,
    id: PrimitiveId,
    up: Vector3<f64>,
    ground_offset: f64,
    opt: &FitOptions,
) -> Option<Fitted> {
    let tol = opt.orientation_tolerance_deg.to_radians();
    let horizontal = r.normal.dot(&up).abs() >= tol.cos();
    // Horizontal planes: normal exactly up (regularised); u along a fixed direction.
    let (normal, u_hint) = if horizontal {
        (up, any_perpendicular(&up))
    } else {
        (r.normal, up.cross(&r.normal))
    };
    let height = r.centroid.dot(&up) - ground_offset;
    let mut origin = Point3::from(r.centroid);
    if horizontal {
        origin -= up
            * (r.centroid.dot(&up)
                - r.points
                    .iter()
                    .map(|&i| cloud.points[i].dot(&up))
                    .sum::<f64>()
                    / r.points.len() as f64);
    }
    let mut polygon = PlanarPolygon::new(
        id,
        origin,
        normal,
        u_hint,
        super::polygon::Polygon2::default(),
    );
    let flat: Vec<[f64; 2]> = r
        .points
        .iter()
        .map(|&i| polygon.to_plane(&Point3::from(cloud.points[i])))
        .collect();
    // Splat radius: 0.75 × the distance to the 4th nearest region point (local spacing).
    let members: Vec<Vector3<f64>> = r.points.iter().map(|&i| cloud.points[i]).collect();
    let local = PointIndex::new(&members);
    let radii: Vec<f64> = members
        .par_iter()
        .map(|p| {
            local
                .nearest_n(p, 5)
                .last()
                .map_or(0.0, |&j| 0.75 * (members[j] - p).norm())
        })
        .collect();
    polygon.outline = outline_of_disks(
        &flat,
        &radii,
        opt.outline_cell_voxels * cloud.voxel,
        opt.outline_close_cells,
        opt.simplify_voxels * cloud.voxel,
    )?;
    Some(Fitted {
        polygon,
        flat,
        radii,
        height,
    })
}

/// Folds the ground patches into the ground region's polygon: their points, projected on
/// the ground plane, join its outline (the plane itself stays the ground region's, so the
/// up axis and the export frame do not move). `false` when the ground has no polygon.
fn merge_ground_fragments(
    fitted: &mut [Option<Fitted>],
    ground: usize,
    fragments: &[usize],
    cloud: &ScenePoints,
    regions: &[Region],
    opt: &FitOptions,
) -> bool {
    let Some(plane) = fitted[ground].as_ref().map(|g| g.polygon.clone()) else {
        return false;
    };
    if fragments.is_empty() {
        return true;
    }
    let (mut flat, mut radii) = (Vec::new(), Vec::new());
    for &ri in fragments {
        let Some(f) = &fitted[ri] else { continue };
        radii.extend_from_slice(&f.radii);
        flat.extend(
            regions[ri]
                .points
                .iter()
                .map(|&i| plane.to_plane(&Point3::from(cloud.points[i]))),
        );
    }
    let Some(g) = fitted[ground].as_mut() else {
        return false;
    };
    flat.extend_from_slice(&g.flat);
    radii.extend_from_slice(&g.radii);
    if let Some(outline) = outline_of_disks(
        &flat,
        &radii,
        opt.outline_cell_voxels * cloud.voxel,
        opt.outline_close_cells,
        opt.simplify_voxels * cloud.voxel,
    ) {
        g.polygon.outline = outline;
    }
    true
}

/// The walls along a top's outline that reach its height (the fit's test for a box): the
/// wall's highest point within 3 voxels of the top, and most of its upper points within 3
/// voxels of the top's boundary.
fn walls_along_top(
    cloud: &ScenePoints,
    regions: &[Region],
    walls: &[(PrimitiveId, usize)],
    top: &PlanarPolygon,
    height: f64,
    up: Vector3<f64>,
    ground_offset: f64,
) -> Vec<PrimitiveId> {
    let near = 3.0 * cloud.voxel;
    walls
        .iter()
        .filter(|(_, wr)| {
            let r = &regions[*wr];
            let max_h = r
                .points
                .iter()
                .map(|&i| cloud.points[i].dot(&up))
                .fold(f64::NEG_INFINITY, f64::max)
                - ground_offset;
            if (max_h - height).abs() > near {
                return false;
            }
            // Most of the wall's top points run along the top's outline.
            let upper: Vec<&usize> = r
                .points
                .iter()
                .filter(|&&i| cloud.points[i].dot(&up) - ground_offset > height - 4.0 * cloud.voxel)
                .collect();
            !upper.is_empty()
                && upper
                    .iter()
                    .filter(|&&&i| {
                        top.outline
                            .boundary_distance(top.to_plane(&Point3::from(cloud.points[i])))
                            <= near
                    })
                    .count()
                    * 2
                    >= upper.len()
        })
        .map(|(w, _)| *w)
        .collect()
}

fn any_perpendicular(n: &Vector3<f64>) -> Vector3<f64> {
    let a = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    (a - n * a.dot(n)).normalize()
}

/// The cameras' mean up direction (−y of each OpenCV camera) in π³ world.
pub fn camera_up(scene: &crate::bundle::SceneArrays) -> Vector3<f64> {
    let s = scene
        .world_from_camera
        .iter()
        .fold(Vector3::zeros(), |s, m| {
            s - Vector3::new(m[0][1], m[1][1], m[2][1])
        });
    if s.norm() > 0.0 {
        s.normalize()
    } else {
        Vector3::z()
    }
}

/// From π³ world to the export frame: `x_export = scale · (R x + t)` — z up, ground at
/// z = 0, x along a heading, origin on the ground under a chosen point, metres once
/// `scale` is the metric scale α. The rigid part is fixed by the fit; α can change freely.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExportFrame {
    pub rotation: Matrix3<f64>,
    /// π³ units, applied after the rotation.
    pub translation: Vector3<f64>,
    pub scale: f64,
}

impl ExportFrame {
    /// Up axis and ground from the fit; `heading` (π³ world, projected on the ground) is
    /// the export x; `origin` (π³ world) is projected on the ground to become (0, 0, 0).
    pub fn new(
        up: Vector3<f64>,
        ground_offset: f64,
        heading: Vector3<f64>,
        origin: Point3<f64>,
        scale: f64,
    ) -> Self {
        let z = up.normalize();
        let mut x = heading - z * heading.dot(&z);
        if x.norm() < 1e-9 {
            x = any_perpendicular(&z);
        }
        let x = x.normalize();
        let y = z.cross(&x);
        let rotation = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        let on_ground = origin.coords - z * (origin.coords.dot(&z) - ground_offset);
        Self {
            rotation,
            translation: -(rotation * on_ground),
            scale,
        }
    }

    /// The same frame at another scale.
    pub fn with_scale(&self, scale: f64) -> Self {
        Self {
            scale,
            ..self.clone()
        }
    }

    pub fn point(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from((self.rotation * p.coords + self.translation) * self.scale)
    }

    /// A point already metric in π³ axes (the solver's world, `v_w`: scaled by α about
    /// the π³ origin) in the export frame: `R v_w + α t`.
    pub fn metric_point(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.rotation * p.coords + self.translation * self.scale)
    }

    pub fn vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * v
    }

    /// A point of this frame back in π³ world (the inverse of [`Self::point`]).
    pub fn inverse_point(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.rotation.transpose() * (p.coords / self.scale - self.translation))
    }

    /// A direction of this frame back in π³ world (the inverse of [`Self::vector`]).
    pub fn inverse_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.transpose() * v
    }

    /// A terrain edit made in this frame (e.g. metres, z up, what the studio shows)
    /// expressed in π³ world units, the frame of the fitted primitives that
    /// `ReconEdits::terrain` applies to.
    pub fn edit_to_world(&self, edit: &PrimitiveEdit) -> PrimitiveEdit {
        let s = self.scale;
        let outline = |o: &super::polygon::Polygon2| {
            let mut o = o.clone();
            for q in &mut o.points {
                q[0] /= s;
                q[1] /= s;
            }
            o
        };
        match edit {
            PrimitiveEdit::MoveVertex { id, index, to } => PrimitiveEdit::MoveVertex {
                id: *id,
                index: *index,
                to: [to[0] / s, to[1] / s],
            },
            PrimitiveEdit::SetOutline { id, outline: o } => PrimitiveEdit::SetOutline {
                id: *id,
                outline: outline(o),
            },
            PrimitiveEdit::Translate { id, offset } => PrimitiveEdit::Translate {
                id: *id,
                offset: self.inverse_vector(offset) / s,
            },
            PrimitiveEdit::Rotate {
                id,
                axis,
                angle,
                pivot,
            } => PrimitiveEdit::Rotate {
                id: *id,
                axis: self.inverse_vector(axis),
                angle: *angle,
                pivot: self.inverse_point(pivot),
            },
            PrimitiveEdit::Add { polygon } => {
                let mut p = polygon.clone();
                p.origin = self.inverse_point(&p.origin);
                p.u = self.inverse_vector(&p.u);
                p.v = self.inverse_vector(&p.v);
                p.outline = outline(&p.outline);
                PrimitiveEdit::Add { polygon: p }
            }
            PrimitiveEdit::Extrude { id, depth } => PrimitiveEdit::Extrude {
                id: *id,
                depth: depth / s,
            },
            PrimitiveEdit::Delete { .. }
            | PrimitiveEdit::Merge { .. }
            | PrimitiveEdit::SetSolid { .. } => edit.clone(),
            PrimitiveEdit::Batch(edits) => {
                PrimitiveEdit::Batch(edits.iter().map(|e| self.edit_to_world(e)).collect())
            }
        }
    }

    /// The primitives expressed in the export frame (outlines scaled).
    pub fn primitives(&self, set: &PrimitiveSet) -> PrimitiveSet {
        let mut out = set.clone();
        for p in &mut out.polygons {
            p.origin = self.point(&p.origin);
            p.u = self.vector(&p.u);
            p.v = self.vector(&p.v);
            for q in &mut p.outline.points {
                q[0] *= self.scale;
                q[1] *= self.scale;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const VOXEL: f64 = 0.04;

    /// Points on a grid of `VOXEL` spacing over `[x0, x1] × [y0, y1]` at height `z`.
    fn patch(cloud: &mut ScenePoints, (x0, x1): (f64, f64), (y0, y1): (f64, f64), z: f64) {
        let (nx, ny) = (((x1 - x0) / VOXEL) as usize, ((y1 - y0) / VOXEL) as usize);
        for i in 0..=nx {
            for j in 0..=ny {
                cloud.points.push(Vector3::new(
                    x0 + i as f64 * VOXEL,
                    y0 + j as f64 * VOXEL,
                    z,
                ));
                cloud.normals.push(Vector3::z());
            }
        }
    }

    /// A box's four walls, `[x0, x1] × [y0, y1]`, from the ground to `h`.
    fn walls(cloud: &mut ScenePoints, (x0, x1): (f64, f64), (y0, y1): (f64, f64), h: f64) {
        let nz = (h / VOXEL) as usize;
        for k in 1..nz {
            let z = k as f64 * VOXEL;
            let mut side = |p: Vector3<f64>, n: Vector3<f64>| {
                cloud.points.push(p);
                cloud.normals.push(n);
            };
            for i in 0..=((x1 - x0) / VOXEL) as usize {
                let x = x0 + i as f64 * VOXEL;
                side(Vector3::new(x, y0, z), -Vector3::y());
                side(Vector3::new(x, y1, z), Vector3::y());
            }
            for j in 0..=((y1 - y0) / VOXEL) as usize {
                let y = y0 + j as f64 * VOXEL;
                side(Vector3::new(x0, y, z), -Vector3::x());
                side(Vector3::new(x1, y, z), Vector3::x());
            }
        }
    }

    /// A floor seen as depth error shows it: patches a few centimetres above and below the
    /// floor, apart where nothing was seen, around a box with walls and a top with none.
    fn shattered_floor() -> ScenePoints {
        let mut cloud = ScenePoints {
            points: Vec::new(),
            normals: Vec::new(),
            source: Vec::new(),
            median_depth: 5.0,
            voxel: VOXEL,
            neighbours: Vec::new(),
            neighbour_k: 0,
        };
        // The floor: the largest patch at 0, three more at −5, +5 and +3.5 cm, each 0.3 m
        // from the others (unseen strips).
        patch(&mut cloud, (-4.0, 4.0), (-4.0, -0.3), 0.0);
        patch(&mut cloud, (-4.0, -0.3), (0.0, 4.0), 0.05);
        patch(&mut cloud, (0.0, 1.7), (0.0, 4.0), -0.05);
        patch(&mut cloud, (2.0, 4.0), (0.0, 4.0), 0.035);
        // A 0.4 m box on the +3.5 cm patch's side, and a 0.3 m top with no walls seen.
        patch(&mut cloud, (2.6, 3.4), (1.0, 1.8), 0.4);
        walls(&mut cloud, (2.6, 3.4), (1.0, 1.8), 0.4);
        patch(&mut cloud, (-3.0, -2.2), (-3.0, -2.2), 0.3);
        cloud
    }

    #[test]
    fn a_shattered_floor_is_one_ground_polygon_and_box_tops_are_solids() {
        let cloud = shattered_floor();
        let fit = fit_primitives(&cloud, Vector3::z(), &FitOptions::default());
        // The segmentation did shatter the floor: several horizontal regions near it.
        let band = GROUND_BAND_VOXELS * VOXEL;
        let near_floor = fit
            .regions
            .iter()
            .filter(|r| r.normal.z.abs() > 0.99 && r.centroid.z.abs() <= band)
            .count();
        assert!(near_floor >= 4, "{near_floor} floor regions");
        let grounds: Vec<&PlanarPolygon> = fit
            .primitives
            .polygons
            .iter()
            .filter(|p| p.kind == SurfaceKind::Ground)
            .collect();
        assert_eq!(grounds.len(), 1, "one floor, one polygon");
        assert_eq!(Some(grounds[0].id), fit.ground);
        assert!(fit.ground_offset.abs() < 1e-9, "{}", fit.ground_offset);
        // It covers the patches it absorbed (64 m² less the unseen strips).
        let area = grounds[0].area();
        assert!(area > 55.0, "ground area {area}");
        // Both tops are solids, at their heights within 2 cm.
        let mut tops: Vec<f64> = fit
            .primitives
            .polygons
            .iter()
            .filter(|p| p.kind == SurfaceKind::Top && p.solid.is_some())
            .map(|p| p.origin.z - fit.ground_offset)
            .collect();
        tops.sort_by(f64::total_cmp);
        assert_eq!(tops.len(), 2, "{tops:?}");
        assert!(
            (tops[0] - 0.3).abs() < 0.02 && (tops[1] - 0.4).abs() < 0.02,
            "{tops:?}"
        );
        assert_eq!(fit.primitives.solids.len(), 2);
    }
}
