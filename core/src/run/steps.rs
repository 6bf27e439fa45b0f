//! [`Run`]: the stages of one clip in bounded steps, each stage's result cached with the
//! inputs it came from.

use super::{
    ReconEdits, RobotSpec, RunError, RunSettings, StageId, band_frames_changed, first_affected,
};
use crate::bundle::Clip;
use crate::recon::bound::{BoundReport, enforce_penetration_bound};
use crate::recon::contacts::{Candidate, ContactPairs, frame_candidates};
use crate::recon::result::{contacts_for_state, export_joints, optimised_frame, problem_tsdf};
use crate::recon::settings::ReconSettings;
use crate::recon::solver::{ContactPair, Problem, ProblemSteps, Snapshot, Solver, Stage, State};
use crate::retarget::terrain::pieces_mesh;
use crate::retarget::{
    HumanMotion, Retarget, RetargetProblem, RetargetSnapshot, Retargeter, RobotConfig, TerrainSdf,
};
use crate::scene::export::convex_pieces;
use crate::scene::fit::ExportFrame;
use crate::scene::primitives::PrimitiveSet;
use crate::scene::stage::{SceneStage, SceneStageSteps, StepSize, StepWork, apply_terrain_edits};
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use web_time::Instant;

/// Per-stage compute times of the result, ms (the steps' own times: a stage kept from
/// before an edit keeps its time).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunTimings {
    /// Scene stage and terrain edits.
    pub scene_ms: f64,
    /// Building the alignment / consistency problem.
    pub problem_ms: f64,
    pub alignment_ms: f64,
    pub contacts_ms: f64,
    pub consistency_ms: f64,
    pub consistency_iterations: usize,
    pub consistency_step_ms_median: f64,
}

/// What a run reports as it goes.
#[derive(Clone)]
pub enum Update {
    /// The stage under way and how far it is (0 to 1).
    Stage {
        stage: StageId,
        fraction: f64,
    },
    /// Background points back-projected by the last scene step (π³ world, thinned), when
    /// the run was made [`Run::with_previews`]: a viewer draws them before the scene exists.
    ScenePreview(Arc<Vec<[f32; 3]>>),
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
    /// The run is finished: `ms` since it (re)started, and everything the export writes.
    Done {
        ms: f64,
        result: Arc<RunResult>,
    },
    Failed(String),
}

/// The scene stage's result with the user's terrain edits applied.
pub struct SceneView {
    pub stage: Arc<SceneStage>,
    /// The fitted primitives before the edits (π³ world): the UI draws the current edits
    /// over them at once, before the run has re-done anything.
    pub raw_primitives: PrimitiveSet,
}

/// A finished run: what the export folder is written from.
pub struct RunResult {
    /// The (trimmed) clip the run is of.
    pub clip: Arc<Clip>,
    pub settings: RunSettings,
    pub edits: ReconEdits,
    pub robot: Arc<RobotSpec>,
    pub scene: Arc<SceneView>,
    /// The consistency result (the penetration bound met where it can be), and the export
    /// frame at its α.
    pub state: State,
    pub frame: ExportFrame,
    /// What the penetration bound did after consistency.
    pub bound: Arc<BoundReport>,
    pub contacts: Arc<ContactPairs>,
    pub alignment: Vec<Snapshot>,
    pub consistency: Vec<Snapshot>,
    pub retarget: Retarget,
    pub timings: RunTimings,
}

/// Each stage's share of a whole run's progress (in [`StageId`] order), from timings of
/// realistic clips.
const STAGE_SHARE: [(StageId, f64); 6] = [
    (StageId::Scene, 0.30),
    (StageId::Terrain, 0.01),
    (StageId::Alignment, 0.09),
    (StageId::Contacts, 0.05),
    (StageId::Consistency, 0.15),
    (StageId::Retarget, 0.40),
];

/// The whole run's progress (0 to 1) when `stage` is `fraction` done.
pub fn overall_fraction(stage: StageId, fraction: f64) -> f64 {
    let before: f64 = STAGE_SHARE
        .iter()
        .filter(|(s, _)| *s < stage)
        .map(|(_, w)| w)
        .sum();
    let own = STAGE_SHARE
        .iter()
        .find(|(s, _)| *s == stage)
        .map_or(0.0, |(_, w)| *w);
    (before + own * fraction.clamp(0.0, 1.0)).min(1.0)
}

/// Per frame, the contact pairs as the consistency solver takes them.
type SolverPairs = Vec<Vec<ContactPair>>;

/// The steppable run of one clip.
pub struct Run {
    clip: Arc<Clip>,
    settings: RunSettings,
    edits: ReconEdits,
    robot: Arc<RobotSpec>,
    next: StageId,
    failed: Option<RunError>,
    /// The scene stage under way.
    scene_steps: Option<SceneStageSteps>,
    /// The fitted scene before the terrain edits.
    raw_scene: Option<Arc<SceneStage>>,
    scene: Option<Arc<SceneView>>,
    /// The alignment's problem, and the settings it was built with; the consistency takes
    /// it over (with the contacts) when those settings are still current.
    problem: Option<(Arc<Problem>, ReconSettings)>,
    /// The last problem made by [`Problem::new`] and its settings (without contacts): the
    /// per-frame data the next problem of the same inputs shares.
    problem_base: Option<(Arc<Problem>, ReconSettings)>,
    /// Time the current step spent building a problem (counted as `problem_ms`, not as
    /// the stage's).
    problem_step_ms: f64,
    /// The alignment's problem being built a chunk of frames a step, with the settings
    /// it is built with.
    building: Option<(ProblemSteps, ReconSettings)>,
    /// How many frames of the problem a step builds.
    problem_chunk: Chunk,
    solver: Option<Solver>,
    aligned: Option<State>,
    alignment: Vec<Snapshot>,
    consistency: Vec<Snapshot>,
    consistency_step_ms: Vec<f64>,
    /// Every frame's contact candidates; `todo` the frames still to (re)find.
    candidates: Vec<Vec<Candidate>>,
    todo: Vec<usize>,
    contacts: Option<(Arc<ContactPairs>, Arc<SolverPairs>)>,
    /// The consistency result (the penetration bound met), its export frame and what the
    /// bound did.
    consistent: Option<(State, ExportFrame, Arc<BoundReport>)>,
    retargeter: Option<Retargeter>,
    retarget_snapshots: Vec<RetargetSnapshot>,
    retarget_setup_ms: f64,
    retarget_ms: f64,
    result: Option<Arc<RunResult>>,
    timings: RunTimings,
    /// Frames per step of the per-frame work (back-projection, contact candidates).
    chunk: Chunk,
    /// Bricks per step of the primitives' TSDF.
    bricks: Chunk,
    /// Whether the scene steps stream [`Update::ScenePreview`]s.
    previews: bool,
    started: Instant,
}

impl Run {
    /// A run of `clip`, which must already be trimmed as `edits.trim` says
    /// ([`super::trim_clip`]; otherwise the first step fails, saying so).
    pub fn new(
        clip: Arc<Clip>,
        settings: RunSettings,
        edits: ReconEdits,
        robot: Arc<RobotSpec>,
    ) -> Self {
        let n = clip.meta.frames;
        Self {
            clip,
            settings,
            edits,
            robot,
            next: StageId::Scene,
            failed: None,
            scene_steps: None,
            raw_scene: None,
            scene: None,
            problem: None,
            problem_base: None,
            problem_step_ms: 0.0,
            building: None,
            problem_chunk: Chunk::default(),
            solver: None,
            aligned: None,
            alignment: Vec::new(),
            consistency: Vec::new(),
            consistency_step_ms: Vec::new(),
            candidates: vec![Vec::new(); n],
            todo: (0..n).collect(),
            contacts: None,
            consistent: None,
            retargeter: None,
            retarget_snapshots: Vec::new(),
            retarget_setup_ms: 0.0,
            retarget_ms: 0.0,
            result: None,
            timings: RunTimings::default(),
            chunk: Chunk::default(),
            bricks: Chunk::default(),
            previews: false,
            started: Instant::now(),
        }
    }

    /// Steps sized like the browser's (a frame or a few bricks, then as many as fit a
    /// few milliseconds): the same bits as the default steps, in many more pieces.
    pub fn with_small_steps(mut self) -> Self {
        self.chunk = Chunk {
            parts: 1,
            ..Chunk::default()
        };
        self.bricks = Chunk {
            parts: 1,
            ..Chunk::default()
        };
        self.problem_chunk = Chunk {
            parts: 1,
            ..Chunk::default()
        };
        self
    }

    /// A run for a viewer: the back-projection comes a few frames a step (about
    /// [`PREVIEW_STEP_MS`] each), each step's points streamed as an
    /// [`Update::ScenePreview`]. The same bits as a run without.
    pub fn with_previews(mut self) -> Self {
        self.previews = true;
        if self.chunk.parts == usize::MAX {
            self.chunk = Chunk {
                parts: 4,
                target_ms: PREVIEW_STEP_MS,
            };
        }
        self
    }

    pub fn clip(&self) -> &Arc<Clip> {
        &self.clip
    }

    pub fn settings(&self) -> &RunSettings {
        &self.settings
    }

    pub fn edits(&self) -> &ReconEdits {
        &self.edits
    }

    /// The stage the next step works on.
    pub fn stage(&self) -> StageId {
        self.next
    }

    pub fn is_done(&self) -> bool {
        self.next == StageId::Done
    }

    /// Whether the run stopped on an error (until the next [`Run::update`]; the step
    /// that met it said why in an [`Update::Failed`]).
    pub fn has_failed(&self) -> bool {
        self.failed.is_some()
    }

    /// The finished run (`None` until [`Run::is_done`]).
    pub fn result(&self) -> Option<&Arc<RunResult>> {
        self.result.as_ref()
    }

    /// The scene with the terrain edits, once made.
    pub fn scene(&self) -> Option<&Arc<SceneView>> {
        self.scene.as_ref()
    }

    /// The alignment result, once made.
    pub fn aligned(&self) -> Option<&State> {
        self.aligned.as_ref()
    }

    /// New settings and edits: keeps what is upstream of the first affected stage and
    /// restarts from there; returns that stage (`None`: nothing the run reads changed).
    pub fn update(&mut self, settings: RunSettings, edits: ReconEdits) -> Option<StageId> {
        if edits.trim != self.edits.trim {
            self.failed = Some(RunError::TrimChanged {
                from: self.edits.trim,
                to: edits.trim,
            });
            return Some(StageId::Scene);
        }
        let from = first_affected((&self.settings, &self.edits), (&settings, &edits));
        if settings.contacts != self.settings.contacts {
            self.todo = (0..self.clip.meta.frames).collect();
        } else {
            let mut todo = band_frames_changed(&self.edits.band, &edits.band);
            todo.retain(|&t| t < self.clip.meta.frames);
            todo.extend(self.todo.iter().copied());
            todo.sort_unstable();
            todo.dedup();
            self.todo = todo;
        }
        self.settings = settings;
        self.edits = edits;
        if let Some(from) = from {
            self.failed = None;
            self.restart_from(from);
        }
        from
    }

    /// Another robot: the retarget restarts.
    pub fn set_robot(&mut self, robot: Arc<RobotSpec>) {
        if *robot != *self.robot {
            self.robot = robot;
            self.failed = None;
            self.restart_from(StageId::Retarget);
        }
    }

    /// Forgets the stages from `from` on (each restarts as a fresh run would).
    pub fn restart_from(&mut self, from: StageId) {
        self.started = Instant::now();
        if from <= StageId::Scene {
            self.scene_steps = None;
            self.raw_scene = None;
        }
        if from <= StageId::Terrain {
            self.scene = None;
        }
        if from <= StageId::Alignment {
            self.problem = None;
            self.building = None;
            self.aligned = None;
            self.alignment.clear();
        }
        if from <= StageId::Contacts {
            self.contacts = None;
        }
        if from <= StageId::Consistency {
            self.solver = None;
            self.consistent = None;
            self.consistency.clear();
            self.consistency_step_ms.clear();
        }
        self.retargeter = None;
        self.retarget_snapshots.clear();
        self.result = None;
        self.next = self.next.min(from);
    }

    /// Steps to the end: `progress(stage, fraction of the whole run)` as it goes and
    /// `on_update` with every update (a live viewer).
    pub fn finish(
        &mut self,
        progress: &mut dyn FnMut(&str, f64),
        on_update: &mut dyn FnMut(&Update),
    ) -> Result<Arc<RunResult>, RunError> {
        loop {
            if let Some(e) = self.failed.take() {
                return Err(e);
            }
            if let Some(r) = &self.result {
                return Ok(r.clone());
            }
            for u in self.step() {
                if let Update::Stage { stage, fraction } = &u {
                    progress(stage.label(), overall_fraction(*stage, *fraction));
                }
                on_update(&u);
            }
        }
    }

    /// One bounded piece of work; returns what it produced.
    pub fn step(&mut self) -> Vec<Update> {
        let mut out = Vec::new();
        if self.failed.is_some() {
            return out;
        }
        self.problem_step_ms = 0.0;
        let t0 = Instant::now();
        let stage = self.next;
        match stage {
            StageId::Scene => self.step_scene(&mut out),
            StageId::Terrain => self.step_terrain(&mut out),
            StageId::Alignment => self.step_alignment(&mut out),
            StageId::Contacts => self.step_contacts(&mut out),
            StageId::Consistency => self.step_consistency(&mut out),
            StageId::Retarget => self.step_retarget(&mut out),
            StageId::Done => {}
        }
        let ms = t0.elapsed().as_secs_f64() * 1e3 - self.problem_step_ms;
        match stage {
            StageId::Scene | StageId::Terrain => self.timings.scene_ms += ms,
            StageId::Alignment => self.timings.alignment_ms += ms,
            StageId::Contacts => self.timings.contacts_ms += ms,
            StageId::Consistency => {
                self.timings.consistency_ms += ms;
            }
            StageId::Retarget | StageId::Done => {}
        }
        if let Some(e) = &self.failed {
            out.push(Update::Failed(e.to_string()));
        }
        out
    }

    fn step_scene(&mut self, out: &mut Vec<Update>) {
        if self.scene_steps.is_none() {
            let n = self.clip.meta.frames;
            if let Some(trim) = self.edits.trim
                && n != trim[1].saturating_sub(trim[0])
            {
                self.failed = Some(RunError::NotTrimmed { trim, frames: n });
                return;
            }
            self.timings.scene_ms = 0.0;
        }
        let steps = self.scene_steps.get_or_insert_with(SceneStageSteps::new);
        let work = steps.next_work(&self.clip);
        let size = StepSize {
            frames: self.chunk.size(),
            bricks: self.bricks.size(),
        };
        let t0 = Instant::now();
        let from = steps.frames_done();
        let done = steps.step(&self.clip, &self.settings.scene, size);
        if self.previews && work == StepWork::Frames {
            // About 20 000 points over the whole clip.
            let n = self.clip.meta.frames.max(1);
            let per_frame = (self.clip.scene.depth.len() / n / 4).max(1);
            let stride = (per_frame * n / 20_000).max(1);
            let points = steps.preview(from, stride);
            if !points.is_empty() {
                out.push(Update::ScenePreview(Arc::new(points)));
            }
        }
        match work {
            StepWork::Frames => self.chunk.took(size.frames, t0.elapsed()),
            StepWork::Bricks => self.bricks.took(size.bricks, t0.elapsed()),
            StepWork::Whole => {}
        }
        match done {
            Some(stage) => {
                self.scene_steps = None;
                self.raw_scene = Some(Arc::new(stage));
                self.next = StageId::Terrain;
            }
            None => out.push(Update::Stage {
                stage: StageId::Scene,
                fraction: steps.fraction(&self.clip),
            }),
        }
    }

    fn step_terrain(&mut self, out: &mut Vec<Update>) {
        let Some(raw) = self.raw_scene.clone() else {
            self.next = StageId::Scene;
            return;
        };
        let stage = if self.edits.terrain.is_empty() {
            raw.clone()
        } else {
            let mut stage = (*raw).clone();
            if let Err(e) = apply_terrain_edits(
                &self.clip,
                &self.settings.scene,
                &mut stage,
                &self.edits.terrain,
            ) {
                self.failed = Some(e.into());
                return;
            }
            Arc::new(stage)
        };
        let view = Arc::new(SceneView {
            stage,
            raw_primitives: raw.fit.primitives.clone(),
        });
        self.scene = Some(view.clone());
        out.push(Update::Scene(view));
        self.next = StageId::Alignment;
    }

    /// The alignment / consistency problem over the current scene, whole (timed).
    fn build_problem(&mut self, scene: &SceneView) -> Problem {
        loop {
            if let Some(p) = self.step_problem(scene, usize::MAX) {
                return p;
            }
        }
    }

    /// The problem over the current scene, timed as `problem_ms`. Its per-frame data
    /// depends on the clip and a few settings alone ([`Problem::same_inputs`]): taken at
    /// once from the last problem when those are the same (a terrain edit, a consistency
    /// weight), else built `frames` frames a step; `None` until it is.
    fn step_problem(&mut self, scene: &SceneView, frames: usize) -> Option<Problem> {
        let t0 = Instant::now();
        let recon = &self.settings.recon;
        let same = |s: &ReconSettings| Problem::same_inputs(s, recon);
        let base = self.problem_base.as_ref().filter(|(_, s)| same(s));
        if base.is_some() || self.building.as_ref().is_some_and(|(_, s)| !same(s)) {
            self.building = None;
        }
        let fresh = self.building.is_none();
        let problem = match base {
            Some((base, _)) => {
                Some(base.with_tsdf(problem_tsdf(&scene.stage, self.settings.tsdf_source)))
            }
            None => {
                let (steps, _) = self
                    .building
                    .get_or_insert_with(|| (ProblemSteps::new(&self.clip, recon), recon.clone()));
                if steps.step(&self.clip, recon, frames) {
                    self.building.take().map(|(steps, _)| {
                        let tsdf = problem_tsdf(&scene.stage, self.settings.tsdf_source);
                        let p = steps.finish(&self.clip, tsdf);
                        self.problem_base = Some((Arc::new(p.with_tsdf(p.tsdf())), recon.clone()));
                        p
                    })
                } else {
                    None
                }
            }
        };
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        if fresh {
            self.timings.problem_ms = 0.0;
        }
        self.timings.problem_ms += ms;
        self.problem_step_ms += ms;
        problem
    }

    fn step_alignment(&mut self, out: &mut Vec<Update>) {
        let Some(scene) = self.scene.clone() else {
            self.next = StageId::Terrain;
            return;
        };
        if self.solver.is_none() {
            if self.building.is_none() {
                self.timings.alignment_ms = 0.0;
            }
            let (frames, t0) = (self.problem_chunk.size(), Instant::now());
            let problem = self.step_problem(&scene, frames);
            self.problem_chunk.took(frames, t0.elapsed());
            let Some(problem) = problem else {
                // (The alignment's own progress starts when its solver does.)
                out.push(Update::Stage {
                    stage: StageId::Alignment,
                    fraction: 0.0,
                });
                return;
            };
            let problem = Arc::new(problem);
            let init = problem.initial_state();
            self.solver = Some(Solver::new(
                problem.clone(),
                self.settings.recon.clone(),
                Stage::Alignment,
                init,
            ));
            self.problem = Some((problem, self.settings.recon.clone()));
        }
        if self.step_solver(Stage::Alignment, out) {
            self.aligned = self.solver.take().map(|s| s.state);
            self.next = StageId::Contacts;
        }
    }

    fn step_contacts(&mut self, out: &mut Vec<Update>) {
        let Some(aligned) = self.aligned.clone() else {
            self.next = StageId::Alignment;
            return;
        };
        if self.contacts.is_none() && !self.todo.is_empty() {
            // The candidates of a chunk of frames a step (only the frames an edit changed
            // after the first run), then the pairs in one step.
            if self.todo.len() == self.clip.meta.frames {
                self.timings.contacts_ms = 0.0;
            }
            let take = self.chunk.size().min(self.todo.len());
            let frames: Vec<usize> = self.todo.drain(..take).collect();
            let t0 = Instant::now();
            let found: Vec<Vec<Candidate>> = frames
                .par_iter()
                .map(|&t| {
                    frame_candidates(&self.clip, t, &self.settings.contacts, &self.edits.band)
                })
                .collect();
            for (t, c) in frames.iter().zip(found) {
                self.candidates[*t] = c;
            }
            self.chunk.took(take, t0.elapsed());
            if !self.todo.is_empty() {
                let n = self.clip.meta.frames.max(1);
                out.push(Update::Stage {
                    stage: StageId::Contacts,
                    fraction: 1.0 - self.todo.len() as f64 / n as f64,
                });
                return;
            }
        }
        let (pairs, solver_pairs) = contacts_for_state(
            &self.clip,
            &self.candidates,
            &aligned,
            &self.settings.contacts,
            &self.edits.parts,
        );
        let pairs = Arc::new(pairs);
        self.contacts = Some((pairs.clone(), Arc::new(solver_pairs)));
        out.push(Update::Contacts(pairs));
        self.next = StageId::Consistency;
    }

    fn step_consistency(&mut self, out: &mut Vec<Update>) {
        let (Some(scene), Some(aligned), Some((_, solver_pairs))) = (
            self.scene.clone(),
            self.aligned.clone(),
            self.contacts.clone(),
        ) else {
            self.next = StageId::Contacts;
            return;
        };
        if self.solver.is_none() {
            self.timings.consistency_ms = 0.0;
            // The alignment's problem takes the contacts when it was built with the
            // current settings and no solver holds it any more; otherwise a new one.
            let mut problem = match self.problem.take() {
                Some((p, s)) if s == self.settings.recon => match Arc::try_unwrap(p) {
                    Ok(p) => p,
                    Err(_) => self.build_problem(&scene),
                },
                _ => self.build_problem(&scene),
            };
            problem.set_contacts((*solver_pairs).clone());
            self.solver = Some(Solver::new(
                Arc::new(problem),
                self.settings.recon.clone(),
                Stage::Consistency,
                aligned,
            ));
        }
        let t0 = Instant::now();
        let finished = self.step_solver(Stage::Consistency, out);
        self.consistency_step_ms
            .push(t0.elapsed().as_secs_f64() * 1e3);
        if finished && let Some(mut s) = self.solver.take() {
            let t0 = Instant::now();
            let (state, bound) = enforce_penetration_bound(
                s.problem(),
                &self.clip,
                &s.state,
                self.settings.recon.penetration_bound_m,
                self.settings.recon.penetration_bound_move_m,
            );
            let moved = bound.passes > 0;
            if moved {
                s.state = state;
            }
            let frame = optimised_frame(&self.clip, &scene.stage, &s.state);
            if moved {
                // The bound's move, reported as the stage's last iteration.
                let snapshot = Snapshot {
                    iteration: s.iteration() + 1,
                    losses: s.losses(),
                    alpha: s.state.alpha,
                    accepted: true,
                    converged: true,
                    damping: 0.0,
                };
                self.consistency.push(snapshot.clone());
                out.push(Update::Recon {
                    stage: Stage::Consistency,
                    snapshot,
                    state: Arc::new(s.state.clone()),
                    frame: Arc::new(frame.clone()),
                });
            }
            self.timings.consistency_ms += t0.elapsed().as_secs_f64() * 1e3;
            self.timings.consistency_iterations = self.consistency.len();
            self.timings.consistency_step_ms_median =
                crate::stats::median(self.consistency_step_ms.clone()).unwrap_or(0.0);
            self.consistent = Some((s.state, frame, Arc::new(bound)));
            self.next = StageId::Retarget;
        }
    }

    /// One iteration of the alignment or consistency solver, reported; `true` when the
    /// stage is finished ([`Solver::is_finished`]).
    fn step_solver(&mut self, stage: Stage, out: &mut Vec<Update>) -> bool {
        let Some(s) = &mut self.solver else {
            return false;
        };
        let snap = s.step();
        let finished = s.is_finished();
        let max = s.max_iterations();
        let fraction = (s.iteration() as f64 / max as f64).min(1.0);
        let state = Arc::new(s.state.clone());
        let frame = match &self.scene {
            Some(sc) => optimised_frame(&self.clip, &sc.stage, &state),
            None => ExportFrame::new(
                Vector3::z(),
                0.0,
                Vector3::x(),
                nalgebra::Point3::origin(),
                1.0,
            ),
        };
        match stage {
            Stage::Alignment => self.alignment.push(snap.clone()),
            Stage::Consistency => self.consistency.push(snap.clone()),
        }
        out.push(Update::Recon {
            stage,
            snapshot: snap,
            state,
            frame: Arc::new(frame),
        });
        out.push(Update::Stage {
            stage: match stage {
                Stage::Alignment => StageId::Alignment,
                Stage::Consistency => StageId::Consistency,
            },
            fraction,
        });
        finished
    }

    fn step_retarget(&mut self, out: &mut Vec<Update>) {
        if self.retargeter.is_none() {
            let t0 = Instant::now();
            match self.retarget_problem() {
                Ok(Some(p)) => {
                    out.push(Update::RobotSetup(p.clone()));
                    self.retargeter = Some(Retargeter::new(p));
                    self.retarget_setup_ms = t0.elapsed().as_secs_f64() * 1e3;
                    self.retarget_ms = 0.0;
                }
                Ok(None) => {
                    self.next = StageId::Consistency;
                    return;
                }
                Err(e) => {
                    self.failed = Some(e.into());
                    return;
                }
            }
        }
        let t0 = Instant::now();
        let Some(r) = &mut self.retargeter else {
            return;
        };
        // A few iterations per step: one retarget iteration is ~2 ms.
        for _ in 0..8 {
            let frame = r.frame();
            let snap = r.step();
            if snap.frame_done {
                let config = r
                    .frames
                    .last()
                    .map_or_else(|| r.current().clone(), |f| f.config.clone());
                self.retarget_snapshots.push(snap.clone());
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
        let finished = r.is_finished();
        self.retarget_ms += t0.elapsed().as_secs_f64() * 1e3;
        if finished && let Some(result) = self.make_result() {
            self.next = StageId::Done;
            self.result = Some(result.clone());
            out.push(Update::Done {
                ms: self.started.elapsed().as_secs_f64() * 1e3,
                result,
            });
        }
    }

    /// The retarget problem over the consistency result; `Ok(None)` while an earlier
    /// stage has no result, an error when the robot's profile does not fit the clip.
    fn retarget_problem(
        &self,
    ) -> Result<Option<Arc<RetargetProblem>>, crate::retarget::ProfileError> {
        let (Some(scene), Some((state, frame, _)), Some((contacts, _))) =
            (&self.scene, &self.consistent, &self.contacts)
        else {
            return Ok(None);
        };
        let profile = self.robot.profile(&self.clip.meta.joint_names)?;
        let joints = export_joints(&self.clip, state, frame);
        let nj = self.clip.meta.joint_names.len().max(1);
        let human_joints: Vec<Vec<Vector3<f64>>> = joints
            .chunks(nj)
            .map(|c| c.iter().map(|p| p.coords).collect())
            .collect();
        let set = frame.primitives(&scene.stage.fit.primitives);
        let pieces = convex_pieces(&set, 0.0);
        let human = HumanMotion {
            fps: self.clip.meta.fps,
            joints: &human_joints,
            contacts: &contacts.state,
        };
        Ok(Some(Arc::new(RetargetProblem::new(
            self.robot.model.clone(),
            profile,
            self.settings.retarget.clone(),
            TerrainSdf::new(&pieces),
            &pieces_mesh(&pieces),
            &human,
        ))))
    }

    /// The finished run, out of the retargeter and the cached stages.
    fn make_result(&mut self) -> Option<Arc<RunResult>> {
        let r = self.retargeter.take()?;
        let (Some(scene), Some((state, frame, bound)), Some((contacts, _))) = (
            self.scene.clone(),
            self.consistent.clone(),
            self.contacts.clone(),
        ) else {
            return None;
        };
        Some(Arc::new(RunResult {
            clip: self.clip.clone(),
            settings: self.settings.clone(),
            edits: self.edits.clone(),
            robot: self.robot.clone(),
            scene,
            state,
            frame,
            bound,
            contacts,
            alignment: self.alignment.clone(),
            consistency: self.consistency.clone(),
            retarget: Retarget {
                problem: r.problem.clone(),
                qp_solves: r.qp_solves,
                qp_fallbacks: r.qp_fallbacks,
                frames: r.frames,
                snapshots: self.retarget_snapshots.clone(),
                setup_ms: self.retarget_setup_ms,
                solve_ms: self.retarget_ms,
            },
            timings: self.timings.clone(),
        }))
    }
}

/// How many parts (frames, TSDF bricks) one step of work in parts takes: natively all of
/// them (in parallel over the parts); in the browser as many as fit the frame budget,
/// learnt from the last step's time.
#[derive(Clone, Copy, Debug)]
struct Chunk {
    parts: usize,
    /// What a step aims at, ms.
    target_ms: f64,
}

/// What a scene step aims at in a run [`Run::with_previews`], ms: short enough for the
/// points to come in smoothly, long enough for the frames of a step to share the cores.
pub const PREVIEW_STEP_MS: f64 = 40.0;

impl Default for Chunk {
    fn default() -> Self {
        Self {
            parts: if cfg!(target_arch = "wasm32") {
                1
            } else {
                usize::MAX
            },
            target_ms: Self::TARGET_MS,
        }
    }
}

impl Chunk {
    /// What a step aims at in the browser: the web worker's frame budget.
    const TARGET_MS: f64 = 6.0;

    fn size(self) -> usize {
        self.parts
    }

    /// `parts` parts took `took`: the next step takes as many as fit `target_ms` at that
    /// rate (between half and twice this one's).
    fn took(&mut self, parts: usize, took: std::time::Duration) {
        if self.parts == usize::MAX {
            return;
        }
        let ms = took.as_secs_f64() * 1e3;
        let fit = if ms > 0.0 {
            (parts as f64 * self.target_ms / ms).floor() as usize
        } else {
            parts * 2
        };
        self.parts = fit.clamp((parts / 2).max(1), (parts * 2).max(1));
    }
}
