//! The whole scene stage on a clip: points → primitives → export frame → TSDFs, with
//! timings. Pure function of (clip, settings); no file IO.

use super::fit::{ExportFrame, FitOptions, SceneFit, camera_up, fit_primitives};
use super::points::{BackgroundPointsSteps, PointOptions, ScenePoints, mat4};
use super::primitives::{EditError, PrimitiveEdit, PrimitiveSet, SurfaceKind};
use crate::bundle::Clip;
use crate::skeleton::joint;
use crate::tsdf::{MeshTsdfSteps, Tsdf};
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use web_time::Instant;

/// Settings of the scene stage.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct SceneSettings {
    pub points: PointOptions,
    pub fit: FitOptions,
    pub tsdf: TsdfOptions,
}

/// TSDF settings, relative to the point cloud's voxel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TsdfOptions {
    /// TSDF voxel, in point-cloud voxels.
    pub voxel_scale: f64,
    /// Truncation band, in TSDF voxels.
    pub truncation_voxels: f64,
    /// The grids cover the cameras and the person, expanded by this fraction of the
    /// median depth.
    pub region_margin_depths: f64,
}

impl Default for TsdfOptions {
    fn default() -> Self {
        Self {
            voxel_scale: 1.5,
            truncation_voxels: 4.0,
            region_margin_depths: 0.6,
        }
    }
}

/// Milliseconds per step.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SceneTimings {
    pub points_ms: f64,
    pub fit_ms: f64,
    pub tsdf_points_ms: f64,
    pub tsdf_mesh_ms: f64,
}

/// Everything the scene stage produces (π³ world units; the export frame maps to metres
/// for any α without refitting). Clone it to keep the unedited stage while trying edits.
#[derive(Clone)]
pub struct SceneStage {
    /// The background points (shared: a terrain edit copies the stage, not the cloud).
    pub cloud: Arc<ScenePoints>,
    pub fit: SceneFit,
    /// Export frame at α = 1 (use [`ExportFrame::with_scale`]).
    pub frame: ExportFrame,
    /// KinectFusion-style TSDF of the background points and normals.
    pub tsdf_points: Arc<Tsdf>,
    /// Exact narrow-band TSDF of the polygon mesh.
    pub tsdf_mesh: Arc<Tsdf>,
    pub timings: SceneTimings,
}

/// The person's mean facing direction and first pelvis in π³ world, from the bundle's
/// (unoptimised) humans placed with the π³ cameras.
pub fn human_heading_and_origin(
    clip: &Clip,
    up: &Vector3<f64>,
) -> Option<(Vector3<f64>, Point3<f64>)> {
    let j = clip.meta.joint_names.len();
    if clip.meta.frames == 0 || clip.human.joints.len() < clip.meta.frames * j * 3 {
        return None;
    }
    let joint_w = |t: usize, k: usize| {
        let m = mat4(&clip.scene.world_from_camera[t]);
        let i = (t * j + k) * 3;
        let c = &clip.human.joints[i..i + 3];
        m.transform_point(&Point3::new(
            f64::from(c[0]),
            f64::from(c[1]),
            f64::from(c[2]),
        ))
    };
    let mut facing = Vector3::zeros();
    for t in 0..clip.meta.frames {
        let across = (joint_w(t, joint::L_HIP) - joint_w(t, joint::R_HIP))
            + (joint_w(t, joint::L_SHOULDER) - joint_w(t, joint::R_SHOULDER));
        facing += across.cross(up);
    }
    (facing.norm() > 0.0).then(|| (facing, joint_w(0, joint::PELVIS)))
}

/// Runs the scene stage.
pub fn run_scene_stage(clip: &Clip, settings: &SceneSettings) -> SceneStage {
    let mut steps = SceneStageSteps::new();
    loop {
        if let Some(stage) = steps.step(clip, settings, StepSize::WHOLE) {
            return stage;
        }
    }
}

/// [`run_scene_stage`] in bounded pieces, for a caller that must return often (the
/// studio in the browser, which has one thread for the page and the solvers): the
/// back-projection a few frames at a time, then the downsampling with normals, the
/// primitive fit and the points' TSDF one piece each (one piece, the two side by side,
/// when the bricks are not bounded either), then the primitives' TSDF a few bricks at a
/// time. The same stage, bit for bit, whatever the pieces.
#[derive(Default)]
pub struct SceneStageSteps {
    next: Piece,
    timings: SceneTimings,
}

/// How much one [`SceneStageSteps::step`] does of the pieces that come in parts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StepSize {
    /// Frames of back-projection.
    pub frames: usize,
    /// Bricks (8³ voxels) of the primitives' TSDF.
    pub bricks: usize,
}

impl StepSize {
    /// Every part at once.
    pub const WHOLE: Self = Self {
        frames: usize::MAX,
        bricks: usize::MAX,
    };
}

/// What the next [`SceneStageSteps::step`] works on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepWork {
    /// [`StepSize::frames`] frames of back-projection.
    Frames,
    /// [`StepSize::bricks`] bricks of the primitives' TSDF.
    Bricks,
    /// A piece that comes whole (downsampling, fit, the points' TSDF).
    Whole,
}

/// What [`SceneStageSteps`] does next, with what it made so far.
enum Piece {
    Points(BackgroundPointsSteps),
    Fit(ScenePoints),
    TsdfPoints(ScenePoints, SceneFit),
    TsdfMesh(ScenePoints, SceneFit, Tsdf, Box<(Tsdf, MeshTsdfSteps)>),
}

impl Default for Piece {
    fn default() -> Self {
        Self::Points(BackgroundPointsSteps::new())
    }
}

impl SceneStageSteps {
    pub fn new() -> Self {
        Self::default()
    }

    /// How far the stage is, 0 to 1 (the back-projection counts for half).
    pub fn fraction(&self, clip: &Clip) -> f64 {
        match &self.next {
            Piece::Points(p) => 0.5 * p.frames_done() as f64 / clip.meta.frames.max(1) as f64,
            Piece::Fit(..) => 0.6,
            Piece::TsdfPoints(..) => 0.7,
            Piece::TsdfMesh(_, _, _, m) => {
                0.8 + 0.2 * m.1.bricks_done() as f64 / m.1.bricks().max(1) as f64
            }
        }
    }

    /// Frames back-projected so far.
    pub fn frames_done(&self) -> usize {
        match &self.next {
            Piece::Points(p) => p.frames_done(),
            _ => usize::MAX,
        }
    }

    /// Every `stride`-th background sample of the frames back-projected from `from` on
    /// (π³ world; empty once the back-projection is over).
    pub fn preview(&self, from: usize, stride: usize) -> Vec<[f32; 3]> {
        match &self.next {
            Piece::Points(p) => p.preview(from, stride),
            _ => Vec::new(),
        }
    }

    /// What the next step works on (for a caller that sizes its steps by time).
    pub fn next_work(&self, clip: &Clip) -> StepWork {
        match &self.next {
            Piece::Points(p) if p.frames_done() < clip.meta.frames => StepWork::Frames,
            Piece::TsdfMesh(..) => StepWork::Bricks,
            _ => StepWork::Whole,
        }
    }

    /// One piece of the stage ([`Self::next_work`]): `size.frames` frames of the
    /// back-projection, a whole piece, or `size.bricks` bricks of the primitives' TSDF.
    /// Returns the stage with the last piece.
    pub fn step(
        &mut self,
        clip: &Clip,
        settings: &SceneSettings,
        size: StepSize,
    ) -> Option<SceneStage> {
        let t0 = Instant::now();
        let ms = |t: Instant| t.elapsed().as_secs_f64() * 1e3;
        let (meta, scene, masks) = (&clip.meta, &clip.scene, &clip.masks);
        self.next = match std::mem::take(&mut self.next) {
            Piece::Points(mut p) => {
                let next = if p.frames_done() < meta.frames {
                    p.step(meta, scene, masks, &settings.points, size.frames);
                    Piece::Points(p)
                } else {
                    Piece::Fit(p.finish(meta, scene, masks, &settings.points))
                };
                self.timings.points_ms += ms(t0);
                next
            }
            Piece::Fit(cloud) if size.bricks == usize::MAX => {
                // Steps of any length: the fit (mostly one core's region growing) beside
                // the points' TSDF, which needs only the cloud. Their timings overlap.
                let ((fit, fit_ms), (points_tsdf, tsdf_ms)) = rayon::join(
                    || {
                        let t = Instant::now();
                        (
                            fit_primitives(&cloud, camera_up(scene), &settings.fit),
                            ms(t),
                        )
                    },
                    || {
                        let t = Instant::now();
                        (PointsTsdf::new(clip, &cloud, &settings.tsdf), ms(t))
                    },
                );
                self.timings.fit_ms = fit_ms;
                self.timings.tsdf_points_ms = tsdf_ms;
                let t1 = Instant::now();
                let next = points_tsdf.then_mesh(cloud, fit);
                self.timings.tsdf_mesh_ms = ms(t1);
                next
            }
            Piece::Fit(cloud) => {
                let fit = fit_primitives(&cloud, camera_up(scene), &settings.fit);
                self.timings.fit_ms = ms(t0);
                Piece::TsdfPoints(cloud, fit)
            }
            Piece::TsdfPoints(cloud, fit) => {
                let points_tsdf = PointsTsdf::new(clip, &cloud, &settings.tsdf);
                self.timings.tsdf_points_ms = ms(t0);
                let t1 = Instant::now();
                let next = points_tsdf.then_mesh(cloud, fit);
                self.timings.tsdf_mesh_ms = ms(t1);
                next
            }
            Piece::TsdfMesh(cloud, fit, tsdf_points, mut mesh) => {
                let done = mesh.1.step(size.bricks);
                self.timings.tsdf_mesh_ms += ms(t0);
                if !done {
                    Piece::TsdfMesh(cloud, fit, tsdf_points, mesh)
                } else {
                    let frame = stage_frame(clip, &fit);
                    return Some(SceneStage {
                        cloud: Arc::new(cloud),
                        fit,
                        frame,
                        tsdf_points: Arc::new(tsdf_points),
                        tsdf_mesh: Arc::new({
                            let (ground, rest) = *mesh;
                            let mut tsdf = rest.finish();
                            tsdf.union_with(&ground);
                            tsdf
                        }),
                        timings: std::mem::take(&mut self.timings),
                    });
                }
            }
        };
        None
    }
}

/// The points' TSDF and the box and voxel it was made in (what the primitives' TSDF is
/// then made in).
struct PointsTsdf {
    tsdf: Tsdf,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    voxel: f64,
    trunc: f64,
}

impl PointsTsdf {
    /// The TSDF of the cloud's oriented points inside the TSDF region.
    fn new(clip: &Clip, cloud: &ScenePoints, options: &TsdfOptions) -> Self {
        let (lo, hi) = tsdf_region(clip, cloud, options);
        let inside = |p: &Vector3<f64>| (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k]);
        let (pts, nrm): (Vec<Vector3<f64>>, Vec<Vector3<f64>>) = cloud
            .points
            .iter()
            .zip(&cloud.normals)
            .filter(|(p, _)| inside(p))
            .map(|(p, n)| (*p, *n))
            .unzip();
        let (voxel, trunc) = tsdf_voxel(cloud, options);
        let tsdf = Tsdf::from_oriented_points(&pts, &nrm, voxel, trunc, trunc);
        Self {
            tsdf,
            lo,
            hi,
            voxel,
            trunc,
        }
    }

    /// The next piece: the primitives' TSDF in the same box, brick by brick.
    fn then_mesh(self, cloud: ScenePoints, fit: SceneFit) -> Piece {
        let [ground, rest] = primitive_meshes(&fit, self.trunc, self.lo, self.hi);
        let mesh = MeshTsdfSteps::in_box(&rest, self.voxel, self.trunc, self.lo, self.hi);
        // The ground part (one slab) at once; the rest brick by brick.
        let ground = Tsdf::from_mesh_in_box(&ground, self.voxel, self.trunc, self.lo, self.hi);
        Piece::TsdfMesh(cloud, fit, self.tsdf, Box::new((ground, mesh)))
    }
}

/// The export frame at α = 1 of a fit: its up and ground, x along the bundle human's
/// facing direction, origin under its first pelvis.
fn stage_frame(clip: &Clip, fit: &SceneFit) -> ExportFrame {
    let (heading, origin) = human_heading_and_origin(clip, &fit.up).unwrap_or_else(|| {
        // No person: x along the first camera's view, origin under it.
        let m = mat4(&clip.scene.world_from_camera[0]);
        (
            m.fixed_view::<3, 1>(0, 2).into_owned(),
            Point3::from(m.fixed_view::<3, 1>(0, 3).into_owned()),
        )
    });
    ExportFrame::new(fit.up, fit.ground_offset, heading, origin, 1.0)
}

/// The TSDF region (π³ world box): cameras and person, expanded.
fn tsdf_region(
    clip: &Clip,
    cloud: &ScenePoints,
    options: &TsdfOptions,
) -> (Vector3<f64>, Vector3<f64>) {
    let margin = options.region_margin_depths * cloud.median_depth;
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for t in 0..clip.meta.frames {
        let m = mat4(&clip.scene.world_from_camera[t]);
        let c = m.fixed_view::<3, 1>(0, 3).into_owned();
        lo = lo.inf(&c);
        hi = hi.sup(&c);
        let p = &clip.human.transl[t];
        let pw = m.transform_point(&Point3::new(
            f64::from(p[0]),
            f64::from(p[1]),
            f64::from(p[2]),
        ));
        lo = lo.inf(&pw.coords);
        hi = hi.sup(&pw.coords);
    }
    (lo - Vector3::repeat(margin), hi + Vector3::repeat(margin))
}

/// TSDF voxel and truncation band (π³ units) for a point cloud.
fn tsdf_voxel(cloud: &ScenePoints, options: &TsdfOptions) -> (f64, f64) {
    let voxel = cloud.voxel * options.voxel_scale;
    (voxel, voxel * options.truncation_voxels)
}

/// The terrain as its TSDF sees it, in two closed parts whose fields are united
/// ([`Tsdf::union_with`]): the ground polygons, and everything else. Each open polygon
/// (one not a face of a solid) is extruded `thickness` against its normal into a closed
/// slab, as `scene.xml` makes them for MuJoCo, and each box (a solid with a horizontal top
/// above the ground) reaches `thickness` below the ground.
///
/// Why: the signed distance of an open sheet is only right near its face. Past its edges
/// and beyond the band its sign floods in from the side behind it, so everything behind an
/// open wall's plane read as inside: on the real-motion benchmark's climb2 and cmu_climb
/// the person's head, a metre from any surface, sat at −12 and −17 cm (the truncation) on
/// every frame, behind a wall of a box whose top was not found. And in one mesh the
/// ground's face runs on under a box, and the box's bottom lies on it: in the lower half of
/// a box the nearest face was one of those, so the field there pointed down, into the
/// ground (crawl4: the person's body 13 cm into a 0.26 m box on 201 frames).
fn closed_terrain(
    primitives: &PrimitiveSet,
    up: Vector3<f64>,
    ground_offset: f64,
    thickness: f64,
) -> [PrimitiveSet; 2] {
    // The ground part: the open ground polygons; the rest: every other polygon, and the
    // solids with their faces.
    let open_ground: std::collections::HashSet<_> = primitives
        .open_polygons()
        .into_iter()
        .filter(|p| p.kind == SurfaceKind::Ground)
        .map(|p| p.id)
        .collect();
    let part = |ground: bool| {
        let mut set = primitives.clone();
        set.polygons
            .retain(|p| open_ground.contains(&p.id) == ground);
        set.solids.retain(|_| !ground);
        set
    };
    let [mut ground, mut rest] = [part(true), part(false)];
    // Boxes through the ground: each solid re-extruded from its top.
    let boxes: Vec<_> = rest
        .solids
        .iter()
        .filter_map(|s| {
            rest.solid_faces(s.id)
                .into_iter()
                .find(|p| p.kind == SurfaceKind::Top && p.normal().dot(&up) > 0.99)
                .map(|top| (s.id, top.id, top.origin.coords.dot(&up) - ground_offset))
        })
        .collect();
    for (solid, top, height) in boxes {
        if height <= 0.0 {
            continue;
        }
        let others: Vec<PrimitiveEdit> = rest
            .solid_faces(solid)
            .iter()
            .filter(|p| p.id != top)
            .map(|p| PrimitiveEdit::Delete { id: p.id })
            .collect();
        let _ = rest.apply(&PrimitiveEdit::Batch(others));
        let _ = rest.apply(&PrimitiveEdit::Extrude {
            id: top,
            depth: height + thickness,
        });
    }
    close_open_polygons(&mut ground, thickness);
    close_open_polygons(&mut rest, thickness);
    [ground, rest]
}

/// Extrudes every polygon of `set` that is no face of a solid `thickness` against its
/// normal; one the extrusion refuses (a degenerate outline) stays open.
fn close_open_polygons(set: &mut PrimitiveSet, thickness: f64) {
    let open: Vec<_> = set.open_polygons().iter().map(|p| p.id).collect();
    for id in open {
        let _ = set.apply(&PrimitiveEdit::Extrude {
            id,
            depth: thickness,
        });
    }
}

/// The exact narrow-band TSDF of the primitives' mesh over the box `[lo, hi]`, built from
/// the triangles touching the box (the ground may reach much further).
fn primitive_tsdf(
    fit: &SceneFit,
    voxel: f64,
    trunc: f64,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
) -> Tsdf {
    let [ground, rest] = primitive_meshes(fit, trunc, lo, hi);
    let mut tsdf = Tsdf::from_mesh_in_box(&rest, voxel, trunc, lo, hi);
    tsdf.union_with(&Tsdf::from_mesh_in_box(&ground, voxel, trunc, lo, hi));
    tsdf
}

/// The meshes of the two parts of [`closed_terrain`] (slabs `2 × trunc` deep), less the
/// triangles outside `[lo, hi]`.
fn primitive_meshes(
    fit: &SceneFit,
    trunc: f64,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
) -> [crate::mesh::TriangleMesh; 2] {
    closed_terrain(&fit.primitives, fit.up, fit.ground_offset, 2.0 * trunc).map(|set| {
        let mesh = super::export::terrain_mesh(&set);
        crate::mesh::TriangleMesh {
            faces: mesh
                .faces
                .iter()
                .copied()
                .filter(|f| {
                    let [a, b, c] = f.map(|i| mesh.vertices[i as usize].coords);
                    let (tl, th) = (a.inf(&b).inf(&c), a.sup(&b).sup(&c));
                    (0..3).all(|k| th[k] >= lo[k] && tl[k] <= hi[k])
                })
                .collect(),
            vertices: mesh.vertices,
        }
    })
}

/// Why the terrain edits could not be applied (the stage is left unchanged).
#[derive(Debug, PartialEq, thiserror::Error)]
#[error("terrain edit {index} ({kind}): {source}")]
pub struct TerrainEditError {
    /// Index of the failing edit in the list.
    pub index: usize,
    /// The edit's kind (`Translate`, `Delete`, …).
    pub kind: &'static str,
    #[source]
    pub source: EditError,
}

/// The variant name of an edit, for messages.
pub fn edit_kind(edit: &PrimitiveEdit) -> &'static str {
    match edit {
        PrimitiveEdit::MoveVertex { .. } => "MoveVertex",
        PrimitiveEdit::SetOutline { .. } => "SetOutline",
        PrimitiveEdit::Translate { .. } => "Translate",
        PrimitiveEdit::Rotate { .. } => "Rotate",
        PrimitiveEdit::Add { .. } => "Add",
        PrimitiveEdit::Delete { .. } => "Delete",
        PrimitiveEdit::Merge { .. } => "Merge",
        PrimitiveEdit::Extrude { .. } => "Extrude",
        PrimitiveEdit::SetSolid { .. } => "SetSolid",
        PrimitiveEdit::Batch(_) => "Batch",
    }
}

/// Applies the user's terrain edits, in order, to the fitted primitives of `stage` (π³
/// world units, the frame of `stage.fit.primitives`), then re-derives what depends on
/// them: the ground offset (when the ground polygon was moved), the export frame and the
/// primitive TSDF (`tsdf_mesh`). The point cloud and its TSDF are untouched, so only the
/// stages downstream of the terrain (alignment, consistency, retarget, export) need to
/// run again. `settings` must be the ones the stage was built with. On error nothing is
/// changed and the error names the failing edit's index.
pub fn apply_terrain_edits(
    clip: &Clip,
    settings: &SceneSettings,
    stage: &mut SceneStage,
    edits: &[PrimitiveEdit],
) -> Result<(), TerrainEditError> {
    if edits.is_empty() {
        return Ok(());
    }
    let mut fit = stage.fit.clone();
    for (index, edit) in edits.iter().enumerate() {
        fit.primitives
            .apply(edit)
            .map_err(|source| TerrainEditError {
                index,
                kind: edit_kind(edit),
                source,
            })?;
    }
    let before = stage.fit.ground.and_then(|id| stage.fit.primitives.get(id));
    if let Some(g) = fit.ground.and_then(|id| fit.primitives.get(id))
        && before != Some(g)
    {
        // The edited ground: its plane through its centroid.
        fit.ground_offset = g.centroid().coords.dot(&fit.up);
    }
    let t = Instant::now();
    let (lo, hi) = tsdf_region(clip, &stage.cloud, &settings.tsdf);
    let (voxel, trunc) = tsdf_voxel(&stage.cloud, &settings.tsdf);
    stage.tsdf_mesh = Arc::new(primitive_tsdf(&fit, voxel, trunc, lo, hi));
    stage.timings.tsdf_mesh_ms = t.elapsed().as_secs_f64() * 1e3;
    stage.frame = stage_frame(clip, &fit);
    stage.fit = fit;
    Ok(())
}

/// Heights above the ground of the horizontal non-ground polygons (box tops, steps), in
/// the units of `frame`.
pub fn top_heights(stage: &SceneStage, frame: &ExportFrame) -> Vec<f64> {
    let set = frame.primitives(&stage.fit.primitives);
    let mut h: Vec<f64> = set
        .polygons
        .iter()
        .filter(|p| p.kind == SurfaceKind::Top)
        .map(|p| p.origin.z)
        .collect();
    h.sort_by(f64::total_cmp);
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::polygon::Polygon2;
    use crate::scene::primitives::PlanarPolygon;

    /// One open wall: the unit square in the plane x = 0 from z = 0 to 1, facing +x.
    fn wall() -> PrimitiveSet {
        let mut set = PrimitiveSet::new();
        let id = set.allocate_id();
        let mut poly = PlanarPolygon::new(
            id,
            Point3::new(0.0, -0.5, 0.0),
            Vector3::x(),
            Vector3::y(),
            Polygon2::new(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
        );
        poly.outline.make_ccw();
        poly.kind = SurfaceKind::Wall;
        set.insert(poly).unwrap();
        set
    }

    fn fit_of(primitives: PrimitiveSet) -> SceneFit {
        SceneFit {
            primitives,
            up: Vector3::z(),
            ground_offset: 0.0,
            ground: None,
            regions: Vec::new(),
        }
    }

    #[test]
    fn an_open_wall_is_solid_only_just_behind_it() {
        let set = wall();
        let (voxel, trunc) = (0.02, 0.08);
        let (lo, hi) = (Vector3::repeat(-1.5), Vector3::repeat(1.5));
        let tsdf = primitive_tsdf(&fit_of(set.clone()), voxel, trunc, lo, hi);
        // In front of the wall: free; just behind its face: inside the slab.
        assert!(tsdf.distance(&Vector3::new(0.05, 0.0, 0.5)) > 0.04);
        let behind = tsdf.distance(&Vector3::new(-0.04, 0.0, 0.5));
        assert!((behind + 0.04).abs() < 0.01, "{behind}");
        // Behind the wall's plane but a metre past its top edge (a person's head beside
        // a box whose top was not found): free space, as far as the band can tell.
        let head = Vector3::new(-0.8, 0.0, 1.3);
        assert!(
            tsdf.distance(&head) >= trunc * 0.99,
            "{}",
            tsdf.distance(&head)
        );
        // The open sheet's own field called it inside (the cause).
        let open = Tsdf::from_mesh_in_box(
            &crate::scene::export::terrain_mesh(&set),
            voxel,
            trunc,
            lo,
            hi,
        );
        assert!(
            open.distance(&head) <= -trunc * 0.99,
            "{}",
            open.distance(&head)
        );
    }

    #[test]
    fn inside_a_box_on_the_ground_the_field_points_up_and_out() {
        let mut set = PrimitiveSet::new();
        let square = |set: &mut PrimitiveSet, z: f64, half: f64, kind: SurfaceKind| {
            let id = set.allocate_id();
            let mut poly = PlanarPolygon::new(
                id,
                Point3::new(0.0, 0.0, z),
                Vector3::z(),
                Vector3::x(),
                Polygon2::new(vec![
                    [-half, -half],
                    [half, -half],
                    [half, half],
                    [-half, half],
                ]),
            );
            poly.kind = kind;
            set.insert(poly).unwrap();
            id
        };
        square(&mut set, 0.0, 2.0, SurfaceKind::Ground);
        let top = square(&mut set, 0.26, 0.5, SurfaceKind::Top);
        set.apply(&PrimitiveEdit::Extrude {
            id: top,
            depth: 0.26,
        })
        .unwrap();
        let (voxel, trunc) = (0.02, 0.2);
        let (lo, hi) = (Vector3::repeat(-1.0), Vector3::repeat(1.0));
        // Below the box's middle height the nearest face of the one mesh is the box's
        // bottom or the ground's face under it (the cause).
        let one = Tsdf::from_mesh_in_box(
            &crate::scene::export::terrain_mesh(&closed_terrain_one(&set, 2.0 * trunc)),
            voxel,
            trunc,
            lo,
            hi,
        );
        let tsdf = primitive_tsdf(&fit_of(set), voxel, trunc, lo, hi);
        for z in [0.08, 0.1, 0.12] {
            let p = Vector3::new(0.1, 0.05, z);
            let (d, g) = tsdf.distance_and_gradient(&p);
            // The nearest way out is the top, 0.26 − z up (the walls are 0.45 away).
            assert!((d + (0.26 - z)).abs() < 0.01, "z {z}: {d}");
            assert!(g.z > 0.9, "z {z}: gradient {g:?}");
            let (d1, g1) = one.distance_and_gradient(&p);
            assert!(d1 > d + 0.02 || g1.z < 0.0, "z {z}: one mesh {d1} {g1:?}");
        }
    }

    /// The terrain as one mesh with its open polygons closed (what the TSDF was before).
    fn closed_terrain_one(primitives: &PrimitiveSet, thickness: f64) -> PrimitiveSet {
        let mut set = primitives.clone();
        close_open_polygons(&mut set, thickness);
        set
    }
}
