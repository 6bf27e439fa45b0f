//! The studio's live pipeline: the same stage code `meshmimic run` uses, cut into bounded
//! steps (one solver iteration, one retarget iteration) so a worker thread (native) or a
//! frame budget (web) can drive it and stream what it finds. Each stage's result is cached
//! with the inputs it came from, so an edit restarts only the stages downstream of it.

use meshmimic_core::bundle::Clip;
use meshmimic_core::recon::contacts::{Candidate, ContactPairs, frame_candidates};
use meshmimic_core::recon::pipeline::{
    ReconEdits, RunSettings, contacts_for_state, export_joints, optimised_frame, problem_tsdf,
};
use meshmimic_core::recon::solver::{Problem, Snapshot, Solver, Stage, State};
use meshmimic_core::retarget::solver::{HumanMotion, RetargetProblem, Retargeter};
use meshmimic_core::retarget::terrain::pieces_mesh;
use meshmimic_core::retarget::{
    ProfileError, RetargetProfile, RetargetSnapshot, RobotConfig, TerrainSdf,
};
use meshmimic_core::robot::RobotModel;
use meshmimic_core::scene::export::{ConvexPiece, convex_pieces};
use meshmimic_core::scene::fit::ExportFrame;
use meshmimic_core::scene::primitives::PrimitiveSet;
use meshmimic_core::scene::stage::{
    SceneStage, SceneStageSteps, StepSize, StepWork, apply_terrain_edits,
};
use nalgebra::Vector3;
use rayon::prelude::*;
use std::sync::Arc;

/// The stages in pipeline order; an edit restarts from the first one it affects.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum StageId {
    Scene,
    /// The user's terrain edits over the fitted scene (and the primitive TSDF).
    Terrain,
    Alignment,
    Contacts,
    Consistency,
    Retarget,
    Done,
}

impl StageId {
    pub fn label(self) -> &'static str {
        match self {
            StageId::Scene => "scene",
            StageId::Terrain => "terrain",
            StageId::Alignment => "alignment",
            StageId::Contacts => "contacts",
            StageId::Consistency => "consistency",
            StageId::Retarget => "retarget",
            StageId::Done => "done",
        }
    }
}

/// The first stage whose inputs differ between two (settings, edits) pairs, or `None`
/// when nothing the pipeline reads changed (notes, status).
pub fn first_affected(
    a: (&RunSettings, &ReconEdits),
    b: (&RunSettings, &ReconEdits),
) -> Option<StageId> {
    let (sa, ea) = a;
    let (sb, eb) = b;
    if sa.scene != sb.scene || ea.trim != eb.trim {
        Some(StageId::Scene)
    } else if ea.terrain != eb.terrain {
        Some(StageId::Terrain)
    } else if sa.tsdf_source != sb.tsdf_source || sa.recon != sb.recon {
        Some(StageId::Alignment)
    } else if sa.contacts != sb.contacts || ea.band != eb.band || ea.parts != eb.parts {
        Some(StageId::Contacts)
    } else if sa.retarget != sb.retarget {
        Some(StageId::Retarget)
    } else {
        None
    }
}

/// What the pipeline reports as it goes.
#[derive(Clone)]
pub enum Update {
    Stage {
        stage: StageId,
        fraction: f64,
    },
    Scene(Arc<SceneView>),
    Recon {
        stage: Stage,
        snapshot: Snapshot,
        state: Arc<State>,
        frame: Arc<ExportFrame>,
    },
    Contacts(Arc<ContactPairs>),
    RobotSetup(Arc<RetargetProblem>),
    Robot {
        frame: usize,
        config: RobotConfig,
        snapshot: RetargetSnapshot,
    },
    Done {
        ms: f64,
    },
    Failed(String),
}

/// The scene stage's result with the user's terrain edits applied.
pub struct SceneView {
    pub stage: SceneStage,
    /// The fitted primitives before the edits (π³ world): the UI draws the current edits
    /// over them at once, before the worker has re-run anything.
    pub raw_primitives: PrimitiveSet,
}

/// The steppable pipeline of one clip.
pub struct LivePipeline {
    clip: Arc<Clip>,
    settings: RunSettings,
    edits: ReconEdits,
    robot: RobotModel,
    next: StageId,
    /// The scene stage under way.
    scene_steps: Option<SceneStageSteps>,
    /// The fitted scene before the terrain edits.
    raw_scene: Option<SceneStage>,
    scene: Option<Arc<SceneView>>,
    problem: Option<Arc<Problem>>,
    solver: Option<Solver>,
    aligned: Option<State>,
    /// The last consistency result: the warm start after a contact edit.
    consistent: Option<State>,
    /// The contact candidates of the first frames, while they are being found.
    partial_candidates: Vec<Vec<Candidate>>,
    candidates: Option<Arc<Vec<Vec<Candidate>>>>,
    /// Frames per step of the per-frame work (back-projection, contact candidates).
    chunk: Chunk,
    /// Bricks per step of the primitives' TSDF.
    bricks: Chunk,
    contacts: Option<Arc<ContactPairs>>,
    retargeter: Option<Retargeter>,
    started: web_time::Instant,
}

impl LivePipeline {
    pub fn new(clip: Arc<Clip>, settings: RunSettings, edits: ReconEdits) -> Self {
        Self {
            clip,
            settings,
            edits,
            robot: RobotModel::g1(),
            next: StageId::Scene,
            scene_steps: None,
            raw_scene: None,
            scene: None,
            problem: None,
            solver: None,
            aligned: None,
            consistent: None,
            partial_candidates: Vec::new(),
            candidates: None,
            chunk: Chunk::default(),
            bricks: Chunk::default(),
            contacts: None,
            retargeter: None,
            started: web_time::Instant::now(),
        }
    }

    pub fn clip(&self) -> &Arc<Clip> {
        &self.clip
    }

    pub fn stage(&self) -> StageId {
        self.next
    }

    pub fn is_done(&self) -> bool {
        self.next == StageId::Done
    }

    /// New settings and edits: keeps what is upstream of the first affected stage and
    /// restarts from there (warm: the solvers start from their last state).
    pub fn update(&mut self, settings: RunSettings, edits: ReconEdits) {
        let from = first_affected((&self.settings, &self.edits), (&settings, &edits));
        self.settings = settings;
        self.edits = edits;
        if let Some(from) = from {
            self.restart_from(from);
        }
    }

    /// Forgets the stages from `from` on.
    pub fn restart_from(&mut self, from: StageId) {
        self.started = web_time::Instant::now();
        if from <= StageId::Scene {
            // The frames may have changed: no warm start survives.
            self.scene_steps = None;
            self.raw_scene = None;
            self.aligned = None;
            self.consistent = None;
        }
        if from <= StageId::Terrain {
            self.scene = None;
            self.aligned = None;
            self.consistent = None;
        }
        if from <= StageId::Alignment {
            // `aligned` stays as the warm start of the new alignment.
            self.problem = None;
            self.solver = None;
        }
        if from <= StageId::Contacts {
            self.partial_candidates.clear();
            self.candidates = None;
            self.contacts = None;
            if let Some(s) = self.solver.take() {
                self.consistent = Some(s.state);
            }
        }
        self.retargeter = None;
        self.next = self.next.min(from);
    }

    /// One bounded piece of work; returns what it produced.
    pub fn step(&mut self) -> Vec<Update> {
        let mut out = Vec::new();
        match self.next {
            StageId::Scene => {
                let steps = self.scene_steps.get_or_insert_with(SceneStageSteps::new);
                let work = steps.next_work(&self.clip);
                let size = StepSize {
                    frames: self.chunk.size(),
                    bricks: self.bricks.size(),
                };
                let t0 = web_time::Instant::now();
                let done = steps.step(&self.clip, &self.settings.scene, size);
                match work {
                    StepWork::Frames => self.chunk.took(size.frames, t0.elapsed()),
                    StepWork::Bricks => self.bricks.took(size.bricks, t0.elapsed()),
                    StepWork::Whole => {}
                }
                match done {
                    Some(stage) => {
                        self.scene_steps = None;
                        self.raw_scene = Some(stage);
                        self.next = StageId::Terrain;
                    }
                    None => out.push(Update::Stage {
                        stage: StageId::Scene,
                        fraction: steps.fraction(&self.clip),
                    }),
                }
            }
            StageId::Terrain => {
                let Some(raw) = &self.raw_scene else {
                    self.next = StageId::Scene;
                    return out;
                };
                let mut stage = raw.clone();
                let raw_primitives = raw.fit.primitives.clone();
                if let Err(e) = apply_terrain_edits(
                    &self.clip,
                    &self.settings.scene,
                    &mut stage,
                    &self.edits.terrain,
                ) {
                    out.push(Update::Failed(e.to_string()));
                    return out;
                }
                let view = Arc::new(SceneView {
                    stage,
                    raw_primitives,
                });
                self.scene = Some(view.clone());
                out.push(Update::Scene(view));
                self.next = StageId::Alignment;
            }
            StageId::Alignment => {
                let Some(scene) = &self.scene else {
                    self.next = StageId::Scene;
                    return out;
                };
                if self.solver.is_none() || self.problem.is_none() {
                    let problem = Arc::new(Problem::new(
                        &self.clip,
                        problem_tsdf(&scene.stage, &self.settings),
                        &self.settings.recon,
                    ));
                    let init = self
                        .aligned
                        .take()
                        .filter(|s| s.delta.len() == problem.frames())
                        .unwrap_or_else(|| problem.initial_state());
                    self.solver = Some(Solver::new(
                        problem.clone(),
                        self.settings.recon.clone(),
                        Stage::Alignment,
                        init,
                    ));
                    self.problem = Some(problem);
                }
                if self.step_solver(Stage::Alignment, &mut out) {
                    self.aligned = self.solver.take().map(|s| s.state);
                    self.next = StageId::Contacts;
                }
            }
            StageId::Contacts => {
                let Some(aligned) = self.aligned.clone() else {
                    self.next = StageId::Alignment;
                    return out;
                };
                // The candidates a chunk of frames a step, then the pairs in one step.
                let n = self.clip.meta.frames;
                if self.candidates.is_none() {
                    let start = self.partial_candidates.len();
                    if start < n {
                        let frames = self.chunk.size();
                        let end = start.saturating_add(frames).min(n);
                        let t0 = web_time::Instant::now();
                        let more: Vec<Vec<Candidate>> = (start..end)
                            .into_par_iter()
                            .map(|t| {
                                frame_candidates(
                                    &self.clip,
                                    t,
                                    &self.settings.contacts,
                                    &self.edits.band,
                                )
                            })
                            .collect();
                        self.partial_candidates.extend(more);
                        self.chunk.took(end - start, t0.elapsed());
                        out.push(Update::Stage {
                            stage: StageId::Contacts,
                            fraction: self.partial_candidates.len() as f64 / n.max(1) as f64,
                        });
                        return out;
                    }
                    self.candidates = Some(Arc::new(std::mem::take(&mut self.partial_candidates)));
                }
                let Some(candidates) = self.candidates.clone() else {
                    return out;
                };
                let (pairs, solver_pairs) = contacts_for_state(
                    &self.clip,
                    &candidates,
                    &aligned,
                    &self.settings.contacts,
                    &self.edits.parts,
                );
                // The alignment's problem takes the contacts (no solver holds it now);
                // only a problem still shared is rebuilt.
                let mut problem = match self.problem.take().map(Arc::try_unwrap) {
                    Some(Ok(p)) => p,
                    _ => {
                        let Some(scene) = &self.scene else {
                            self.next = StageId::Scene;
                            return out;
                        };
                        Problem::new(
                            &self.clip,
                            problem_tsdf(&scene.stage, &self.settings),
                            &self.settings.recon,
                        )
                    }
                };
                problem.set_contacts(solver_pairs);
                let problem = Arc::new(problem);
                let init = self
                    .consistent
                    .take()
                    .filter(|s| s.delta.len() == aligned.delta.len())
                    .unwrap_or(aligned);
                self.solver = Some(Solver::new(
                    problem.clone(),
                    self.settings.recon.clone(),
                    Stage::Consistency,
                    init,
                ));
                self.problem = Some(problem);
                let pairs = Arc::new(pairs);
                self.contacts = Some(pairs.clone());
                out.push(Update::Contacts(pairs));
                self.next = StageId::Consistency;
            }
            StageId::Consistency => {
                if self.solver.is_none() {
                    self.next = StageId::Contacts;
                    return out;
                }
                if self.step_solver(Stage::Consistency, &mut out) {
                    self.next = StageId::Retarget;
                }
            }
            StageId::Retarget => {
                if self.retargeter.is_none() {
                    match self.retarget_problem() {
                        Ok(Some(p)) => {
                            out.push(Update::RobotSetup(p.clone()));
                            self.retargeter = Some(Retargeter::new(p));
                        }
                        Ok(None) => {
                            self.next = StageId::Consistency;
                            return out;
                        }
                        // Said, not swallowed: the stage cannot start until the clip or
                        // the profile changes, and the run used to cycle silently here.
                        Err(e) => {
                            out.push(Update::Failed(format!("retarget: {e}")));
                            return out;
                        }
                    }
                }
                if let Some(r) = &mut self.retargeter {
                    // A few iterations per step: one retarget iteration is ~2 ms.
                    for _ in 0..8 {
                        let frame = r.frame();
                        let snap = r.step();
                        if snap.frame_done {
                            let config = r
                                .frames
                                .last()
                                .map_or_else(|| r.current().clone(), |f| f.config.clone());
                            out.push(Update::Robot {
                                frame,
                                config,
                                snapshot: snap,
                            });
                        }
                        if r.is_finished() {
                            break;
                        }
                    }
                    let n = r.problem.frames().max(1);
                    out.push(Update::Stage {
                        stage: StageId::Retarget,
                        fraction: r.frame() as f64 / n as f64,
                    });
                    if r.is_finished() {
                        self.next = StageId::Done;
                        out.push(Update::Done {
                            ms: self.started.elapsed().as_secs_f64() * 1e3,
                        });
                    }
                }
            }
            StageId::Done => {}
        }
        out
    }

    /// One iteration of the alignment or consistency solver, reported; `true` when the
    /// stage is finished (converged or at its iteration limit).
    fn step_solver(&mut self, stage: Stage, out: &mut Vec<Update>) -> bool {
        let Some(s) = &mut self.solver else {
            return false;
        };
        let snap = s.step();
        let max = self.settings.recon.max_iterations.max(1.0) as usize;
        let done = snap.converged || s.iteration() >= max;
        let fraction = (s.iteration() as f64 / max as f64).min(1.0);
        out.push(self.recon_update(stage, snap));
        out.push(Update::Stage {
            stage: match stage {
                Stage::Alignment => StageId::Alignment,
                Stage::Consistency => StageId::Consistency,
            },
            fraction,
        });
        done
    }

    fn recon_update(&self, stage: Stage, snapshot: Snapshot) -> Update {
        let state = self
            .solver
            .as_ref()
            .map(|s| s.state.clone())
            .unwrap_or_else(|| State {
                delta: Vec::new(),
                alpha: 1.0,
            });
        let frame = self
            .scene
            .as_ref()
            .map(|sc| optimised_frame(&self.clip, &sc.stage, &state))
            .unwrap_or_else(|| {
                ExportFrame::new(
                    Vector3::z(),
                    0.0,
                    Vector3::x(),
                    nalgebra::Point3::origin(),
                    1.0,
                )
            });
        Update::Recon {
            stage,
            snapshot,
            state: Arc::new(state),
            frame: Arc::new(frame),
        }
    }

    /// The retarget problem over the current consistency result (as `meshmimic run`
    /// builds it); `Ok(None)` while an earlier stage has no result, an error when the robot's
    /// profile does not fit the clip's joints.
    fn retarget_problem(&self) -> Result<Option<Arc<RetargetProblem>>, ProfileError> {
        let (Some(scene), Some(solver), Some(contacts)) = (
            self.scene.as_ref(),
            self.solver.as_ref(),
            self.contacts.as_ref(),
        ) else {
            return Ok(None);
        };
        let state = &solver.state;
        let frame = optimised_frame(&self.clip, &scene.stage, state);
        let joints = export_joints(&self.clip, state, &frame);
        let nj = self.clip.meta.joint_names.len().max(1);
        let human_joints: Vec<Vec<Vector3<f64>>> = joints
            .chunks(nj)
            .map(|c| c.iter().map(|p| p.coords).collect())
            .collect();
        let set = frame.primitives(&scene.stage.fit.primitives);
        let pieces: Vec<ConvexPiece> = convex_pieces(&set, 0.0);
        let profile = RetargetProfile::g1(&self.robot, &self.clip.meta.joint_names)?;
        let human = HumanMotion {
            fps: self.clip.meta.fps,
            joints: &human_joints,
            contacts: &contacts.state,
        };
        Ok(Some(Arc::new(RetargetProblem::new(
            self.robot.clone(),
            profile,
            self.settings.retarget.clone(),
            TerrainSdf::new(&pieces),
            &pieces_mesh(&pieces),
            &human,
        ))))
    }
}

/// How many parts (frames, TSDF bricks) one step of work in parts takes: natively all of
/// them (a worker thread runs the steps, in parallel over the parts); in the browser as
/// many as fit the frame budget, learnt from the last step's time.
#[derive(Clone, Copy, Debug)]
struct Chunk {
    parts: usize,
}

impl Default for Chunk {
    fn default() -> Self {
        Self {
            parts: if cfg!(target_arch = "wasm32") {
                1
            } else {
                usize::MAX
            },
        }
    }
}

impl Chunk {
    /// What a step should aim at in the browser: the worker's frame budget
    /// (`WEB_STEP_BUDGET_MS`).
    const TARGET_MS: f64 = 6.0;

    fn size(self) -> usize {
        self.parts
    }

    /// `parts` parts took `took`: the next step takes as many as fit [`Self::TARGET_MS`]
    /// at that rate (between half and twice this one's).
    fn took(&mut self, parts: usize, took: std::time::Duration) {
        if self.parts == usize::MAX {
            return;
        }
        let ms = took.as_secs_f64() * 1e3;
        let fit = if ms > 0.0 {
            (parts as f64 * Self::TARGET_MS / ms).floor() as usize
        } else {
            parts * 2
        };
        self.parts = fit.clamp((parts / 2).max(1), (parts * 2).max(1));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use meshmimic_core::synth::{SceneKind, SynthOptions, generate};

    /// A clip whose joints the robot's profile cannot match stops at the retarget stage with
    /// the profile's own message (which joint is missing) instead of cycling silently.
    #[test]
    fn a_profile_that_does_not_fit_the_clip_is_reported() {
        let mut clip = generate(
            SceneKind::Walk1,
            &SynthOptions {
                frames: false,
                ..SynthOptions::small(0)
            },
        )
        .clip;
        let i = clip
            .meta
            .joint_names
            .iter()
            .position(|n| n == "left_ankle")
            .unwrap();
        clip.meta.joint_names[i] = "l_ankle".to_string();
        let mut p = LivePipeline::new(
            Arc::new(clip),
            RunSettings::default(),
            ReconEdits::default(),
        );
        let mut failed = None;
        for _ in 0..10_000 {
            if p.is_done() {
                break;
            }
            if let Some(why) = p.step().into_iter().find_map(|u| match u {
                Update::Failed(why) => Some(why),
                _ => None,
            }) {
                failed = Some(why);
                break;
            }
        }
        let why = failed.expect("the run should fail at the retarget stage");
        assert!(why.starts_with("retarget: "), "{why}");
        assert!(why.contains("left_ankle"), "{why}");
    }
}
