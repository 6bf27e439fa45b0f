//! What the UI knows of the open clip's solution: the latest snapshot of every stage as the
//! worker streams it, the loss histories, and the per-frame quality strips once a run ends.

use meshmimic_core::bundle::Clip;
use meshmimic_core::geometry::SignedDistance;
use meshmimic_core::recon::contacts::ContactPairs;
use meshmimic_core::recon::result::{
    ExportSdf, export_joints, export_vertices, human_quality_detail,
};
use meshmimic_core::recon::solver::{Snapshot, State};
use meshmimic_core::retarget::{
    RetargetProblem, RetargetSnapshot, RobotConfig, robot_quality_tracked,
};
use meshmimic_core::run::{RunResult, SceneView, StageId, Update};
use meshmimic_core::scene::fit::ExportFrame;
use meshmimic_core::skeleton::VertexPart;
use nalgebra::{Point3, Vector3};
use std::sync::Arc;

/// Per-frame quality of a finished run (what the timeline's strips show).
#[derive(Clone, Debug, Default)]
pub struct Strips {
    /// Human: deepest penetration (m, ≥ 0).
    pub human_penetration: Vec<f64>,
    /// Human: mean slide of the feet in stance since the previous frame (m).
    pub human_skate: Vec<f64>,
    /// Feet the reconstruction says are in contact but are more than 2 cm above the
    /// terrain (m: the larger gap of the two feet, 0 when none floats).
    pub floating_feet: Vec<f64>,
    /// Robot: deepest collision-sphere penetration (m).
    pub robot_penetration: Vec<f64>,
    /// Robot: stance-foot slide (m).
    pub robot_skate: Vec<f64>,
    /// Robot: joints at (within 1 mrad of) or past a limit.
    pub joint_limit_hits: Vec<f64>,
    /// Robot: the larger horizontal distance of its ankle links from the person's ankles
    /// (m).
    pub robot_feet: Vec<f64>,
}

/// One-line quality summary of a clip (the library shows it).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Summary {
    pub human_penetration_max_m: f64,
    pub human_skate_m: f64,
    pub robot_penetration_max_m: f64,
    pub joint_limit_hits: usize,
}

/// The open clip's solution as streamed.
#[derive(Default)]
pub struct Live {
    pub generation: u64,
    pub scene: Option<Arc<SceneView>>,
    pub state: Option<Arc<State>>,
    pub frame: Option<Arc<ExportFrame>>,
    pub contacts: Option<Arc<ContactPairs>>,
    pub robot_problem: Option<Arc<RetargetProblem>>,
    pub robot: Vec<Option<RobotConfig>>,
    pub alignment: Vec<Snapshot>,
    pub consistency: Vec<Snapshot>,
    pub retarget: Vec<RetargetSnapshot>,
    pub stage: Option<StageId>,
    pub fraction: f64,
    pub done_ms: Option<f64>,
    pub error: Option<String>,
    /// Bumped on every change (the 3D geometry and overlays rebuild on change).
    pub version: u64,
    pub strips: Option<Strips>,
    pub summary: Option<Summary>,
    /// The finished run on screen (what an export writes, without running it again).
    pub result: Option<Arc<RunResult>>,
}

impl Live {
    /// Takes one update of the current generation.
    pub fn apply(&mut self, clip: &Clip, u: Update) {
        self.version += 1;
        match u {
            Update::Stage { stage, fraction } => {
                self.stage = Some(stage);
                self.fraction = fraction;
                if stage < StageId::Done {
                    self.done_ms = None;
                }
            }
            Update::Scene(s) => self.scene = Some(s),
            Update::Recon {
                stage,
                snapshot,
                state,
                frame,
            } => {
                match stage {
                    meshmimic_core::recon::solver::Stage::Alignment => {
                        self.alignment.push(snapshot)
                    }
                    meshmimic_core::recon::solver::Stage::Consistency => {
                        self.consistency.push(snapshot)
                    }
                }
                self.state = Some(state);
                self.frame = Some(frame);
            }
            Update::Contacts(c) => self.contacts = Some(c),
            Update::RobotSetup(p) => {
                self.robot = vec![None; p.frames()];
                self.robot_problem = Some(p);
                self.retarget.clear();
            }
            Update::Robot {
                frame,
                config,
                snapshot,
            } => {
                if let Some(slot) = self.robot.get_mut(frame) {
                    *slot = Some(config);
                }
                self.retarget.push(snapshot);
            }
            Update::Done { ms, result } => {
                self.done_ms = Some(ms);
                self.result = Some(result);
                self.stage = Some(StageId::Done);
                self.fraction = 1.0;
                self.compute_strips(clip);
            }
            Update::Failed(e) => self.error = Some(e),
        }
    }

    /// Clears the histories of the stages a restart from `from` reruns.
    pub fn restart(&mut self, from: StageId) {
        if from <= StageId::Alignment {
            self.alignment.clear();
        }
        if from <= StageId::Consistency {
            self.consistency.clear();
        }
        self.retarget.clear();
        self.done_ms = None;
        self.result = None;
        self.error = None;
        // The run restarts there: not "done" (the last run's) until it has finished again.
        self.stage = Some(from);
        self.fraction = 0.0;
        self.version += 1;
    }

    /// The robot configurations when every frame is solved.
    pub fn robot_configs(&self) -> Option<Vec<RobotConfig>> {
        self.robot.iter().cloned().collect()
    }

    fn compute_strips(&mut self, clip: &Clip) {
        let (Some(scene), Some(state), Some(frame)) = (&self.scene, &self.state, &self.frame)
        else {
            return;
        };
        let t_n = clip.meta.frames;
        let joints = export_joints(clip, state, frame);
        let vertices = |t: usize| export_vertices(clip, t, state, frame);
        let sdf = ExportSdf {
            tsdf: &scene.stage.tsdf_mesh,
            frame: (**frame).clone(),
        };
        let empty = ContactPairs::default();
        let contacts = self.contacts.as_deref().unwrap_or(&empty);
        // The same figures report.json carries, with their per-frame parts.
        let q = human_quality_detail(clip, &joints, &vertices, contacts, &sdf);
        let parts = clip.human.vertex_part.clone().unwrap_or_default();
        let foot = |want: VertexPart| -> Vec<usize> {
            parts
                .iter()
                .enumerate()
                .filter(|(_, p)| **p == want as u8)
                .map(|(i, _)| i)
                .collect()
        };
        let feet = [foot(VertexPart::LeftFoot), foot(VertexPart::RightFoot)];
        let floating: Vec<f64> = (0..t_n)
            .map(|t| {
                let Some(c) = self.contacts.as_ref().and_then(|c| c.state.get(t)) else {
                    return 0.0;
                };
                let standing: Vec<usize> =
                    (0..2).filter(|&k| c[k] && !feet[k].is_empty()).collect();
                if standing.is_empty() {
                    return 0.0;
                }
                let v = vertices(t);
                standing
                    .into_iter()
                    .map(|k| {
                        let gap = feet[k]
                            .iter()
                            .map(|&i| sdf.signed_distance(&v[i].coords))
                            .fold(f64::INFINITY, f64::min);
                        if gap > 0.02 { gap } else { 0.0 }
                    })
                    .fold(0.0, f64::max)
            })
            .collect();
        let mut strips = Strips {
            human_penetration: q.penetration.per_frame_max_m,
            human_skate: q.skate.per_frame_m,
            floating_feet: floating,
            ..Default::default()
        };
        let mut summary = Summary {
            human_penetration_max_m: q.figures.penetration_max_m,
            human_skate_m: q.figures.foot_skate_m,
            ..Default::default()
        };
        if let (Some(p), Some(configs)) = (&self.robot_problem, self.robot_configs()) {
            let nj = clip.meta.joint_names.len().max(1);
            let human: Vec<Vec<Vector3<f64>>> = joints
                .chunks(nj)
                .map(|c| c.iter().map(|p| p.coords).collect())
                .collect();
            let q = robot_quality_tracked(p, &configs, &human);
            strips.robot_feet = q
                .tracking
                .map(|t| t.per_frame_feet_horizontal_m)
                .unwrap_or_default();
            strips.robot_penetration = q.per_frame_penetration_m.clone();
            strips.robot_skate = q.per_frame_foot_skate_m.clone();
            strips.joint_limit_hits = configs
                .iter()
                .map(|c| {
                    p.robot
                        .joints
                        .iter()
                        .zip(&c.q)
                        .filter(|(j, v)| **v <= j.range.0 + 1e-3 || **v >= j.range.1 - 1e-3)
                        .count() as f64
                })
                .collect();
            summary.robot_penetration_max_m = q.common.penetration_max_m;
            summary.joint_limit_hits = q.joint_limit_hits;
        }
        self.strips = Some(strips);
        self.summary = Some(summary);
    }
}

/// A π³-world point (π³ units) in the export frame (metres at the frame's α).
pub fn pi3_to_export(frame: &ExportFrame, p: &Vector3<f64>) -> Vector3<f64> {
    frame.point(&Point3::from(*p)).coords
}

/// A metric point in π³ axes (the solver's world: `world_vertices`) in the export frame.
pub fn metric_to_export(frame: &ExportFrame, p: &Vector3<f64>) -> Vector3<f64> {
    frame.metric_point(&Point3::from(*p)).coords
}
