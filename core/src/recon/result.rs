//! What the reconstruction hands on: the metric human in the export frame (joints,
//! vertices a frame at a time), the export frame of a state, the solver's contacts from the
//! paired candidates, the TSDF the optimiser queries, and the human's quality figures. The
//! stages themselves are sequenced once, by [`crate::run::Run`].

use super::contacts::{Candidate, ContactPairs, ContactSettings, PartOverrides, pair_contacts};
use super::solver::{ContactPair, State, world_joints, world_vertices};
use crate::bundle::Clip;
use crate::geometry::SignedDistance;
use crate::quality::{self, QualityFigures};
use crate::scene::fit::ExportFrame;
use crate::scene::stage::SceneStage;
use crate::skeleton::VertexPart;
use crate::tsdf::Tsdf;
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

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
    candidates: &[Vec<Candidate>],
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
                        vertex: p.vertex,
                        vertex_c: Vector3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2])),
                        point: p.point,
                    }
                })
                .collect()
        })
        .collect();
    (pairs, solver_pairs)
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

/// The TSDF the alignment and consistency query.
pub fn problem_tsdf(scene: &SceneStage, source: TsdfSource) -> Arc<Tsdf> {
    match source {
        TsdfSource::Primitives => scene.tsdf_mesh.clone(),
        TsdfSource::Points => scene.tsdf_points.clone(),
    }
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

/// The foot vertices the human's skate is measured on: every 4th vertex of either foot.
pub fn skate_vertices(parts: &[u8]) -> Vec<usize> {
    parts
        .iter()
        .enumerate()
        .filter(|(_, p)| **p == VertexPart::LeftFoot as u8 || **p == VertexPart::RightFoot as u8)
        .map(|(i, _)| i)
        .step_by(4)
        .collect()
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
    let feet = skate_vertices(clip.human.vertex_part.as_deref().unwrap_or_default());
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
