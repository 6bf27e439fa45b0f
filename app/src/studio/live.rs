//! What the UI knows of the open clip's solution: the latest snapshot of every stage as the
//! worker streams it, the loss histories, and the per-frame quality strips once a run ends.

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
    /// Human: how far the penetration bound after consistency moved the body (m); the
    /// frames it could not clear are `bound_unmet`.
    pub human_bound_move: Vec<f64>,
    /// Human: per frame, why the penetration bound could not be met there (empty where it
    /// was).
    pub bound_unmet: Vec<String>,
    /// Feet the reconstruction says are in contact but are more than 2 cm above the
    /// terrain (m: the larger gap of the two feet, 0 when none floats).
    pub floating_feet: Vec<f64>,
    /// Robot: deepest collision-sphere penetration (m).
    pub robot_penetration: Vec<f64>,
    /// Robot: stance-foot slide (m).
    pub robot_skate: Vec<f64>,
    /// Robot: joints at (within 1 mrad of) or past a limit.
    pub joint_limit_hits: Vec<f64>,
    /// Robot: the hard constraints holding it, in words ("right_ankle_roll limit",
    /// "left_knee velocity", "left foot anchored"; `quality.robot.per_frame_binding`).
    pub binding: Vec<Vec<String>>,
    /// Robot: how many joints are at a position or velocity limit (the "binds" strip).
    pub binding_limits: Vec<f64>,
    /// Robot: the larger horizontal distance of its ankle links from the person's ankles
    /// (m).
    pub robot_feet: Vec<f64>,
}

/// A finished run's strips and summary.
#[derive(Clone, Debug, Default)]
pub struct Quality {
    pub strips: Strips,
    pub summary: Summary,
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
    /// Background points as the scene stage back-projects them (π³ world, thinned): drawn
    /// until the scene and its export frame exist.
    pub preview: Vec<Arc<Vec<[f32; 3]>>>,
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
    pub fn apply(&mut self, u: Update) {
        self.version += 1;
        match u {
            Update::Stage { stage, fraction } => {
                self.stage = Some(stage);
                self.fraction = fraction;
                if stage < StageId::Done {
                    self.done_ms = None;
                }
            }
            Update::ScenePreview(p) => self.preview.push(p),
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
            }
            Update::Failed(e) => self.error = Some(e),
        }
    }

    /// Clears the histories of the stages a restart from `from` reruns.
    pub fn restart(&mut self, from: StageId) {
        if from <= StageId::Scene {
            self.preview.clear();
        }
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

    /// The strips and summary of the run that is finishing (they come just before its
    /// `Done`).
    pub fn apply_quality(&mut self, q: &Quality) {
        self.strips = Some(q.strips.clone());
        self.summary = Some(q.summary);
        self.version += 1;
    }

    /// Shows a finished run at once (a cached result: undo, redo), as if it had streamed.
    pub fn show_finished(&mut self, result: Arc<RunResult>, quality: &Quality) {
        self.scene = Some(result.scene.clone());
        self.state = Some(Arc::new(result.state.clone()));
        self.frame = Some(Arc::new(result.frame.clone()));
        self.contacts = Some(result.contacts.clone());
        self.robot_problem = Some(result.retarget.problem.clone());
        self.robot = result
            .retarget
            .frames
            .iter()
            .map(|f| Some(f.config.clone()))
            .collect();
        self.alignment = result.alignment.clone();
        self.consistency = result.consistency.clone();
        self.retarget = result.retarget.snapshots.clone();
        self.stage = Some(StageId::Done);
        self.fraction = 1.0;
        self.done_ms = Some(0.0);
        self.error = None;
        self.result = Some(result);
        self.apply_quality(quality);
    }

    /// The robot configurations when every frame is solved.
    pub fn robot_configs(&self) -> Option<Vec<RobotConfig>> {
        self.robot.iter().cloned().collect()
    }
}

/// The quality strips and summary of a finished run (what the timeline and the library
/// show): the same figures report.json carries, with their per-frame parts. Computed on
/// the solver's thread (about 150 ms on a 300-frame clip: too long for a UI frame).
pub fn quality_of(result: &RunResult) -> Quality {
    let clip = &*result.clip;
    let (scene, state, frame) = (&result.scene, &result.state, &result.frame);
    let t_n = clip.meta.frames;
    let joints = export_joints(clip, state, frame);
    let vertices = |t: usize| export_vertices(clip, t, state, frame);
    let sdf = ExportSdf {
        tsdf: &scene.stage.tsdf_mesh,
        frame: frame.clone(),
    };
    let contacts = &*result.contacts;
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
            let Some(c) = contacts.state.get(t) else {
                return 0.0;
            };
            let standing: Vec<usize> = (0..2).filter(|&k| c[k] && !feet[k].is_empty()).collect();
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
    let mut bound_unmet = vec![String::new(); t_n];
    for u in &result.bound.unmet {
        if let Some(slot) = bound_unmet.get_mut(u.frame) {
            *slot = u.reason.clone();
        }
    }
    let mut strips = Strips {
        human_penetration: q.penetration.per_frame_max_m,
        human_skate: q.skate.per_frame_m,
        human_bound_move: result.bound.per_frame_correction_m.clone(),
        bound_unmet,
        floating_feet: floating,
        ..Default::default()
    };
    let mut summary = Summary {
        human_penetration_max_m: q.figures.penetration_max_m,
        human_skate_m: q.figures.foot_skate_m,
        ..Default::default()
    };
    let p = &result.retarget.problem;
    let configs: Vec<RobotConfig> = result
        .retarget
        .frames
        .iter()
        .map(|f| f.config.clone())
        .collect();
    let nj = clip.meta.joint_names.len().max(1);
    let human: Vec<Vec<Vector3<f64>>> = joints
        .chunks(nj)
        .map(|c| c.iter().map(|p| p.coords).collect())
        .collect();
    let rq = robot_quality_tracked(p, &configs, &human);
    strips.robot_feet = rq
        .tracking
        .map(|t| t.per_frame_feet_horizontal_m)
        .unwrap_or_default();
    strips.robot_penetration = rq.per_frame_penetration_m.clone();
    strips.robot_skate = rq.per_frame_foot_skate_m.clone();
    // Joints at a position limit, and joints at a position or velocity limit (a joint at
    // both counts once), from the report's per-frame binding constraints.
    let joints_held = |b: &[String], kinds: &[&str]| {
        let mut held: Vec<&str> = b
            .iter()
            .filter_map(|w| w.split_once(':'))
            .filter(|(k, _)| kinds.contains(k))
            .map(|(_, j)| j)
            .collect();
        held.sort_unstable();
        held.dedup();
        held.len() as f64
    };
    strips.joint_limit_hits = rq
        .per_frame_binding
        .iter()
        .map(|b| joints_held(b, &["limit"]))
        .collect();
    strips.binding_limits = rq
        .per_frame_binding
        .iter()
        .map(|b| joints_held(b, &["limit", "velocity"]))
        .collect();
    strips.binding = rq
        .per_frame_binding
        .iter()
        .map(|b| b.iter().map(|w| binding_words(w)).collect())
        .collect();
    summary.robot_penetration_max_m = rq.common.penetration_max_m;
    summary.joint_limit_hits = rq.joint_limit_hits;
    Quality { strips, summary }
}

/// One entry of `per_frame_binding` as the studio says it: "limit:left_knee_joint" →
/// "left_knee limit", "anchor:left_foot" → "left foot anchored".
pub fn binding_words(entry: &str) -> String {
    let (kind, what) = entry.split_once(':').unwrap_or(("", entry));
    let what = what.strip_suffix("_joint").unwrap_or(what);
    match kind {
        "anchor" => format!("{} anchored", what.replace('_', " ")),
        "" => what.to_string(),
        k => format!("{what} {k}"),
    }
}

/// Finished runs by their inputs: the clip, settings, edits and robot a result is a
/// function of (no warm starts), so a cached one is the result a fresh run would give.
/// Bounded by entries and by distinct scene stages (the large part of a result).
#[derive(Default)]
pub struct ResultCache {
    entries: std::collections::VecDeque<(usize, Arc<RunResult>, Arc<Quality>)>,
}

impl ResultCache {
    /// Results kept at most.
    pub const ENTRIES: usize = 12;
    /// Distinct scene stages kept at most (each holds the clip's point cloud and TSDFs).
    pub const SCENES: usize = 3;

    pub fn insert(&mut self, clip: usize, result: Arc<RunResult>, quality: Arc<Quality>) {
        self.entries.retain(|(c, r, _)| {
            !(*c == clip
                && r.settings == result.settings
                && r.edits == result.edits
                && *r.robot == *result.robot)
        });
        self.entries.push_back((clip, result, quality));
        while self.entries.len() > Self::ENTRIES || self.scenes() > Self::SCENES {
            self.entries.pop_front();
        }
    }

    fn scenes(&self) -> usize {
        let mut seen: Vec<*const meshmimic_core::scene::stage::SceneStage> = Vec::new();
        for (_, r, _) in &self.entries {
            let p = Arc::as_ptr(&r.scene.stage);
            if !seen.contains(&p) {
                seen.push(p);
            }
        }
        seen.len()
    }

    /// The result of these inputs, if one was kept.
    pub fn get(
        &self,
        clip: usize,
        settings: &meshmimic_core::run::RunSettings,
        edits: &meshmimic_core::run::ReconEdits,
        robot: &meshmimic_core::run::RobotSpec,
    ) -> Option<(Arc<RunResult>, Arc<Quality>)> {
        self.entries
            .iter()
            .rev()
            .find(|(c, r, _)| {
                *c == clip && r.settings == *settings && r.edits == *edits && *r.robot == *robot
            })
            .map(|(_, r, q)| (r.clone(), q.clone()))
    }

    pub fn clear(&mut self) {
        self.entries.clear();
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

#[cfg(test)]
mod tests {
    use super::binding_words;

    #[test]
    fn binding_entries_read_as_words() {
        assert_eq!(binding_words("limit:left_knee_joint"), "left_knee limit");
        assert_eq!(
            binding_words("velocity:waist_yaw_joint"),
            "waist_yaw velocity"
        );
        assert_eq!(binding_words("anchor:right_foot"), "right foot anchored");
    }
}
