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
    TsdfMesh(ScenePoints, SceneFit, Tsdf, Box<MeshTsdfSteps>),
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
                0.8 + 0.2 * m.bricks_done() as f64 / m.bricks().max(1) as f64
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
                let done = mesh.step(size.bricks);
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
                        tsdf_mesh: Arc::new((*mesh).finish()),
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
        let mesh = Box::new(MeshTsdfSteps::in_box(
            &primitive_mesh(&fit.primitives, self.lo, self.hi),
            self.voxel,
            self.trunc,
            self.lo,
            self.hi,
        ));
        Piece::TsdfMesh(cloud, fit, self.tsdf, mesh)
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

/// The exact narrow-band TSDF of the primitives' mesh over the box `[lo, hi]`, built from
/// the triangles touching the box (the ground may reach much further).
fn primitive_tsdf(
    primitives: &PrimitiveSet,
    voxel: f64,
    trunc: f64,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
) -> Tsdf {
    Tsdf::from_mesh_in_box(&primitive_mesh(primitives, lo, hi), voxel, trunc, lo, hi)
}

/// The closed terrain mesh of the primitives, less the triangles outside `[lo, hi]`.
fn primitive_mesh(
    primitives: &PrimitiveSet,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
) -> crate::mesh::TriangleMesh {
    let mesh = super::export::terrain_mesh(primitives);
    crate::mesh::TriangleMesh {
        vertices: mesh.vertices.clone(),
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
    }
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
    stage.tsdf_mesh = Arc::new(primitive_tsdf(&fit.primitives, voxel, trunc, lo, hi));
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
