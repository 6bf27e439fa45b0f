//! The reconstruction pipeline on one clip: scene → alignment → contacts → consistency,
//! and what it exports (the metric human in the export frame, quality figures).

use super::contacts::{
    BandEdits, ContactPairs, ContactSettings, PartOverrides, contact_candidates, pair_contacts,
};
use super::settings::ReconSettings;
use super::solver::{
    ContactPair, Problem, Snapshot, Solver, Stage, State, world_joints, world_vertices,
};
use crate::bundle::{Clip, TrimError};
use crate::geometry::SignedDistance;
use crate::quality::{self, QualityFigures};
use crate::scene::fit::ExportFrame;
use crate::scene::primitives::PrimitiveEdit;
use crate::scene::stage::{
    SceneSettings, SceneStage, TerrainEditError, apply_terrain_edits, run_scene_stage,
};
use crate::skeleton::VertexPart;
use crate::tsdf::Tsdf;
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::sync::Arc;
use web_time::Instant;

/// All settings of a run (the settings file's layout).
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct RunSettings {
    pub recon: ReconSettings,
    pub contacts: ContactSettings,
    pub scene: SceneSettings,
    /// Which TSDF drives L_p and L_fs.
    pub tsdf_source: TsdfSource,
    /// MeshRetarget (the robot stage).
    pub retarget: crate::retarget::RetargetSettings,
}

/// The TSDF the optimiser queries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TsdfSource {
    /// The exact distance to the fitted polygon primitives (noise-free surfaces).
    #[default]
    Primitives,
    /// The fusion of the background points and normals (the paper's TSDF).
    Points,
}

/// The user's edits that the reconstruction takes as input. Every field has a default, so
/// an edits file from an older build (band and parts only) still loads.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct ReconEdits {
    /// Contact band strokes.
    pub band: BandEdits,
    /// Per-frame contact part overrides.
    pub parts: PartOverrides,
    /// Terrain edits, applied in order to the fitted primitives (π³ world units, the frame
    /// of `SceneStage::fit.primitives`; `ExportFrame::edit_to_world` converts an edit
    /// made in the metric export frame) after scene fitting and before the primitive
    /// TSDF, so they change alignment, consistency, retarget and the terrain export.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub terrain: Vec<PrimitiveEdit>,
    /// The clip's frame range `[start, end)` to use; `None` = every frame. Frame indices
    /// of the band and part edits count from `start` (the trimmed clip's frames).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trim: Option<[usize; 2]>,
}

/// Why a reconstruction could not run (bad edits; the input clip is already validated).
#[derive(Debug, thiserror::Error)]
pub enum ReconError {
    #[error(transparent)]
    Trim(#[from] TrimError),
    #[error(
        "the edits trim the clip to [{}, {}) ({} frames) but the clip given has {frames} frames: trim it first (trim_clip)",
        .trim[0], .trim[1], .trim[1].saturating_sub(.trim[0])
    )]
    NotTrimmed { trim: [usize; 2], frames: usize },
    #[error(transparent)]
    Terrain(#[from] TerrainEditError),
}

/// The clip the edits ask for: `clip` itself without a trim, else its frames
/// `[start, end)` (an empty or out-of-range trim is an error).
pub fn trim_clip<'a>(clip: &'a Clip, edits: &ReconEdits) -> Result<Cow<'a, Clip>, ReconError> {
    match edits.trim {
        None => Ok(Cow::Borrowed(clip)),
        Some(r) if r == [0, clip.meta.frames] => Ok(Cow::Borrowed(clip)),
        Some(r) => Ok(Cow::Owned(clip.trimmed(r)?)),
    }
}

/// The scene stage with the user's terrain edits applied (see [`apply_terrain_edits`]).
pub fn edited_scene_stage(
    clip: &Clip,
    settings: &SceneSettings,
    edits: &ReconEdits,
) -> Result<SceneStage, ReconError> {
    let mut scene = run_scene_stage(clip, settings);
    apply_terrain_edits(clip, settings, &mut scene, &edits.terrain)?;
    Ok(scene)
}

/// Per-stage wall times, ms.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunTimings {
    pub scene_ms: f64,
    pub problem_ms: f64,
    pub alignment_ms: f64,
    pub contacts_ms: f64,
    pub consistency_ms: f64,
    pub consistency_iterations: usize,
    pub consistency_step_ms_median: f64,
}

/// A finished reconstruction.
pub struct Reconstruction {
    pub scene: SceneStage,
    pub state: State,
    pub contacts: ContactPairs,
    pub alignment: Vec<Snapshot>,
    pub consistency: Vec<Snapshot>,
    pub timings: RunTimings,
    /// Export frame at the recovered α.
    pub frame: ExportFrame,
}

/// Signed distance in the export frame over a π³-unit TSDF.
pub struct ExportSdf<'a> {
    pub tsdf: &'a Tsdf,
    pub frame: ExportFrame,
}

impl SignedDistance for ExportSdf<'_> {
    fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        let x = self.frame.rotation.transpose() * (p / self.frame.scale - self.frame.translation);
        self.frame.scale * self.tsdf.distance(&x)
    }
}

/// Pairs the candidates with the current estimate and returns the solver's contacts.
pub fn contacts_for_state(
    clip: &Clip,
    candidates: &[Vec<super::contacts::Candidate>],
    state: &State,
    settings: &ContactSettings,
    overrides: &PartOverrides,
) -> (ContactPairs, Vec<Vec<ContactPair>>) {
    let parts = clip
        .human
        .vertex_part
        .clone()
        .unwrap_or_else(|| vec![VertexPart::OtherContact as u8; clip.human.num_vertices]);
    let world = |t: usize| -> Vec<Vector3<f64>> {
        world_vertices(clip, t, state)
            .into_iter()
            .map(|p| p.coords)
            .collect()
    };
    let pairs = pair_contacts(
        candidates,
        &world,
        state.alpha,
        &parts,
        settings,
        overrides,
        clip.meta.fps,
    );
    let nv = clip.human.num_vertices;
    let solver_pairs = pairs
        .pairs
        .iter()
        .enumerate()
        .map(|(t, ps)| {
            ps.iter()
                .map(|p| {
                    let o = (t * nv + p.vertex as usize) * 3;
                    let v = &clip.human.vertices[o..o + 3];
                    ContactPair {
                        vertex_c: Vector3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2])),
                        point: p.point,
                    }
                })
                .collect()
        })
        .collect();
    (pairs, solver_pairs)
}

/// Runs the whole reconstruction. `progress(stage, fraction)` is called as it goes.
///
/// `clip` must already be trimmed as `edits.trim` says ([`trim_clip`]; a clip whose frame
/// count does not match the trim is an error); the terrain edits are applied here, after
/// scene fitting. A bad terrain edit is an error naming its index.
pub fn reconstruct(
    clip: &Clip,
    settings: &RunSettings,
    edits: &ReconEdits,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<Reconstruction, ReconError> {
    reconstruct_observed(clip, settings, edits, progress, &mut |_, _| {})
}

/// [`reconstruct`], also calling `on_step(stage, snapshot)` after every solver iteration
/// (alignment, then consistency) as it happens: for live views of the losses. The result
/// is the same as [`reconstruct`]'s.
pub fn reconstruct_observed(
    clip: &Clip,
    settings: &RunSettings,
    edits: &ReconEdits,
    progress: &mut dyn FnMut(&str, f64),
    on_step: &mut dyn FnMut(Stage, &Snapshot),
) -> Result<Reconstruction, ReconError> {
    if let Some(trim) = edits.trim
        && clip.meta.frames != trim[1].saturating_sub(trim[0])
    {
        return Err(ReconError::NotTrimmed {
            trim,
            frames: clip.meta.frames,
        });
    }
    let mut timings = RunTimings::default();
    progress("scene", 0.0);
    let t0 = Instant::now();
    let scene = edited_scene_stage(clip, &settings.scene, edits)?;
    timings.scene_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(reconstruct_from_scene_observed(
        clip, scene, settings, edits, timings, progress, on_step,
    ))
}

/// The reconstruction downstream of a (possibly edited) scene stage: alignment, contacts,
/// consistency. For the studio, which re-runs only these after a terrain edit
/// ([`apply_terrain_edits`]); `timings.scene_ms` is passed through. Ignores
/// `edits.terrain` and `edits.trim` (already applied to `scene` and `clip`).
pub fn reconstruct_from_scene(
    clip: &Clip,
    scene: SceneStage,
    settings: &RunSettings,
    edits: &ReconEdits,
    timings: RunTimings,
    progress: &mut dyn FnMut(&str, f64),
) -> Reconstruction {
    reconstruct_from_scene_observed(
        clip,
        scene,
        settings,
        edits,
        timings,
        progress,
        &mut |_, _| {},
    )
}

/// [`reconstruct_from_scene`] with `on_step` called after every solver iteration (see
/// [`reconstruct_observed`]).
pub fn reconstruct_from_scene_observed(
    clip: &Clip,
    scene: SceneStage,
    settings: &RunSettings,
    edits: &ReconEdits,
    mut timings: RunTimings,
    progress: &mut dyn FnMut(&str, f64),
    on_step: &mut dyn FnMut(Stage, &Snapshot),
) -> Reconstruction {
    progress("alignment", 0.2);
    let t1 = Instant::now();
    let mut problem = Arc::new(Problem::new(
        clip,
        problem_tsdf(&scene, settings),
        &settings.recon,
    ));
    timings.problem_ms = t1.elapsed().as_secs_f64() * 1e3;
    let t2 = Instant::now();
    let initial = problem.initial_state();
    let mut align = Solver::new(
        problem.clone(),
        settings.recon.clone(),
        Stage::Alignment,
        initial,
    );
    let alignment = align.run_observed(&mut |s| on_step(Stage::Alignment, s));
    let aligned = align.state.clone();
    drop(align);
    timings.alignment_ms = t2.elapsed().as_secs_f64() * 1e3;
    progress("contacts", 0.5);
    let t3 = Instant::now();
    let candidates = contact_candidates(clip, &settings.contacts, &edits.band);
    let (contacts, pairs) = contacts_for_state(
        clip,
        &candidates,
        &aligned,
        &settings.contacts,
        &edits.parts,
    );
    if let Some(p) = Arc::get_mut(&mut problem) {
        p.set_contacts(pairs);
    }
    timings.contacts_ms = t3.elapsed().as_secs_f64() * 1e3;
    progress("consistency", 0.6);
    let t4 = Instant::now();
    let mut cons = Solver::new(problem, settings.recon.clone(), Stage::Consistency, aligned);
    let mut consistency = Vec::new();
    let mut step_ms = Vec::new();
    let max = settings.recon.max_iterations.max(1.0) as usize;
    for i in 0..max {
        let ts = Instant::now();
        let s = cons.step();
        step_ms.push(ts.elapsed().as_secs_f64() * 1e3);
        on_step(Stage::Consistency, &s);
        let done = s.converged;
        consistency.push(s);
        progress("consistency", 0.6 + 0.4 * (i + 1) as f64 / max as f64);
        if done {
            break;
        }
    }
    timings.consistency_ms = t4.elapsed().as_secs_f64() * 1e3;
    timings.consistency_iterations = consistency.len();
    timings.consistency_step_ms_median = crate::stats::median(step_ms).unwrap_or(0.0);
    progress("done", 1.0);
    // The export frame from the optimised human: x along its mean facing direction,
    // origin on the ground under its first pelvis (DESIGN.md), metres at the recovered α.
    let frame = optimised_frame(clip, &scene, &cons.state);
    Reconstruction {
        scene,
        state: cons.state.clone(),
        contacts,
        alignment,
        consistency,
        timings,
        frame,
    }
}

/// The export frame of a state: the fit's up and ground, x along the state's mean facing
/// direction (hips and shoulders), origin under its first pelvis, scale α.
pub fn optimised_frame(clip: &Clip, scene: &SceneStage, state: &State) -> ExportFrame {
    use crate::skeleton::joint;
    let up = scene.fit.up;
    let mut facing = Vector3::zeros();
    for t in 0..clip.meta.frames {
        let j = world_joints(clip, t, state);
        let across =
            (j[joint::L_HIP] - j[joint::R_HIP]) + (j[joint::L_SHOULDER] - j[joint::R_SHOULDER]);
        facing += across.cross(&up);
    }
    let pelvis = world_joints(clip, 0, state)[joint::PELVIS];
    let origin_pi3 = Point3::from(pelvis.coords / state.alpha);
    if facing.norm() == 0.0 {
        return scene.frame.with_scale(state.alpha);
    }
    ExportFrame::new(up, scene.fit.ground_offset, facing, origin_pi3, state.alpha)
}

pub fn problem_tsdf(scene: &SceneStage, settings: &RunSettings) -> Arc<Tsdf> {
    Arc::new(match settings.tsdf_source {
        TsdfSource::Primitives => scene.tsdf_mesh.clone(),
        TsdfSource::Points => scene.tsdf_points.clone(),
    })
}

/// The joints of a state in the export frame, every frame (T·J, frame-major).
pub fn export_joints(clip: &Clip, state: &State, frame: &ExportFrame) -> Vec<Point3<f64>> {
    (0..clip.meta.frames)
        .flat_map(|t| {
            world_joints(clip, t, state)
                .iter()
                .map(|p| frame.metric_point(p))
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The body vertices of frame `t` of a state in the export frame (V). A long clip's
/// vertices are made a frame at a time from this: all of them at once in f64 were the
/// largest allocation of a run (2 GB at 10 000 frames).
pub fn export_vertices(
    clip: &Clip,
    t: usize,
    state: &State,
    frame: &ExportFrame,
) -> Vec<Point3<f64>> {
    world_vertices(clip, t, state)
        .iter()
        .map(|p| frame.metric_point(p))
        .collect()
}

/// The human of a state in the export frame: joints (T·J) and vertices (T·V), every frame
/// held at once (tests and short clips; a run goes a frame at a time through
/// [`export_joints`] and [`export_vertices`]).
pub fn export_human(
    clip: &Clip,
    state: &State,
    frame: &ExportFrame,
) -> (Vec<Point3<f64>>, Vec<Point3<f64>>) {
    let vertices = (0..clip.meta.frames)
        .into_par_iter()
        .flat_map_iter(|t| export_vertices(clip, t, state, frame))
        .collect();
    (export_joints(clip, state, frame), vertices)
}

/// One frame's vertices, made on demand: `vertices(t)` (V points).
pub type FrameVertices<'a> = dyn Fn(usize) -> Vec<Point3<f64>> + Sync + 'a;

/// DESIGN.md's quality figures of an exported human against the terrain SDF;
/// `vertices(t)` gives frame `t`'s vertices (export frame).
pub fn human_quality(
    clip: &Clip,
    joints: &[Point3<f64>],
    vertices: &FrameVertices<'_>,
    contacts: &ContactPairs,
    sdf: &dyn SignedDistance,
) -> QualityFigures {
    human_quality_detail(clip, joints, vertices, contacts, sdf).figures
}

/// [`human_quality`] with the per-frame penetration and foot skate it is made of (the
/// studio's quality strips).
pub struct HumanQualityDetail {
    pub figures: QualityFigures,
    pub penetration: quality::PenetrationStats,
    pub skate: quality::FootSkate,
}

/// [`human_quality`] and its per-frame parts. One pass over the frames (in parallel, a
/// frame's vertices made, used and dropped): the deepest penetration, the foot-sole
/// points and the contact vertices of each frame.
pub fn human_quality_detail(
    clip: &Clip,
    joints: &[Point3<f64>],
    vertices: &FrameVertices<'_>,
    contacts: &ContactPairs,
    sdf: &dyn SignedDistance,
) -> HumanQualityDetail {
    let nj = clip.meta.joint_names.len();
    let t = clip.meta.frames;
    // Feet: every 4th sole vertex of each foot as a track.
    let parts = clip.human.vertex_part.clone().unwrap_or_default();
    let feet: Vec<usize> = parts
        .iter()
        .enumerate()
        .filter(|(_, p)| **p == VertexPart::LeftFoot as u8 || **p == VertexPart::RightFoot as u8)
        .map(|(i, _)| i)
        .step_by(4)
        .collect();
    // Per frame: the deepest penetration, the foot-sole points, the contact vertices.
    type FrameParts = (f64, Vec<Vector3<f64>>, Vec<Vector3<f64>>);
    let per_frame: Vec<FrameParts> = (0..t)
        .into_par_iter()
        .map(|f| {
            let v = vertices(f);
            let deepest = quality::deepest_penetration(v.iter().map(|p| p.coords), sdf);
            let feet = feet.iter().map(|&i| v[i].coords).collect();
            let touching = contacts
                .pairs
                .get(f)
                .map(|ps| ps.iter().map(|p| v[p.vertex as usize].coords).collect())
                .unwrap_or_default();
            (deepest, feet, touching)
        })
        .collect();
    let pen =
        quality::PenetrationStats::from_per_frame(per_frame.iter().map(|(d, _, _)| *d).collect());
    let tracks: Vec<Vec<Vector3<f64>>> = (0..feet.len())
        .map(|k| per_frame.iter().map(|(_, feet, _)| feet[k]).collect())
        .collect();
    let skate = quality::foot_skate(&tracks, sdf);
    let contact = quality::contact_distance_m(per_frame.iter().flat_map(|(_, _, c)| c.iter()), sdf);
    let jframes: Vec<Vec<Vector3<f64>>> = (0..t)
        .map(|f| {
            joints[f * nj..(f + 1) * nj]
                .iter()
                .map(|p| p.coords)
                .collect()
        })
        .collect();
    let jitter = quality::jitter(&jframes, clip.meta.fps);
    HumanQualityDetail {
        figures: QualityFigures::new(&pen, &skate, contact, &jitter),
        penetration: pen,
        skate,
    }
}
