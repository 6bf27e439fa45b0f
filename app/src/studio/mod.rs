//! MeshMimic Studio: the GUI. A clip library, the video panel, the 3D viewport, a timeline
//! under them and an inspector, over the same stage code the command line runs. Every edit
//! is a command with undo/redo; the pipeline runs on a worker thread and streams snapshots,
//! and an edit warm-restarts only the stages downstream of it.

pub mod commands;
pub mod history;
pub mod import;
pub mod inspector;
#[cfg(not(target_arch = "wasm32"))]
pub mod launch;
pub mod live;
pub mod project;
pub mod scene3d;
pub mod timeline;
pub mod video;
pub mod viewport;
#[cfg(target_arch = "wasm32")]
pub mod web;
pub mod worker;

use commands::Command;
use eframe::egui::{self, Color32, RichText};
use eframe::egui_wgpu;
use history::{History, Step};
use live::{Live, Summary};
use meshmimic_core::bundle::Clip;
#[cfg(not(target_arch = "wasm32"))]
use meshmimic_core::bundle::read_bundle;
use meshmimic_core::recon::contacts::BandStroke;
use meshmimic_core::run::{RobotSpec, StageId, Update, first_affected, trim_clip};
use meshmimic_core::scene::primitives::{PrimitiveEdit, PrimitiveId, PrimitiveSet};
use project::{ClipStatus, Project, ProjectClip};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use viewport::{Geometry, OrbitCamera, SceneCallback};
use web_time::Instant;

/// Where the pointer acts on the video and in 3D.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tool {
    Select,
    Paint,
    Erase,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tab {
    Weights,
    Losses,
    Clip,
    Terrain,
}

/// Measured UI figures (shown in the status bar, read by tests and the bench tool).
#[derive(Clone, Debug, Default)]
pub struct UiMetrics {
    pub created: Option<Instant>,
    /// From `StudioApp::new` to the end of the first UI frame, ms.
    pub first_frame_ms: Option<f64>,
    /// CPU time of the last UI frames (ms), newest last.
    pub frame_ms: Vec<f64>,
    /// From an edit or weight change to the first 3D frame showing its result, ms.
    pub edit_to_update_ms: Vec<f64>,
    pending_edit: Option<(u64, Instant)>,
    /// A solver result of the pending edit's generation arrived (the next 3D build shows it).
    result_arrived: bool,
}

impl UiMetrics {
    pub fn median_frame_ms(&self) -> Option<f64> {
        median(&self.frame_ms)
    }
}

pub fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    Some(s[s.len() / 2])
}

/// What the studio remembers of how a project was viewed: kept beside the project file as
/// `NAME.view.json`, never in the project itself (the project holds only what the export
/// depends on, plus statuses and notes).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ViewState {
    pub current: usize,
    pub playhead: usize,
    pub camera: Option<[f64; 6]>,
    pub layers: Option<[bool; 7]>,
    pub overlays: Option<[bool; 6]>,
}

fn view_path(project: &Path) -> PathBuf {
    let mut p = project.as_os_str().to_owned();
    p.push(".view.json");
    PathBuf::from(p)
}

/// A background export of the approved clips.
/// One approved clip to export (natively; the web studio says where export runs).
#[cfg_attr(
    target_arch = "wasm32",
    allow(dead_code, reason = "the web studio does not export")
)]
struct ExportClip {
    name: String,
    dir: PathBuf,
    clip: ProjectClip,
    /// The finished run on screen, when it is this clip's with its current settings.
    shown: Option<Arc<meshmimic_core::run::RunResult>>,
}

struct ExportJob {
    progress: Arc<std::sync::Mutex<(usize, usize, String)>>,
    done: std::sync::mpsc::Receiver<Result<usize, String>>,
}

/// The studio: the document (what is saved), the view (what the user looks at), the
/// caches (rebuilt from both), the solver's worker and live solution, and test hooks.
pub struct StudioApp {
    pub doc: Document,
    pub current: usize,
    pub playhead: usize,
    pub playing: bool,
    play_accum: f64,
    worker: worker::Worker,
    pub live: Live,
    summaries: Vec<Option<Summary>>,
    pub camera: OrbitCamera,
    framed: bool,
    /// The camera was framed on the scene's first preview points.
    preview_framed: bool,
    pub layers: scene3d::Layers,
    pub overlays: video::Overlays,
    pub tool: Tool,
    pub brush_radius_px: f32,
    /// The selection the terrain list last showed (a new one is scrolled into view).
    listed_selection: Option<PrimitiveId>,
    /// Where the brush was at the last frame of a drag (depth pixels).
    brush_last: Option<[f32; 2]>,
    /// The clip's state when the current drag began (a drag is one undo step).
    drag_before: Option<ProjectClip>,
    pub tab: Tab,
    pub show_help: bool,
    pub selected_polygon: Option<PrimitiveId>,
    drag_vertex: Option<(PrimitiveId, usize)>,
    timeline: timeline::TimelineState,
    pub metrics: UiMetrics,
    pub status: String,
    export: Option<ExportJob>,
    /// Where "export approved" writes (one folder per clip).
    pub export_dir: PathBuf,
    /// The export dialog, open, with the folder as typed.
    pub export_dialog: Option<String>,
    ctx: Option<egui::Context>,
    /// "Import video…".
    pub import: import::ImportDialog,
    /// Clips of the last export written from the run on screen (not run again).
    pub exports_as_shown: usize,
    cache: Caches,
    /// Finished runs by their inputs (undo and redo show them at once).
    results: live::ResultCache,
    /// The quality strips of the run about to finish (they come just before its `Done`).
    pending_quality: Option<Arc<live::Quality>>,
    /// A generation shown from `results`: its updates are the same bits, not shown again.
    quiet_generation: Option<u64>,
    /// The clip being read on the loader thread.
    #[cfg(not(target_arch = "wasm32"))]
    loading: Option<(usize, std::sync::mpsc::Receiver<Result<Clip, String>>)>,
    /// The project's robot being read on a thread (the official G1: 35 meshes): the
    /// model path, then the model with its visual meshes simplified, or why not. The
    /// open clip's solve waits for it.
    #[cfg(not(target_arch = "wasm32"))]
    robot_loading: Option<(
        PathBuf,
        std::sync::mpsc::Receiver<Result<LoadedRobot, String>>,
    )>,
    pub hooks: TestHooks,
}

/// What is saved and undone: the project, its clips as loaded and trimmed, the edit
/// history, the robot.
pub struct Document {
    pub project: Project,
    pub project_path: Option<PathBuf>,
    /// Each clip as loaded (all frames) and the view the studio works on (trimmed).
    pub full_clips: Vec<Option<Arc<Clip>>>,
    pub clips: Vec<Option<Arc<Clip>>>,
    pub load_errors: Vec<Option<String>>,
    pub history: History,
    pub dirty: bool,
    pub last_autosave: Instant,
    /// The autosave being written.
    autosaving: Option<std::sync::mpsc::Receiver<Result<(), String>>>,
    pub edits_version: u64,
    /// The robot every clip is retargeted to.
    pub robot: Arc<RobotSpec>,
    /// The robot's visual meshes, simplified for drawing (empty: draw its colliders).
    pub robot_meshes: Arc<Vec<meshmimic_core::robot::BodyMesh>>,
}

/// What is rebuilt from the document and the live solution (never saved).
struct Caches {
    frames: video::FrameCache,
    overlay_tex: Option<((usize, usize, u64), egui::TextureHandle)>,
    depth_tex: Option<((usize, usize), egui::TextureHandle)>,
    geometry: Arc<Geometry>,
    geometry_key: Option<(usize, usize, u64, u64, scene3d::Layers, Option<PrimitiveId>)>,
    geometry_version: u64,
    primitives_cache: Option<(u64, Arc<PrimitiveSet>)>,
}

/// Hooks for tests and the screenshot tool.
#[derive(Default)]
pub struct TestHooks {
    /// The last drawn rect of the video image (tests aim the brush with it).
    pub video_rect: Option<egui::Rect>,
    pub viewport_rect: Option<egui::Rect>,
    pub timeline_rect: Option<egui::Rect>,
    /// Hide wall-clock figures (image snapshot tests).
    pub deterministic: bool,
    /// Drop keyboard focus on the next frame (tests).
    pub clear_focus: bool,
}

/// A loader thread's result (waiting until `deadline` when given, else only looking):
/// `None` while it is still working; an error when it stopped without sending (it
/// panicked).
#[cfg(not(target_arch = "wasm32"))]
fn receive<T>(
    rx: &std::sync::mpsc::Receiver<Result<T, String>>,
    deadline: Option<Instant>,
) -> Option<Result<T, String>> {
    use std::sync::mpsc::{RecvTimeoutError, TryRecvError};
    let got = match deadline {
        Some(d) => rx
            .recv_timeout(d.saturating_duration_since(Instant::now()))
            .map_err(|e| e == RecvTimeoutError::Disconnected),
        None => rx.try_recv().map_err(|e| e == TryRecvError::Disconnected),
    };
    match got {
        Ok(r) => Some(r),
        Err(false) => None,
        Err(true) => Some(Err("its loader stopped".to_owned())),
    }
}

/// A robot model with its visual meshes simplified for drawing (made off the UI thread).
#[cfg(not(target_arch = "wasm32"))]
pub struct LoadedRobot {
    spec: RobotSpec,
    visual: Vec<meshmimic_core::robot::BodyMesh>,
    notes: Vec<String>,
}

#[cfg(not(target_arch = "wasm32"))]
impl LoadedRobot {
    fn new(loaded: meshmimic_core::run::LoadedSpec) -> Self {
        let visual = loaded
            .meshes
            .iter()
            .filter(|m| m.role == meshmimic_core::robot::MeshRole::Visual)
            .map(|m| scene3d::simplified(m, 0.004))
            .collect();
        Self {
            spec: loaded.spec,
            visual,
            notes: loaded.notes,
        }
    }
}

impl StudioApp {
    /// Opens a project (or an unsaved one over `project`) and starts solving its first clip.
    pub fn new(
        cc: &eframe::CreationContext<'_>,
        project: Project,
        project_path: Option<PathBuf>,
    ) -> Self {
        Self::with_context(
            &cc.egui_ctx,
            cc.wgpu_render_state.as_ref(),
            project,
            project_path,
        )
    }

    /// [`Self::new`] from the window's context and renderer (the demo's first start
    /// makes the studio after its splash screen, when the creation context is gone).
    pub fn with_context(
        egui_ctx: &egui::Context,
        render_state: Option<&egui_wgpu::RenderState>,
        project: Project,
        project_path: Option<PathBuf>,
    ) -> Self {
        let created = Instant::now();
        if let Some(rs) = render_state {
            viewport::SceneRenderer::install(rs);
        }
        let ctx = egui_ctx.clone();
        let ctx2 = egui_ctx.clone();
        let worker = worker::Worker::spawn(move || ctx.request_repaint());
        let frames = video::FrameCache::new(move || ctx2.request_repaint());
        let n = project.clips.len();
        let export_dir = project_path
            .as_ref()
            .and_then(|p| p.parent())
            .map_or_else(|| PathBuf::from("export"), |d| d.join("export"));
        let mut app = Self {
            doc: Document {
                project,
                project_path,
                full_clips: vec![None; n],
                clips: vec![None; n],
                load_errors: vec![None; n],
                history: History::default(),
                dirty: false,
                last_autosave: Instant::now(),
                autosaving: None,
                edits_version: 0,
                robot: Arc::new(RobotSpec::g1()),
                robot_meshes: Arc::new(Vec::new()),
            },
            current: 0,
            playhead: 0,
            playing: false,
            play_accum: 0.0,
            worker,
            live: Live::default(),
            summaries: vec![None; n],
            camera: OrbitCamera::default(),
            framed: false,
            preview_framed: false,
            layers: scene3d::Layers::default(),
            overlays: video::Overlays::default(),
            tool: Tool::Select,
            // About 1 % of a 512-pixel-wide depth map: a visible disc on the video.
            brush_radius_px: 6.0,
            brush_last: None,
            listed_selection: None,
            drag_before: None,
            tab: Tab::Weights,
            show_help: false,
            selected_polygon: None,
            drag_vertex: None,
            timeline: timeline::TimelineState::default(),
            metrics: UiMetrics {
                created: Some(created),
                ..Default::default()
            },
            status: String::new(),
            export: None,
            export_dir,
            export_dialog: None,
            ctx: Some(egui_ctx.clone()),
            import: import::ImportDialog::default(),
            exports_as_shown: 0,
            cache: Caches {
                frames,
                overlay_tex: None,
                depth_tex: None,
                geometry: Arc::new(Geometry::default()),
                geometry_key: None,
                geometry_version: 0,
                primitives_cache: None,
            },
            results: live::ResultCache::default(),
            pending_quality: None,
            quiet_generation: None,
            #[cfg(not(target_arch = "wasm32"))]
            loading: None,
            #[cfg(not(target_arch = "wasm32"))]
            robot_loading: None,
            hooks: TestHooks::default(),
        };
        #[cfg(not(target_arch = "wasm32"))]
        app.load_project_robot();
        let view = app
            .doc
            .project_path
            .as_ref()
            .and_then(|p| std::fs::read_to_string(view_path(p)).ok())
            .and_then(|t| serde_json::from_str::<ViewState>(&t).ok())
            .unwrap_or_default();
        app.apply_view(&view);
        app.open_clip(view.current.min(n.saturating_sub(1)));
        if view.playhead < app.trim_range().1 {
            app.playhead = view.playhead;
        }
        app
    }

    /// The project's robot (its model, profile and visual meshes), read on a thread; the
    /// built-in G1 when it has none or it cannot be loaded (the status line says why).
    /// The open clip's solve starts once it is there ([`Self::poll_robot`]).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn load_project_robot(&mut self) {
        let Some(r) = self.doc.project.robot.clone() else {
            return;
        };
        let base = self
            .doc
            .project_path
            .clone()
            .unwrap_or_else(|| PathBuf::from("project.mmproj.json"));
        let (model, profile) = r.paths(&base);
        let (tx, rx) = std::sync::mpsc::channel();
        let ctx = self.ctx.clone();
        let path = model.clone();
        std::thread::spawn(move || {
            let loaded = RobotSpec::load(&path, profile.as_deref())
                .map(LoadedRobot::new)
                .map_err(|e| e.to_string());
            let _ = tx.send(loaded);
            if let Some(ctx) = ctx {
                ctx.request_repaint();
            }
        });
        self.robot_loading = Some((model, rx));
    }

    /// Takes the project's robot once it is read (waiting until `deadline`, if given) and
    /// starts the open clip's solve with it, or with the built-in G1 if it could not be
    /// read.
    fn poll_robot(&mut self, deadline: Option<Instant>) {
        #[cfg(not(target_arch = "wasm32"))]
        {
            let Some((model, rx)) = &self.robot_loading else {
                return;
            };
            let model = model.clone();
            let Some(loaded) = receive(rx, deadline) else {
                return;
            };
            self.robot_loading = None;
            match loaded {
                Ok(loaded) => self.use_robot(loaded),
                Err(e) => {
                    self.status = format!(
                        "robot {}: {e}; retargeting to the built-in G1",
                        model.display()
                    );
                    self.restart_open_clip();
                }
            }
        }
        #[cfg(target_arch = "wasm32")]
        let _ = deadline;
    }

    /// Whether the project's robot is still being read.
    pub fn robot_loading(&self) -> bool {
        #[cfg(not(target_arch = "wasm32"))]
        return self.robot_loading.is_some();
        #[cfg(target_arch = "wasm32")]
        false
    }

    /// Retargets to `loaded` from now on (the open clip's solve restarts) and draws its
    /// visual meshes.
    #[cfg(not(target_arch = "wasm32"))]
    fn use_robot(&mut self, loaded: LoadedRobot) {
        if !loaded.notes.is_empty() {
            self.status = loaded.notes.join("; ");
        } else if self.status.ends_with("loading the robot…") {
            self.status = format!("retargeting to {}", loaded.spec.model_source);
        }
        self.doc.robot_meshes = Arc::new(loaded.visual);
        self.doc.robot = Arc::new(loaded.spec);
        self.cache.geometry_key = None;
        self.restart_open_clip();
    }

    /// Starts the open clip's solve afresh (with the robot of now).
    #[cfg(not(target_arch = "wasm32"))]
    fn restart_open_clip(&mut self) {
        if let Some(clip) = self.clip().cloned() {
            let pc = &self.doc.project.clips[self.current];
            self.live = Live::default();
            self.live.generation = self.worker.open(
                clip,
                pc.settings.clone(),
                pc.edits.clone(),
                self.doc.robot.clone(),
            );
        }
    }

    /// The view state now.
    pub fn view_state(&self) -> ViewState {
        let c = &self.camera;
        let l = &self.layers;
        let o = &self.overlays;
        ViewState {
            current: self.current,
            playhead: self.playhead,
            camera: Some([
                c.target.x, c.target.y, c.target.z, c.yaw, c.pitch, c.distance,
            ]),
            layers: Some([
                l.terrain, l.points, l.human, l.robot, l.contacts, l.cameras, l.ghosts,
            ]),
            overlays: Some([
                o.mask,
                o.keypoints,
                o.solution,
                o.band,
                o.depth_edges,
                o.terrain,
            ]),
        }
    }

    fn apply_view(&mut self, v: &ViewState) {
        if let Some([x, y, z, yaw, pitch, d]) = v.camera {
            self.camera.target = nalgebra::Vector3::new(x, y, z);
            self.camera.yaw = yaw;
            self.camera.pitch = pitch;
            self.camera.distance = d;
        }
        if let Some([a, b, c, d, e, f, g]) = v.layers {
            self.layers = scene3d::Layers {
                terrain: a,
                points: b,
                human: c,
                robot: d,
                contacts: e,
                cameras: f,
                ghosts: g,
            };
        }
        if let Some([a, b, c, d, e, f]) = v.overlays {
            self.overlays = video::Overlays {
                mask: a,
                keypoints: b,
                solution: c,
                band: d,
                depth_edges: e,
                terrain: f,
            };
        }
    }

    fn save_view(&self) {
        if let Some(p) = &self.doc.project_path
            && let Ok(text) = serde_json::to_string_pretty(&self.view_state())
        {
            let _ = std::fs::write(view_path(p), text);
        }
    }

    fn clip_dir(&self, i: usize) -> PathBuf {
        let src = &self.doc.project.clips[i].source;
        match &self.doc.project_path {
            Some(p) if src.is_relative() => p.parent().unwrap_or(Path::new(".")).join(src),
            _ => src.clone(),
        }
    }

    fn load(&mut self, i: usize) -> Option<Arc<Clip>> {
        if i >= self.doc.clips.len() {
            return None;
        }
        if self.doc.full_clips[i].is_none() && self.doc.load_errors[i].is_none() {
            let dir = self.clip_dir(i);
            // Read on a thread (a realistic clip takes a second or more): the window and
            // the clip's status are up meanwhile; `poll_load` opens it when it has come.
            #[cfg(not(target_arch = "wasm32"))]
            let read: Option<Result<Clip, String>> = {
                if self.loading.as_ref().is_none_or(|(j, _)| *j != i) {
                    let (tx, rx) = std::sync::mpsc::sync_channel(1);
                    let (ctx, dir) = (self.ctx.clone(), dir.clone());
                    std::thread::spawn(move || {
                        let _ = tx.send(read_bundle(&dir).map_err(|e| format!("{e:#}")));
                        if let Some(ctx) = ctx {
                            ctx.request_repaint();
                        }
                    });
                    self.loading = Some((i, rx));
                }
                None
            };
            // In the browser the bundle is fetched first (None until it has come).
            #[cfg(target_arch = "wasm32")]
            let read = web::clip_bundle(&dir, self.ctx.clone());
            match read {
                Some(Ok(c)) => self.doc.full_clips[i] = Some(Arc::new(c)),
                Some(Err(e)) => self.doc.load_errors[i] = Some(format!("{}: {e}", dir.display())),
                None => {}
            }
        }
        self.retrim(i);
        self.doc.clips[i].clone()
    }

    /// Takes a clip the loader thread has read (waiting for it until `deadline`, when
    /// given) and opens it when it is the current one.
    fn poll_load(&mut self, deadline: Option<Instant>) {
        #[cfg(not(target_arch = "wasm32"))]
        {
            let Some((i, rx)) = &self.loading else {
                return;
            };
            let i = *i;
            let Some(r) = receive(rx, deadline) else {
                return;
            };
            self.loading = None;
            match r {
                Ok(c) => self.doc.full_clips[i] = Some(Arc::new(c)),
                Err(e) => {
                    self.doc.load_errors[i] = Some(format!("{}: {e}", self.clip_dir(i).display()))
                }
            }
            if i == self.current {
                let (playhead, status) = (self.playhead, self.status.clone());
                self.open_clip(i);
                if playhead < self.trim_range().1 {
                    self.playhead = playhead;
                }
                if self.doc.load_errors[i].is_none() && !status.starts_with("loading") {
                    self.status = status;
                }
            }
        }
        #[cfg(target_arch = "wasm32")]
        let _ = deadline;
    }

    /// The working view of clip `i`: its frames within the trim.
    fn retrim(&mut self, i: usize) {
        let Some(full) = self.doc.full_clips[i].clone() else {
            return;
        };
        self.doc.clips[i] = match trim_clip(&full, &self.doc.project.clips[i].edits) {
            Ok(std::borrow::Cow::Borrowed(_)) => Some(full),
            Ok(std::borrow::Cow::Owned(c)) => Some(Arc::new(c)),
            Err(e) => {
                self.status = format!("trim ignored: {e}");
                Some(full)
            }
        };
    }

    /// Frames of the clip as loaded (before the trim).
    pub fn full_frames(&self) -> usize {
        self.doc
            .full_clips
            .get(self.current)
            .and_then(|c| c.as_ref())
            .map_or(1, |c| c.meta.frames)
    }

    /// The open clip.
    pub fn clip(&self) -> Option<&Arc<Clip>> {
        self.doc.clips.get(self.current)?.as_ref()
    }

    /// Where imported clips go by default: `clips/` beside the project file.
    pub fn clips_dir(&self) -> PathBuf {
        self.doc
            .project_path
            .as_ref()
            .and_then(|p| p.parent())
            .map_or_else(|| PathBuf::from("clips"), |d| d.join("clips"))
    }

    /// Adds a clip bundle to the project (one undo-less step: the bundle is on disk) and opens it.
    pub fn add_clip(&mut self, name: &str, dir: &Path) -> usize {
        let i = match &self.doc.project_path {
            Some(p) => self.doc.project.add_clip(p, name, dir),
            None => {
                self.doc.project.clips.push(ProjectClip::new(name, dir));
                self.doc.project.clips.len() - 1
            }
        };
        self.doc.full_clips.push(None);
        self.doc.clips.push(None);
        self.doc.load_errors.push(None);
        self.summaries.push(None);
        self.doc.dirty = true;
        self.open_clip(i);
        i
    }

    /// Opens clip `i` and starts its pipeline.
    pub fn open_clip(&mut self, i: usize) {
        if i >= self.doc.project.clips.len() {
            return;
        }
        if let Some(s) = self.live.summary {
            self.summaries[self.current] = Some(s);
        }
        self.current = i;
        self.playhead = self.trim_range().0;
        self.live = Live::default();
        self.framed = false;
        self.preview_framed = false;
        self.selected_polygon = None;
        self.cache.primitives_cache = None;
        if self.doc.project.clips[i].status == ClipStatus::New {
            self.doc.project.clips[i].status = ClipStatus::InReview;
            self.doc.dirty = true;
        }
        match self.load(i) {
            Some(_) if self.robot_loading() => {
                // The solve starts when the project's robot is read (poll_robot).
                self.status = format!(
                    "opened {} · loading the robot…",
                    self.doc.project.clips[i].name
                );
            }
            Some(clip) => {
                let pc = &self.doc.project.clips[i];
                self.live.generation = self.worker.open(
                    clip,
                    pc.settings.clone(),
                    pc.edits.clone(),
                    self.doc.robot.clone(),
                );
                self.status = format!("opened {}", pc.name);
            }
            None => {
                // (In the browser: the bundle is still being fetched.)
                self.status = self.doc.load_errors[i]
                    .clone()
                    .unwrap_or_else(|| format!("loading {}…", self.doc.project.clips[i].name));
            }
        }
    }

    fn trim_range(&self) -> (usize, usize) {
        let n = self
            .doc
            .clips
            .get(self.current)
            .and_then(|c| c.as_ref())
            .map_or(1, |c| c.meta.frames);
        match self
            .doc
            .project
            .clips
            .get(self.current)
            .and_then(|c| c.edits.trim)
        {
            Some([a, b]) if a < b && b <= n => (a, b),
            _ => (0, n),
        }
    }

    /// Applies a new state of the open clip: records an undo step (unless `record` is
    /// false: a drag in progress) and restarts the pipeline downstream of the change.
    pub fn change_clip(&mut self, label: &str, after: ProjectClip, record: bool) {
        let i = self.current;
        let before = self.doc.project.clips[i].clone();
        if before == after {
            return;
        }
        if record {
            let b = self.drag_before.take().unwrap_or_else(|| before.clone());
            self.doc.history.push(Step {
                clip: i,
                label: label.into(),
                before: b,
                after: after.clone(),
            });
        }
        self.restart_for(&before, &after);
        self.doc.project.clips[i] = after;
        self.doc.dirty = true;
    }

    fn restart_for(&mut self, before: &ProjectClip, after: &ProjectClip) {
        self.pending_quality = None;
        if before.edits != after.edits {
            self.doc.edits_version += 1;
        }
        if before.edits.trim != after.edits.trim {
            // Other frames: a fresh pipeline on the newly trimmed clip.
            let i = self.current;
            self.doc.project.clips[i] = after.clone();
            self.retrim(i);
            self.live = Live::default();
            if let Some(clip) = self.doc.clips[i].clone() {
                self.playhead = self.playhead.min(clip.meta.frames.saturating_sub(1));
                self.live.generation = self.worker.open(
                    clip,
                    after.settings.clone(),
                    after.edits.clone(),
                    self.doc.robot.clone(),
                );
                self.metrics.pending_edit = Some((self.live.generation, Instant::now()));
                self.metrics.result_arrived = false;
            }
            return;
        }
        if let Some(from) = first_affected(
            (&before.settings, &before.edits),
            (&after.settings, &after.edits),
        ) {
            let cached =
                self.results
                    .get(self.current, &after.settings, &after.edits, &self.doc.robot);
            self.live.generation = self
                .worker
                .update(after.settings.clone(), after.edits.clone());
            match cached {
                // Seen before (undo, redo, a weight set back): the result of these very
                // inputs at once; the worker re-derives its stages quietly.
                Some((result, quality)) => {
                    self.live.show_finished(result, &quality);
                    self.quiet_generation = Some(self.live.generation);
                }
                None => {
                    self.live.restart(from);
                    self.quiet_generation = None;
                }
            }
            self.metrics.pending_edit = Some((self.live.generation, Instant::now()));
            self.metrics.result_arrived = false;
        }
    }

    /// Begins a drag: the state now is what its single undo step will restore.
    fn begin_drag(&mut self) {
        if self.drag_before.is_none() {
            self.drag_before = Some(self.doc.project.clips[self.current].clone());
        }
    }

    pub fn undo(&mut self) {
        if let Some(step) = self.doc.history.undo().cloned() {
            self.restore(
                step.clip,
                step.after,
                step.before,
                &format!("undid {}", step.label),
            );
        }
    }

    pub fn redo(&mut self) {
        if let Some(step) = self.doc.history.redo().cloned() {
            self.restore(
                step.clip,
                step.before,
                step.after,
                &format!("redid {}", step.label),
            );
        }
    }

    fn restore(&mut self, clip: usize, from: ProjectClip, to: ProjectClip, msg: &str) {
        if clip != self.current {
            self.doc.project.clips[clip] = to;
            self.open_clip(clip);
        } else {
            self.restart_for(&from, &to);
            self.doc.project.clips[clip] = to;
        }
        self.doc.dirty = true;
        self.status = msg.into();
    }

    fn set_status(&mut self, s: ClipStatus) {
        let mut c = self.doc.project.clips[self.current].clone();
        let r = match s {
            ClipStatus::Approved => c.approve(),
            ClipStatus::Rejected => c.reject(),
            ClipStatus::InReview => c.reopen(),
            ClipStatus::New => Ok(()),
        };
        match r {
            Ok(()) => {
                self.change_clip(&format!("mark {s}"), c, true);
                self.status = format!("{} is {s}", self.doc.project.clips[self.current].name);
            }
            Err(e) => self.status = e.to_string(),
        }
    }

    /// Writes the project file (atomic: temp + rename; the previous file kept as .bak).
    pub fn save(&mut self) -> anyhow::Result<()> {
        let Some(p) = self.doc.project_path.clone() else {
            anyhow::bail!("this project has no file yet");
        };
        #[cfg(target_arch = "wasm32")]
        {
            // Back to the server (`meshmimic serve --allow-edits`), else a download.
            let text = self.doc.project.to_json(&p)?;
            self.status = web::save_project(&p, text);
        }
        #[cfg(not(target_arch = "wasm32"))]
        {
            self.doc.project.save(&p)?;
            self.save_view();
            self.status = format!("saved {}", p.display());
        }
        self.doc.dirty = false;
        Ok(())
    }

    fn autosave(&mut self) {
        // The browser has no disk: edits go back by "save" (or a download).
        if cfg!(target_arch = "wasm32") {
            return;
        }
        if let Some(rx) = &self.doc.autosaving
            && let Ok(r) = rx.try_recv()
        {
            self.doc.autosaving = None;
            if let Err(e) = r {
                self.status = format!("autosave failed: {e}");
            }
        }
        if self.doc.dirty
            && self.doc.autosaving.is_none()
            && self.doc.last_autosave.elapsed().as_secs_f64() > 5.0
        {
            self.doc.last_autosave = Instant::now();
            if let Some(p) = self.doc.project_path.clone() {
                // Written on a thread: the atomic write syncs the file, which can take
                // longer than a UI frame.
                let project = self.doc.project.clone();
                let (tx, rx) = std::sync::mpsc::sync_channel(1);
                std::thread::spawn(move || {
                    let _ = tx.send(project.autosave(&p).map(|_| ()).map_err(|e| e.to_string()));
                });
                self.doc.autosaving = Some(rx);
            }
        }
    }

    /// The approved clips with their indices.
    fn approved_clips(&self) -> impl Iterator<Item = (usize, &ProjectClip)> {
        self.doc
            .project
            .clips
            .iter()
            .enumerate()
            .filter(|(_, c)| c.status == ClipStatus::Approved)
    }

    /// The finished run of clip `i` with its current settings, edits and robot: the one on
    /// screen, or one kept from earlier.
    fn shown_result(&self, i: usize) -> Option<Arc<meshmimic_core::run::RunResult>> {
        let c = &self.doc.project.clips[i];
        let on_screen = self.live.result.clone().filter(|r| {
            i == self.current
                && r.settings == c.settings
                && r.edits == c.edits
                && *r.robot == *self.doc.robot
        });
        on_screen.or_else(|| {
            self.results
                .get(i, &c.settings, &c.edits, &self.doc.robot)
                .map(|(r, _)| r)
        })
    }

    /// Starts writing every approved clip's export folder under `export_dir`.
    pub fn export_approved(&mut self) {
        if self.export.is_some() {
            return;
        }
        let jobs: Vec<ExportClip> = self
            .approved_clips()
            .map(|(i, c)| ExportClip {
                name: c.name.clone(),
                dir: self.clip_dir(i),
                clip: c.clone(),
                // The run on screen (or a kept one) of these very settings and edits:
                // what the curator saw is written as it is, without running it again.
                shown: self.shown_result(i),
            })
            .collect();
        #[cfg(target_arch = "wasm32")]
        {
            let _ = jobs;
            self.status = format!(
                "export runs in the native studio or `meshmimic export` ({} approved clip(s))",
                self.doc.project.approved().count()
            );
        }
        #[cfg(not(target_arch = "wasm32"))]
        self.spawn_export(jobs);
    }

    #[cfg(not(target_arch = "wasm32"))]
    fn spawn_export(&mut self, jobs: Vec<ExportClip>) {
        let out = self.export_dir.clone();
        let robot = self.doc.robot.clone();
        let progress = Arc::new(std::sync::Mutex::new((0, jobs.len(), String::new())));
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        let p2 = progress.clone();
        self.exports_as_shown = jobs.iter().filter(|j| j.shown.is_some()).count();
        std::thread::spawn(move || {
            let r = (|| -> anyhow::Result<usize> {
                for (k, job) in jobs.iter().enumerate() {
                    let name = &job.name;
                    if let Ok(mut g) = p2.lock() {
                        *g = (k, g.1, name.clone());
                    }
                    let mut progress = |stage: &str, _: f64| {
                        if let Ok(mut g) = p2.lock() {
                            g.2 = format!("{name}: {stage}");
                        }
                    };
                    match &job.shown {
                        Some(result) => {
                            crate::export::write_export(
                                &job.dir,
                                result,
                                &out.join(name),
                                0.0,
                                &mut progress,
                                &mut crate::export::NoObserver,
                            )?;
                        }
                        None => {
                            let clip = Arc::new(read_bundle(&job.dir)?);
                            crate::export::export_clip(
                                &job.dir,
                                clip,
                                &job.clip.settings,
                                &job.clip.edits,
                                robot.clone(),
                                &out.join(name),
                                &mut progress,
                            )?;
                        }
                    }
                }
                Ok(jobs.len())
            })();
            let _ = tx.send(r.map_err(|e| format!("{e:#}")));
        });
        self.export = Some(ExportJob { progress, done: rx });
    }

    /// The status line of a finished export.
    fn export_status(&self, r: &Result<usize, String>) -> String {
        match r {
            Ok(n) => format!(
                "exported {n} approved clip(s) to {} ({} as shown, without running again)",
                self.export_dir.display(),
                self.exports_as_shown
            ),
            Err(e) => format!("export failed: {e}"),
        }
    }

    /// Waits for a running export (tests).
    pub fn wait_export(&mut self) -> Option<Result<usize, String>> {
        let job = self.export.take()?;
        let r = job.done.recv().ok();
        if let Some(r) = &r {
            self.status = self.export_status(r);
        }
        r
    }

    /// Blocks until the playhead's video frame is decoded (tests and screenshots).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn wait_for_frame(&mut self) {
        if let Some(clip) = self.clip().cloned()
            && let Some(ctx) = self.ctx.clone()
        {
            self.cache.frames.wait_for(&ctx, &clip, self.playhead);
        }
    }

    /// Points the 3D camera at the human's pelvis at the playhead, `distance` metres away.
    pub fn focus_playhead(&mut self, distance: f64) {
        let (Some(clip), Some(state), Some(frame)) = (
            self.clip().cloned(),
            self.live.state.clone(),
            self.live.frame.clone(),
        ) else {
            return;
        };
        if self.playhead < state.delta.len() {
            let j = meshmimic_core::recon::solver::world_joints(&clip, self.playhead, &state);
            if let Some(p) = j.first() {
                self.camera.target = live::metric_to_export(&frame, &p.coords);
                self.camera.distance = distance;
                self.framed = true;
            }
        }
    }

    /// Points the 3D camera at the clip again on the next frame.
    pub fn reframe(&mut self) {
        self.framed = false;
    }

    /// Selects the highest horizontal polygon (a box top, when there is one).
    /// Where the selected polygon's vertex handles are on screen (tests aim a drag with it).
    pub fn polygon_handles(&self) -> Vec<egui::Pos2> {
        let (Some(id), Some(rect), Some(frame)) = (
            self.selected_polygon,
            self.hooks.viewport_rect,
            self.live.frame.clone(),
        ) else {
            return Vec::new();
        };
        let Some(set) = self.cache.primitives_cache.as_ref().map(|(_, s)| s.clone()) else {
            return Vec::new();
        };
        let ex = frame.primitives(&set);
        ex.get(id).map_or(Vec::new(), |ep| {
            ep.world_outline()
                .iter()
                .filter_map(|p| self.camera.project(rect, &p.coords))
                .collect()
        })
    }

    pub fn select_highest_polygon(&mut self) {
        let (Some(set), Some(frame)) = (self.primitives(), self.live.frame.clone()) else {
            return;
        };
        let ex = frame.primitives(&set);
        self.selected_polygon = ex
            .polygons
            .iter()
            .filter(|p| p.normal().z > 0.9)
            .max_by(|a, b| a.centroid().z.total_cmp(&b.centroid().z))
            .map(|p| p.id);
    }

    /// Whether the solver thread is still working: on the run on screen, or re-deriving
    /// the stages of a result shown from the cache.
    pub fn solver_busy(&self) -> bool {
        (self.live.done_ms.is_none() && self.live.error.is_none())
            || self.quiet_generation.is_some()
    }

    /// Takes the worker's updates; `block_until_done` waits for the run to finish (tests).
    pub fn pump(&mut self, block_until_done: Option<std::time::Duration>) {
        let deadline = block_until_done.map(|d| Instant::now() + d);
        self.poll_load(deadline);
        self.poll_robot(deadline);
        if self.clip().is_none() {
            return;
        }
        loop {
            let mut batch = self.worker.poll();
            if batch.is_empty()
                && let Some(d) = deadline
            {
                if self.live.done_ms.is_some() || self.live.error.is_some() || Instant::now() > d {
                    break;
                }
                if let Some(u) = self.worker.wait(std::time::Duration::from_millis(50)) {
                    batch.push(u);
                }
            }
            if batch.is_empty() && deadline.is_none() {
                break;
            }
            for (g, u) in batch {
                // A generation whose result was shown from the cache: the worker only
                // re-derives its stages (the same bits) for the next edit to start from.
                if g != self.worker.generation() {
                    continue;
                }
                if self.quiet_generation == Some(g) {
                    if matches!(
                        u,
                        worker::Streamed::Run(Update::Done { .. } | Update::Failed(_))
                    ) {
                        self.quiet_generation = None;
                    }
                    continue;
                }
                let u = match u {
                    worker::Streamed::Quality(q) => {
                        self.live.apply_quality(&q);
                        self.pending_quality = Some(q);
                        continue;
                    }
                    worker::Streamed::Run(u) => u,
                };
                if matches!(u, Update::Contacts(_)) && self.live.consistency.is_empty() {
                    // Metric from here on: frame the camera on the aligned human.
                    self.framed = false;
                }
                if matches!(u, Update::Recon { .. } | Update::Robot { .. })
                    && let Some((pg, _)) = self.metrics.pending_edit
                    && pg == g
                {
                    self.metrics.result_arrived = true;
                }
                if let Update::Done { result, .. } = &u
                    && let Some(q) = self.pending_quality.take()
                {
                    self.results.insert(self.current, result.clone(), q);
                }
                self.live.apply(u);
            }
            if deadline.is_none() {
                break;
            }
        }
        if let Some(s) = self.live.summary {
            self.summaries[self.current] = Some(s);
        }
    }

    fn run_command(&mut self, ctx: &egui::Context, c: Command) {
        let (lo, hi) = self.trim_range();
        let last = hi.saturating_sub(1);
        match c {
            Command::PlayPause => self.playing = !self.playing,
            Command::NextFrame => self.playhead = (self.playhead + 1).min(last),
            Command::PrevFrame => self.playhead = self.playhead.saturating_sub(1).max(lo),
            Command::NextFrame10 => self.playhead = (self.playhead + 10).min(last),
            Command::PrevFrame10 => self.playhead = self.playhead.saturating_sub(10).max(lo),
            Command::FirstFrame => self.playhead = lo,
            Command::LastFrame => self.playhead = last,
            Command::NextClip => {
                if self.current + 1 < self.doc.project.clips.len() {
                    self.open_clip(self.current + 1);
                }
            }
            Command::PrevClip => {
                if self.current > 0 {
                    self.open_clip(self.current - 1);
                }
            }
            Command::Undo => self.undo(),
            Command::Redo => self.redo(),
            Command::Approve => self.set_status(ClipStatus::Approved),
            Command::Reject => self.set_status(ClipStatus::Rejected),
            Command::Reopen => self.set_status(ClipStatus::InReview),
            Command::Save => {
                if let Err(e) = self.save() {
                    self.status = format!("save failed: {e:#}");
                }
            }
            Command::ExportApproved => self.ask_export(),
            Command::FrameClip => self.framed = false,
            Command::ToggleHelp => self.show_help = !self.show_help,
            Command::PaintTool => self.tool = Tool::Paint,
            Command::EraseTool => self.tool = Tool::Erase,
            Command::SelectTool => self.tool = Tool::Select,
            Command::CancelSolve => {
                self.worker.cancel();
                self.status = "solve cancelled".into();
            }
            Command::ToggleGhosts => self.layers.ghosts = !self.layers.ghosts,
            Command::TogglePoints => self.layers.points = !self.layers.points,
        }
        ctx.request_repaint();
    }

    /// Bounds of where the action is: the human's joints over the whole clip (export
    /// frame), padded; the terrain around it stays in view without the whole ground.
    fn action_bounds(&self, clip: &Clip) -> Option<([f32; 3], [f32; 3])> {
        let (state, frame) = (self.live.state.as_ref()?, self.live.frame.as_ref()?);
        if state.delta.len() != clip.meta.frames {
            return None;
        }
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for t in (0..clip.meta.frames).step_by(5) {
            for p in meshmimic_core::recon::solver::world_joints(clip, t, state) {
                let e = live::metric_to_export(frame, &p.coords);
                for k in 0..3 {
                    lo[k] = lo[k].min(e[k] as f32);
                    hi[k] = hi[k].max(e[k] as f32);
                }
            }
        }
        lo[2] = lo[2].min(0.0);
        lo.iter().all(|v| v.is_finite()).then_some((lo, hi))
    }

    /// The terrain as edited (π³ world), cached per edit version.
    fn primitives(&mut self) -> Option<Arc<PrimitiveSet>> {
        let scene = self.live.scene.as_ref()?;
        if let Some((v, p)) = &self.cache.primitives_cache
            && *v == self.doc.edits_version
        {
            return Some(p.clone());
        }
        let mut set = scene.raw_primitives.clone();
        for e in &self.doc.project.clips[self.current].edits.terrain {
            let _ = set.apply(e);
        }
        let set = Arc::new(set);
        self.cache.primitives_cache = Some((self.doc.edits_version, set.clone()));
        Some(set)
    }

    fn push_terrain_edit(&mut self, label: &str, edit: PrimitiveEdit, record: bool) {
        let mut c = self.doc.project.clips[self.current].clone();
        c.edits.terrain.push(edit);
        self.change_clip(label, c, record);
        self.cache.primitives_cache = None;
    }

    // -------------------------------------------------------------------------------
    // Panels.

    fn top_bar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.heading("MeshMimic Studio");
            ui.separator();
            let ctx = ui.ctx().clone();
            if ui
                .add_enabled(self.doc.history.can_undo(), egui::Button::new("Undo"))
                .on_hover_text(commands::label_with_shortcut(&ctx, Command::Undo))
                .clicked()
            {
                self.undo();
            }
            if ui
                .add_enabled(self.doc.history.can_redo(), egui::Button::new("Redo"))
                .on_hover_text(commands::label_with_shortcut(&ctx, Command::Redo))
                .clicked()
            {
                self.redo();
            }
            if ui
                .button("Save")
                .on_hover_text(commands::label_with_shortcut(&ctx, Command::Save))
                .clicked()
            {
                self.run_command(&ctx, Command::Save);
            }
            if ui
                .button("Export approved")
                .on_hover_text(commands::label_with_shortcut(&ctx, Command::ExportApproved))
                .clicked()
            {
                self.ask_export();
            }
            ui.separator();
            for (t, name, c) in [
                (Tool::Select, "Select", Command::SelectTool),
                (Tool::Paint, "Paint band", Command::PaintTool),
                (Tool::Erase, "Erase band", Command::EraseTool),
            ] {
                if ui
                    .selectable_label(self.tool == t, name)
                    .on_hover_text(commands::label_with_shortcut(&ctx, c))
                    .clicked()
                {
                    self.tool = t;
                }
            }
            ui.add(egui::Slider::new(&mut self.brush_radius_px, 0.5..=12.0).text("brush px"));
            ui.separator();
            if ui.button("?").on_hover_text("Keyboard help").clicked() {
                self.show_help = !self.show_help;
            }
        });
    }

    fn library(&mut self, ui: &mut egui::Ui) {
        // Importing reads local files: the native studio only (the browser's library is
        // the served project's).
        #[cfg(not(target_arch = "wasm32"))]
        ui.horizontal(|ui| {
            ui.heading("Clips");
            let label = if self.import.busy() {
                "Importing…"
            } else {
                "Import video…"
            };
            if ui
                .button(label)
                .on_hover_text(
                    "A clip from a video and the front-end tools' outputs (π³, SAM2, SAM 3D Body)",
                )
                .clicked()
            {
                self.import.open = true;
            }
        });
        #[cfg(target_arch = "wasm32")]
        ui.heading("Clips");
        let mut open = None;
        egui::ScrollArea::vertical().show(ui, |ui| {
            for (i, c) in self.doc.project.clips.iter().enumerate() {
                let badge = c.status.label();
                let color = match c.status {
                    ClipStatus::New => Color32::from_rgb(150, 150, 150),
                    ClipStatus::InReview => Color32::from_rgb(230, 180, 60),
                    ClipStatus::Approved => Color32::from_rgb(80, 200, 110),
                    ClipStatus::Rejected => Color32::from_rgb(230, 80, 80),
                };
                let sel = i == self.current;
                ui.horizontal(|ui| {
                    if ui.selectable_label(sel, &c.name).clicked() && !sel {
                        open = Some(i);
                    }
                    ui.label(RichText::new(badge).small().color(color));
                });
                let summary = if sel {
                    self.live.summary
                } else {
                    self.summaries[i]
                };
                if let Some(s) = summary {
                    ui.label(
                        RichText::new(format!(
                            "pen {:.1}/{:.1} cm · skate {:.1} mm",
                            s.human_penetration_max_m * 100.0,
                            s.robot_penetration_max_m * 100.0,
                            s.human_skate_m * 1000.0
                        ))
                        .small()
                        .weak(),
                    );
                }
                if let Some(e) = &self.doc.load_errors[i] {
                    ui.label(RichText::new(e).small().color(Color32::RED));
                }
                if !c.notes.is_empty() {
                    ui.label(RichText::new(format!("“{}”", c.notes)).small().italics());
                }
                ui.separator();
            }
        });
        if let Some(i) = open {
            self.open_clip(i);
        }
    }

    fn video_panel(&mut self, ui: &mut egui::Ui) {
        let Some(clip) = self.clip().cloned() else {
            ui.label("no clip");
            return;
        };
        ui.horizontal_wrapped(|ui| {
            let o = &mut self.overlays;
            ui.checkbox(&mut o.mask, "mask");
            ui.checkbox(&mut o.keypoints, "2D keypoints");
            ui.checkbox(&mut o.solution, "solution joints");
            ui.checkbox(&mut o.band, "contact band");
            ui.checkbox(&mut o.depth_edges, "depth edges");
            ui.checkbox(&mut o.terrain, "terrain");
        });
        let t = self.playhead.min(clip.meta.frames.saturating_sub(1));
        let ctx = ui.ctx().clone();
        let tex = match self.cache.frames.get(&ctx, &clip, t) {
            Some(t) => t,
            None => {
                if self
                    .cache
                    .depth_tex
                    .as_ref()
                    .is_none_or(|(k, _)| *k != (self.current, t))
                {
                    let img = video::depth_image(&clip, t);
                    self.cache.depth_tex = Some((
                        (self.current, t),
                        ctx.load_texture("depth", img, egui::TextureOptions::NEAREST),
                    ));
                }
                match &self.cache.depth_tex {
                    Some((_, h)) => h.clone(),
                    None => return,
                }
            }
        };
        let [iw, ih] = clip.meta.image_size;
        let aspect = iw.max(1) as f32 / ih.max(1) as f32;
        let avail = ui.available_size();
        let w = avail.x.min(avail.y * aspect).max(50.0);
        let size = egui::vec2(w, w / aspect);
        let (rect, resp) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
        resp.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Image, true, "video frame"));
        self.hooks.video_rect = Some(rect);
        let painter = ui.painter_at(rect);
        painter.image(
            tex.id(),
            rect,
            egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
            Color32::WHITE,
        );
        let pc = &self.doc.project.clips[self.current];
        let key = (
            self.current,
            t,
            self.doc.edits_version * 64 + overlay_bits(self.overlays),
        );
        if self
            .cache
            .overlay_tex
            .as_ref()
            .is_none_or(|(k, _)| *k != key)
        {
            let img = video::overlay_image(
                &clip,
                t,
                self.overlays,
                &pc.settings.contacts,
                &pc.edits.band,
            );
            self.cache.overlay_tex = Some((
                key,
                ctx.load_texture("overlay", img, egui::TextureOptions::NEAREST),
            ));
        }
        if let Some((_, h)) = &self.cache.overlay_tex {
            painter.image(
                h.id(),
                rect,
                egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                Color32::WHITE,
            );
        }
        let prims = self.primitives();
        video::paint_vectors(
            &painter,
            rect,
            &clip,
            t,
            self.overlays,
            self.live.state.as_deref(),
            prims.as_deref(),
        );
        self.frame_readout(ui, t);
        if matches!(self.tool, Tool::Paint | Tool::Erase) {
            self.brush(&painter, &resp, rect, &clip, t);
        }
    }

    /// The brush on the video: its disc under the pointer; a click or a drag paints (or
    /// erases) the contact band of frame `t`, a drag as one undo step.
    fn brush(
        &mut self,
        painter: &egui::Painter,
        resp: &egui::Response,
        rect: egui::Rect,
        clip: &Clip,
        t: usize,
    ) {
        if let Some(p) = resp.hover_pos() {
            let r = self.brush_radius_px / clip.meta.depth_w() as f32 * rect.width();
            painter.circle_stroke(p, r, egui::Stroke::new(1.0, Color32::WHITE));
        }
        if resp.drag_started() {
            self.begin_drag();
            self.brush_last = None;
        }
        if (resp.dragged() || resp.clicked())
            && let Some(p) = resp.interact_pointer_pos()
        {
            let [u, v] = video::screen_to_depth_px(clip, rect, p);
            // A continuous stroke: discs half a radius apart from the last position,
            // however far the pointer moved between two frames.
            let r = self.brush_radius_px.max(0.5);
            let centres: Vec<[f32; 2]> = match self.brush_last.filter(|_| resp.dragged()) {
                Some([u0, v0]) => {
                    let d = ((u - u0).powi(2) + (v - v0).powi(2)).sqrt();
                    let n = (d / (0.5 * r)).ceil().max(1.0) as usize;
                    (1..=n)
                        .map(|k| {
                            let f = k as f32 / n as f32;
                            [u0 + (u - u0) * f, v0 + (v - v0) * f]
                        })
                        .collect()
                }
                None => vec![[u, v]],
            };
            self.brush_last = resp.dragged().then_some([u, v]);
            let mut c = self.doc.project.clips[self.current].clone();
            for [u, v] in centres {
                c.edits.band.push(
                    t,
                    BandStroke {
                        u,
                        v,
                        radius_px: self.brush_radius_px,
                        add: self.tool == Tool::Paint,
                    },
                );
            }
            let label = if self.tool == Tool::Paint {
                "paint contact band"
            } else {
                "erase contact band"
            };
            // During a drag the strokes accumulate; the step is recorded on release.
            self.change_clip(label, c, resp.clicked());
        }
        if resp.drag_stopped() {
            self.brush_last = None;
        }
        if resp.drag_stopped()
            && let Some(before) = self.drag_before.take()
        {
            let after = self.doc.project.clips[self.current].clone();
            let label = if self.tool == Tool::Paint {
                "paint contact band"
            } else {
                "erase contact band"
            };
            self.doc.history.push(Step {
                clip: self.current,
                label: label.into(),
                before,
                after,
            });
        }
    }

    /// What the playhead's frame holds: contact states, the quality strips' values.
    fn frame_readout(&self, ui: &mut egui::Ui, t: usize) {
        ui.add_space(6.0);
        egui::Grid::new("frame readout")
            .num_columns(2)
            .striped(true)
            .show(ui, |ui| {
                if let Some(c) = self.live.contacts.as_ref().and_then(|c| c.state.get(t)) {
                    let names = ["L foot", "R foot", "L hand", "R hand"];
                    let on: Vec<&str> = names
                        .iter()
                        .zip(c)
                        .filter(|(_, b)| **b)
                        .map(|(n, _)| *n)
                        .collect();
                    ui.label("in contact");
                    ui.label(if on.is_empty() {
                        "—".to_string()
                    } else {
                        on.join(", ")
                    });
                    ui.end_row();
                    ui.label("contact pairs");
                    ui.label(
                        self.live
                            .contacts
                            .as_ref()
                            .and_then(|c| c.pairs.get(t))
                            .map_or(0, Vec::len)
                            .to_string(),
                    );
                    ui.end_row();
                }
                if let Some(s) = &self.live.strips {
                    let mm =
                        |v: Option<&f64>| v.map_or("—".into(), |v| format!("{:.1} mm", v * 1e3));
                    for (name, v) in [
                        ("human penetration", s.human_penetration.get(t)),
                        ("bound move", s.human_bound_move.get(t)),
                        ("foot skate", s.human_skate.get(t)),
                        ("floating feet", s.floating_feet.get(t)),
                        ("robot penetration", s.robot_penetration.get(t)),
                        ("robot skate", s.robot_skate.get(t)),
                    ] {
                        ui.label(name);
                        ui.label(mm(v));
                        ui.end_row();
                    }
                    if let Some(why) = s.bound_unmet.get(t).filter(|w| !w.is_empty()) {
                        ui.label("bound not met");
                        ui.label(why.as_str());
                        ui.end_row();
                    }
                    ui.label("joints at a limit");
                    ui.label(
                        s.joint_limit_hits
                            .get(t)
                            .map_or("—".into(), |v| format!("{v:.0}")),
                    );
                    ui.end_row();
                    ui.label("held by");
                    // One constraint a line, the first four (the panel is narrow).
                    ui.label(match s.binding.get(t) {
                        Some(b) if b.len() > 4 => {
                            format!("{}\nand {} more", b[..3].join("\n"), b.len() - 3)
                        }
                        Some(b) if !b.is_empty() => b.join("\n"),
                        Some(_) => "nothing".into(),
                        None => "—".into(),
                    });
                    ui.end_row();
                }
            });
    }

    fn viewport(&mut self, ui: &mut egui::Ui) {
        ui.horizontal_wrapped(|ui| {
            let l = &mut self.layers;
            ui.checkbox(&mut l.terrain, "terrain");
            ui.checkbox(&mut l.points, "points");
            ui.checkbox(&mut l.human, "human");
            ui.checkbox(&mut l.robot, "robot");
            ui.checkbox(&mut l.contacts, "contacts");
            ui.checkbox(&mut l.cameras, "camera path");
            ui.checkbox(&mut l.ghosts, "ghost trail");
            if ui.button("Frame").clicked() {
                self.framed = false;
            }
        });
        let (rect, resp) =
            ui.allocate_exact_size(ui.available_size(), egui::Sense::click_and_drag());
        resp.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Image, true, "3D viewport"));
        self.hooks.viewport_rect = Some(rect);
        let Some(clip) = self.clip().cloned() else {
            return;
        };
        let t = self.playhead.min(clip.meta.frames.saturating_sub(1));
        let prims = self.primitives();
        let key = (
            self.current,
            t,
            self.live.version,
            self.doc.edits_version,
            self.layers,
            self.selected_polygon,
        );
        if self.cache.geometry_key != Some(key) {
            self.cache.geometry = Arc::new(scene3d::build(
                &clip,
                &self.live,
                prims.as_deref(),
                t,
                self.layers,
                self.selected_polygon,
                &self.doc.robot_meshes,
            ));
            self.cache.geometry_key = Some(key);
            self.cache.geometry_version += 1;
            if let Some((g, at)) = self.metrics.pending_edit
                && self.live.generation == g
                && self.live.state.is_some()
                && (!self.live.alignment.is_empty()
                    || !self.live.consistency.is_empty()
                    || !self.live.retarget.is_empty())
            {
                self.metrics
                    .edit_to_update_ms
                    .push(at.elapsed().as_secs_f64() * 1e3);
                self.metrics.pending_edit = None;
            }
        }
        let aspect = f64::from(rect.width() / rect.height().max(1.0));
        if !self.framed {
            if let Some((lo, hi)) = self.action_bounds(&clip) {
                self.camera.frame_bounds(lo, hi, aspect);
                self.framed = true;
            } else if !self.preview_framed
                && self.live.frame.is_none()
                && let Some((lo, hi)) = scene3d::preview_bounds(&self.live)
            {
                // Once, on the first points: the real framing comes with the solution.
                self.camera.frame_bounds(lo, hi, aspect);
                self.preview_framed = true;
            }
        }
        let ppp = ui.ctx().pixels_per_point();
        let size_px = [
            (rect.width() * ppp).round().max(1.0) as u32,
            (rect.height() * ppp).round().max(1.0) as u32,
        ];
        let bg = ui.visuals().extreme_bg_color;
        let lin = |c: u8| (f64::from(c) / 255.0).powf(2.2);
        ui.painter().add(egui_wgpu::Callback::new_paint_callback(
            rect,
            SceneCallback {
                geometry: self.cache.geometry.clone(),
                version: self.cache.geometry_version,
                view_proj: self
                    .camera
                    .view_proj(f64::from(rect.width() / rect.height().max(1.0))),
                size_px,
                background: [lin(bg.r()), lin(bg.g()), lin(bg.b()), 1.0],
            },
        ));
        // Terrain vertex handles of the selected polygon (Select tool).
        let handle_hit = self.terrain_handles(ui, &resp, rect, prims.clone());
        if !handle_hit && self.drag_vertex.is_none() {
            self.camera.handle_input(ui, &resp, true);
            // Click to select the polygon under the pointer.
            if resp.clicked()
                && self.tool == Tool::Select
                && let (Some(p), Some(set), Some(frame)) = (
                    resp.interact_pointer_pos(),
                    prims.clone(),
                    self.live.frame.clone(),
                )
                && let Some((o, d)) = self.camera.ray(rect, p)
            {
                self.selected_polygon = pick_polygon(&frame.primitives(&set), o, d);
            }
        }
    }

    /// The selected polygon's vertex handles (Select tool): drawn, and a drag that starts
    /// on one moves that vertex (one undo step). `true` while a handle has the pointer.
    fn terrain_handles(
        &mut self,
        ui: &egui::Ui,
        resp: &egui::Response,
        rect: egui::Rect,
        prims: Option<Arc<PrimitiveSet>>,
    ) -> bool {
        let mut handle_hit = false;
        if self.tool == Tool::Select
            && let (Some(id), Some(set), Some(frame)) = (
                self.selected_polygon,
                prims.clone(),
                self.live.frame.clone(),
            )
            && let Some(poly) = set.get(id)
        {
            let ex = frame.primitives(&PrimitiveSet::clone(&set));
            if let Some(ep) = ex.get(id) {
                let pts: Vec<nalgebra::Vector3<f64>> =
                    ep.world_outline().iter().map(|p| p.coords).collect();
                // Hit-tested where the button went down: egui starts a drag only once the
                // pointer has moved, by then it may be off the handle (the drag then
                // orbited the camera instead).
                let pressed_at = ui
                    .input(|i| i.pointer.press_origin())
                    .or_else(|| resp.interact_pointer_pos());
                if resp.drag_started()
                    && let Some(p) = pressed_at
                {
                    let hit = pts.iter().enumerate().find(|(_, q)| {
                        self.camera
                            .project(rect, q)
                            .is_some_and(|s| s.distance(p) < 10.0)
                    });
                    if let Some((k, _)) = hit {
                        self.drag_vertex = Some((id, k));
                        self.begin_drag();
                    }
                }
                if let Some((_, k)) = self.drag_vertex
                    && resp.dragged()
                    && let Some(p) = resp.interact_pointer_pos()
                    && let Some((o, d)) = self.camera.ray(rect, p)
                {
                    handle_hit = true;
                    // Intersect with the polygon's plane (export frame), back to π³.
                    let n = ep.normal();
                    let denom = n.dot(&d);
                    if denom.abs() > 1e-6 {
                        let s = n.dot(&(ep.origin.coords - o)) / denom;
                        let hit_ex = o + d * s;
                        let pi3 =
                            frame.rotation.transpose() * (hit_ex / frame.scale - frame.translation);
                        let to = poly.to_plane(&nalgebra::Point3::from(pi3));
                        let mut c = self
                            .drag_before
                            .clone()
                            .unwrap_or_else(|| self.doc.project.clips[self.current].clone());
                        c.edits
                            .terrain
                            .push(PrimitiveEdit::MoveVertex { id, index: k, to });
                        self.change_clip("move terrain vertex", c, false);
                        self.cache.primitives_cache = None;
                    }
                }
                if resp.drag_stopped() && self.drag_vertex.take().is_some() {
                    handle_hit = true;
                    if let Some(before) = self.drag_before.take() {
                        let after = self.doc.project.clips[self.current].clone();
                        self.doc.history.push(Step {
                            clip: self.current,
                            label: "move terrain vertex".into(),
                            before,
                            after,
                        });
                    }
                }
                let painter = ui.painter_at(rect);
                for q in &pts {
                    if let Some(s) = self.camera.project(rect, q) {
                        painter.circle_filled(s, 5.0, Color32::from_rgb(255, 200, 60));
                        painter.circle_stroke(s, 5.0, egui::Stroke::new(1.0, Color32::BLACK));
                    }
                }
            }
        }
        handle_hit
    }

    fn inspector(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.selectable_value(&mut self.tab, Tab::Weights, "Weights");
            ui.selectable_value(&mut self.tab, Tab::Losses, "Losses");
            ui.selectable_value(&mut self.tab, Tab::Clip, "Clip");
            ui.selectable_value(&mut self.tab, Tab::Terrain, "Terrain");
        });
        ui.separator();
        // Solver status and cancel, whatever the tab.
        ui.horizontal(|ui| {
            let stage = self.live.stage.map_or("waiting", StageId::label);
            if let Some(e) = &self.live.error {
                ui.colored_label(Color32::RED, e);
            } else if let Some(ms) = self.live.done_ms {
                if self.hooks.deterministic {
                    ui.label("solved");
                } else {
                    ui.label(format!("solved in {:.1} s", ms / 1e3));
                }
            } else {
                ui.add(
                    egui::ProgressBar::new(self.live.fraction as f32)
                        .text(stage)
                        .desired_width(160.0),
                );
                if ui.button("Cancel").clicked() {
                    self.worker.cancel();
                }
            }
        });
        ui.separator();
        match self.tab {
            Tab::Weights => {
                egui::ScrollArea::vertical().show(ui, |ui| {
                    let mut s = self.doc.project.clips[self.current].settings.clone();
                    let ch = inspector::weights(ui, &mut s);
                    if ch.changed {
                        if !ch.commit {
                            self.begin_drag();
                        }
                        let mut c = self.doc.project.clips[self.current].clone();
                        c.settings = s;
                        self.change_clip("change weights", c, ch.commit);
                    } else if ch.commit
                        && let Some(before) = self.drag_before.take()
                    {
                        let after = self.doc.project.clips[self.current].clone();
                        self.doc.history.push(Step {
                            clip: self.current,
                            label: "change weights".into(),
                            before,
                            after,
                        });
                    }
                });
            }
            Tab::Losses => inspector::losses(ui, &self.live),
            Tab::Clip => self.clip_tab(ui),
            Tab::Terrain => self.terrain_tab(ui),
        }
    }

    fn clip_tab(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        let pc = self.doc.project.clips[self.current].clone();
        ui.label(format!("{} — {}", pc.name, pc.status.label()));
        ui.horizontal(|ui| {
            for (c, name) in [
                (Command::Approve, "Approve"),
                (Command::Reject, "Reject"),
                (Command::Reopen, "Reopen"),
            ] {
                if ui
                    .button(name)
                    .on_hover_text(commands::label_with_shortcut(&ctx, c))
                    .clicked()
                {
                    self.run_command(&ctx, c);
                }
            }
        });
        ui.separator();
        ui.label("Notes");
        let mut notes = pc.notes.clone();
        let r = ui.add(
            egui::TextEdit::multiline(&mut notes)
                .desired_rows(3)
                .hint_text("notes on this clip"),
        );
        if r.gained_focus() {
            self.begin_drag();
        }
        if r.changed() {
            let mut c = self.doc.project.clips[self.current].clone();
            c.notes = notes;
            self.change_clip("edit notes", c, false);
        }
        if r.lost_focus()
            && let Some(before) = self.drag_before.take()
        {
            let after = self.doc.project.clips[self.current].clone();
            self.doc.history.push(Step {
                clip: self.current,
                label: "edit notes".into(),
                before,
                after,
            });
        }
        ui.separator();
        let n = self.full_frames();
        let [mut a, mut b] = pc.edits.trim.unwrap_or([0, n]);
        ui.label("Trim (frames kept)");
        let r1 = ui.add(egui::Slider::new(&mut a, 0..=n.saturating_sub(1)).text("first frame"));
        let r2 = ui.add(egui::Slider::new(&mut b, 1..=n).text("end frame"));
        if (r1.drag_stopped()
            || r2.drag_stopped()
            || ((r1.changed() || r2.changed()) && !r1.dragged() && !r2.dragged()))
            && a < b
        {
            let mut c = self.doc.project.clips[self.current].clone();
            c.edits.trim = if a == 0 && b == n { None } else { Some([a, b]) };
            self.change_clip("trim clip", c, true);
        }
        ui.separator();
        if !self.hooks.deterministic {
            ui.label(format!(
                "UI: first frame {} ms · frame median {} ms · edit → update {} ms",
                self.metrics
                    .first_frame_ms
                    .map_or("–".into(), |v| format!("{v:.0}")),
                self.metrics
                    .median_frame_ms()
                    .map_or("–".into(), |v| format!("{v:.1}")),
                median(&self.metrics.edit_to_update_ms).map_or("–".into(), |v| format!("{v:.0}")),
            ));
        }
    }

    fn terrain_tab(&mut self, ui: &mut egui::Ui) {
        let Some(set) = self.primitives() else {
            ui.label("the scene stage is still running");
            return;
        };
        let alpha = self.live.frame.as_ref().map_or(1.0, |f| f.scale);
        ui.label("Click a polygon in 3D (Select tool) or here; drag its yellow vertices.");
        // Each polygon by kind, height and size in metres (several grounds read apart);
        // the one selected in 3D is highlighted and scrolled into view.
        let exported = self.live.frame.as_ref().map(|f| f.primitives(&set));
        let newly_selected = self.selected_polygon != self.listed_selection;
        self.listed_selection = self.selected_polygon;
        egui::ScrollArea::vertical()
            .max_height(160.0)
            .show(ui, |ui| {
                for p in &set.polygons {
                    let height = exported
                        .as_ref()
                        .and_then(|e| e.get(p.id))
                        .map_or(String::new(), |e| format!(" at {:+.2} m", e.centroid().z));
                    let label = format!(
                        "#{} {}{height} · {:.2} m²",
                        p.id.0,
                        p.kind.label(),
                        p.area() * alpha * alpha
                    );
                    let selected = self.selected_polygon == Some(p.id);
                    let r = ui.selectable_label(selected, label);
                    if selected && newly_selected {
                        r.scroll_to_me(Some(egui::Align::Center));
                    }
                    if r.clicked() {
                        self.selected_polygon = Some(p.id);
                    }
                }
            });
        let Some(id) = self.selected_polygon else {
            return;
        };
        let Some(poly) = set.get(id).cloned() else {
            return;
        };
        let step = 0.01 / alpha; // 1 cm in π³ units
        ui.horizontal(|ui| {
            if ui.button("Raise 1 cm").clicked() {
                self.push_terrain_edit(
                    "raise polygon",
                    PrimitiveEdit::Translate {
                        id,
                        offset: poly.normal() * step,
                    },
                    true,
                );
            }
            if ui.button("Lower 1 cm").clicked() {
                self.push_terrain_edit(
                    "lower polygon",
                    PrimitiveEdit::Translate {
                        id,
                        offset: -poly.normal() * step,
                    },
                    true,
                );
            }
        });
        ui.horizontal(|ui| {
            for (name, axis, sign) in [
                ("Tilt +u", poly.u, 1.0),
                ("Tilt −u", poly.u, -1.0),
                ("Tilt +v", poly.v, 1.0),
                ("Tilt −v", poly.v, -1.0),
            ] {
                if ui.button(name).clicked() {
                    self.push_terrain_edit(
                        "tilt polygon",
                        PrimitiveEdit::Rotate {
                            id,
                            axis,
                            angle: sign * 1f64.to_radians(),
                            pivot: poly.centroid(),
                        },
                        true,
                    );
                }
            }
        });
        ui.horizontal(|ui| {
            if ui.button("Extrude 40 cm").clicked() {
                self.push_terrain_edit(
                    "extrude polygon",
                    PrimitiveEdit::Extrude {
                        id,
                        depth: 0.4 / alpha,
                    },
                    true,
                );
            }
            if ui.button("Delete").clicked() {
                self.push_terrain_edit("delete polygon", PrimitiveEdit::Delete { id }, true);
                self.selected_polygon = None;
            }
            // Merge with the nearest other polygon on a near-parallel plane.
            let other = set
                .polygons
                .iter()
                .filter(|q| q.id != id && q.normal().dot(&poly.normal()) > 0.98)
                .min_by(|a, b| {
                    let da = (a.centroid() - poly.centroid()).norm();
                    let db = (b.centroid() - poly.centroid()).norm();
                    da.total_cmp(&db)
                })
                .map(|q| q.id);
            if ui
                .add_enabled(other.is_some(), egui::Button::new("Merge with nearest"))
                .clicked()
                && let Some(b) = other
            {
                self.push_terrain_edit("merge polygons", PrimitiveEdit::Merge { a: id, b }, true);
            }
            if ui.button("Add copy 50 cm over").clicked() {
                let mut q = poly.clone();
                let mut s2 = PrimitiveSet::clone(&set);
                q.id = s2.allocate_id();
                q.solid = None;
                q.origin += poly.u * (0.5 / alpha);
                self.push_terrain_edit("add polygon", PrimitiveEdit::Add { polygon: q }, true);
            }
        });
    }

    /// Whether an export is being written.
    pub fn exporting(&self) -> bool {
        self.export.is_some()
    }

    /// Opens the export dialog (where to, which clips).
    pub fn ask_export(&mut self) {
        if self.export.is_none() {
            self.export_dialog = Some(self.export_dir.display().to_string());
        }
    }

    /// The export dialog: the folder (one sub-folder per clip), the approved clips and
    /// whether each is written from the result on screen or solved first.
    fn export_window(&mut self, ctx: &egui::Context) {
        let Some(mut folder) = self.export_dialog.take() else {
            return;
        };
        let (mut go, mut cancel) = (false, false);
        let approved: Vec<(String, bool)> = self
            .approved_clips()
            .map(|(i, c)| (c.name.clone(), self.shown_result(i).is_some()))
            .collect();
        egui::Window::new("Export approved clips")
            .collapsible(false)
            .resizable(false)
            .anchor(egui::Align2::CENTER_CENTER, egui::Vec2::ZERO)
            .show(ctx, |ui| {
                ui.label("Folder (one sub-folder per clip; an existing one is replaced):");
                let r = ui.add(
                    egui::TextEdit::singleline(&mut folder)
                        .desired_width(460.0)
                        .id_salt("export folder"),
                );
                r.widget_info(|| {
                    egui::WidgetInfo::labeled(egui::Role::TextInput, true, "export folder")
                });
                ui.add_space(4.0);
                if approved.is_empty() {
                    ui.label(
                        RichText::new("No clip is approved yet (A approves the open clip).").weak(),
                    );
                }
                for (name, shown) in &approved {
                    ui.label(if *shown {
                        format!("{name}: the solution on screen, written as it is")
                    } else {
                        format!("{name}: solved first with its saved settings and edits")
                    });
                }
                ui.add_space(4.0);
                ui.horizontal(|ui| {
                    go = ui
                        .add_enabled(
                            !approved.is_empty() && !folder.trim().is_empty(),
                            egui::Button::new("Export"),
                        )
                        .clicked()
                        || (r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter)));
                    cancel = ui.button("Cancel").clicked()
                        || ui.input(|i| i.key_pressed(egui::Key::Escape));
                });
            });
        if go && !approved.is_empty() {
            self.export_dir = PathBuf::from(folder.trim());
            self.export_approved();
        } else if !cancel {
            self.export_dialog = Some(folder);
        }
    }

    fn help_window(&mut self, ctx: &egui::Context) {
        let mut open = self.show_help;
        egui::Window::new("Keyboard")
            .open(&mut open)
            .collapsible(false)
            // Wide enough for the longest help text on first open (a window sizes itself
            // from its first frame, when the grid's columns are not known yet).
            .min_width(780.0)
            .show(ctx, |ui| {
                egui::Grid::new("help").striped(true).show(ui, |ui| {
                    for c in commands::COMMANDS {
                        ui.label(
                            c.shortcut
                                .map_or(String::new(), |s| commands::shortcut_text(ctx, &s)),
                        );
                        ui.label(c.label);
                        ui.label(RichText::new(c.help).weak());
                        ui.end_row();
                    }
                });
            });
        self.show_help = open;
    }
}

fn overlay_bits(o: video::Overlays) -> u64 {
    u64::from(o.mask) | u64::from(o.band) << 1 | u64::from(o.depth_edges) << 2
}

/// The polygon a ray hits first (export frame).
fn pick_polygon(
    set: &PrimitiveSet,
    o: nalgebra::Vector3<f64>,
    d: nalgebra::Vector3<f64>,
) -> Option<PrimitiveId> {
    let mut best: Option<(f64, PrimitiveId)> = None;
    for p in &set.polygons {
        let n = p.normal();
        let denom = n.dot(&d);
        if denom.abs() < 1e-9 {
            continue;
        }
        let s = n.dot(&(p.origin.coords - o)) / denom;
        if s <= 0.0 {
            continue;
        }
        let hit = nalgebra::Point3::from(o + d * s);
        let uv = p.to_plane(&hit);
        if p.outline.contains(uv) && best.is_none_or(|(b, _)| s < b) {
            best = Some((s, p.id));
        }
    }
    best.map(|(_, id)| id)
}

impl eframe::App for StudioApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let t0 = Instant::now();
        let ctx = ui.ctx().clone();
        // In the browser the open clip may still be on its way.
        #[cfg(target_arch = "wasm32")]
        if self.clip().is_none()
            && self
                .doc
                .load_errors
                .get(self.current)
                .is_some_and(|e| e.is_none())
            && web::clip_arrived(&self.clip_dir(self.current))
        {
            self.open_clip(self.current);
        }
        self.pump(None);
        if let Some(job) = &self.export {
            if let Ok(r) = job.done.try_recv() {
                self.status = self.export_status(&r);
                self.export = None;
            } else {
                ctx.request_repaint_after(std::time::Duration::from_millis(100));
            }
        }
        if self.hooks.clear_focus {
            ctx.memory_mut(|m| {
                if let Some(id) = m.focused() {
                    m.surrender_focus(id);
                }
            });
            self.hooks.clear_focus = false;
        }
        // Shortcuts, unless a text field has the keyboard.
        if !ctx.text_edit_focused() {
            for c in commands::pressed(&ctx, ctx.egui_wants_keyboard_input()) {
                self.run_command(&ctx, c);
            }
        }
        if self.playing {
            let fps = self.clip().map_or(30.0, |c| c.meta.fps);
            self.play_accum += f64::from(ctx.input(|i| i.stable_dt)) * fps;
            let (lo, hi) = self.trim_range();
            while self.play_accum >= 1.0 {
                self.play_accum -= 1.0;
                self.playhead = if self.playhead + 1 >= hi {
                    lo
                } else {
                    self.playhead + 1
                };
            }
            ctx.request_repaint();
        }
        egui::Panel::top("top").show(ui, |ui| self.top_bar(ui));
        egui::Panel::bottom("status").show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.label(&self.status);
                if let Some(job) = &self.export
                    && let Ok(g) = job.progress.lock()
                {
                    ui.add(
                        egui::ProgressBar::new(g.0 as f32 / g.1.max(1) as f32)
                            .text(format!("exporting {} ({}/{})", g.2, g.0 + 1, g.1))
                            .desired_width(240.0),
                    );
                }
            });
        });
        egui::Panel::left("library")
            .default_size(190.0)
            .resizable(true)
            .show(ui, |ui| self.library(ui));
        egui::Panel::right("inspector")
            .default_size(330.0)
            .resizable(true)
            .show(ui, |ui| self.inspector(ui));
        let (frames, predicted, overrides, trim) = {
            let pc = &self.doc.project.clips[self.current];
            (
                self.clip().map_or(1, |c| c.meta.frames),
                self.live.contacts.clone(),
                pc.edits.parts.clone(),
                pc.edits.trim,
            )
        };
        egui::Panel::bottom("timeline")
            .resizable(false)
            .show(ui, |ui| {
                self.hooks.timeline_rect = Some(ui.max_rect());
                let actions = timeline::show(
                    ui,
                    &mut self.timeline,
                    frames,
                    self.playhead,
                    trim,
                    predicted.as_ref().map(|c| &c.state[..]),
                    &overrides,
                    self.live.strips.as_ref(),
                );
                for a in actions {
                    match a {
                        timeline::TimelineAction::Scrub(f) => self.playhead = f,
                        timeline::TimelineAction::AcceptPredicted(part) => {
                            let mut c = self.doc.project.clips[self.current].clone();
                            c.edits.parts.entries.retain(|e| e.part != part);
                            self.change_clip("accept predicted contacts", c, true);
                        }
                        timeline::TimelineAction::SetContact { part, frames, on } => {
                            let mut c = self.doc.project.clips[self.current].clone();
                            c.edits.parts.push(part, frames, on);
                            self.change_clip(
                                if on {
                                    "force contact on"
                                } else {
                                    "force contact off"
                                },
                                c,
                                true,
                            );
                        }
                    }
                }
            });
        egui::CentralPanel::default().show(ui, |ui| {
            // Video on the left (its aspect), the 3D view gets the rest of the width.
            let full = ui.available_rect_before_wrap();
            let split = full.left() + full.width() * 0.42;
            let left = egui::Rect::from_min_max(full.min, egui::pos2(split - 4.0, full.bottom()));
            let right = egui::Rect::from_min_max(egui::pos2(split + 4.0, full.top()), full.max);
            ui.scope_builder(egui::UiBuilder::new().max_rect(left), |ui| {
                self.video_panel(ui)
            });
            ui.scope_builder(egui::UiBuilder::new().max_rect(right), |ui| {
                self.viewport(ui)
            });
        });
        let clips_dir = self.clips_dir();
        if let Some(done) = self.import.show(&ctx, &clips_dir) {
            self.add_clip(&done.name, &done.dir);
            self.status = match done.warnings.first() {
                None => format!("imported {} into {}", done.name, done.dir.display()),
                Some(w) => format!(
                    "imported {} ({} warning(s); first: {w})",
                    done.name,
                    done.warnings.len()
                ),
            };
        }
        if self.show_help {
            self.help_window(&ctx);
        }
        self.export_window(&ctx);
        self.autosave();
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        if self.metrics.first_frame_ms.is_none() {
            self.metrics.first_frame_ms = self
                .metrics
                .created
                .map(|c| c.elapsed().as_secs_f64() * 1e3);
        }
        self.metrics.frame_ms.push(ms);
        if self.metrics.frame_ms.len() > 600 {
            self.metrics.frame_ms.remove(0);
        }
        #[cfg(target_arch = "wasm32")]
        web::report(self);
    }

    fn on_exit(&mut self) {
        self.save_view();
        if self.doc.dirty
            && let Some(p) = &self.doc.project_path
        {
            let _ = self.doc.project.autosave(p).map(|_| ());
        }
    }
}

/// Opens the studio window.
#[cfg(not(target_arch = "wasm32"))]
pub fn run(project: Project, project_path: Option<PathBuf>) -> anyhow::Result<()> {
    eframe::run_native(
        "MeshMimic Studio",
        native_options(),
        Box::new(move |cc| Ok(Box::new(StudioApp::new(cc, project, project_path)))),
    )
    .map_err(|e| anyhow::anyhow!("the studio window could not start: {e}"))
}

/// The studio window's options.
#[cfg(not(target_arch = "wasm32"))]
fn native_options() -> eframe::NativeOptions {
    eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("MeshMimic Studio")
            .with_inner_size([1600.0, 960.0]),
        ..Default::default()
    }
}

/// The project to open for `meshmimic studio PATHS` (a project file, or clip folders as an
/// unsaved project); no paths: the built-in demo project.
#[cfg(not(target_arch = "wasm32"))]
pub fn open_paths(paths: &[PathBuf]) -> anyhow::Result<(Project, Option<PathBuf>)> {
    let file = match paths {
        [] => {
            let dir = crate::demo::default_demo_dir()?;
            eprintln!(
                "opening the demo project in {} (written on first start)",
                dir.display()
            );
            Some(crate::demo::ensure_demo_project(&dir)?)
        }
        [p] if p.is_file() => Some(p.clone()),
        _ => None,
    };
    if let Some(p) = file {
        // A newer autosave (a crash, an unsaved session) wins, and says so.
        let r = Project::recover(&p)?;
        if let Some(w) = &r.warning {
            eprintln!("warning: {w}");
        }
        if r.from == project::LoadedFrom::Autosave {
            eprintln!("recovered unsaved changes from {}", r.path.display());
        }
        return Ok((r.project, Some(p)));
    }
    let mut project = Project::new();
    for p in paths {
        let meta = meshmimic_core::bundle::read_clip_meta(p)
            .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
        project.clips.push(ProjectClip::new(meta.name, p.clone()));
    }
    Ok((project, None))
}
