//! The demo's first start: the window opens at once on a splash screen with a progress
//! bar while the eight demo clips are generated on a thread (a minute or more on a small
//! machine), then the studio takes the same window over.

use super::StudioApp;
use eframe::egui;
use meshmimic_core::project::{Project, ProjectRobot};
use meshmimic_core::synth::SceneKind;
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, channel};

/// What the generating thread reports.
enum Progress {
    Line(String),
    Done(anyhow::Result<PathBuf>),
}

/// The splash screen, then the studio.
pub struct Launcher {
    render_state: Option<eframe::egui_wgpu::RenderState>,
    robot: Option<ProjectRobot>,
    state: State,
}

enum State {
    Preparing {
        rx: Receiver<Progress>,
        dir: PathBuf,
        lines: Vec<String>,
        /// The scenes started so far (of [`SceneKind::ALL`]).
        started: usize,
    },
    Failed(String),
    Studio(Box<StudioApp>),
}

impl Launcher {
    /// Starts writing the demo project into `dir` (clips of `options`) and shows its
    /// progress.
    pub fn new(
        cc: &eframe::CreationContext<'_>,
        dir: PathBuf,
        options: meshmimic_core::synth::SynthOptions,
        robot: Option<ProjectRobot>,
    ) -> Self {
        let (tx, rx) = channel();
        let ctx = cc.egui_ctx.clone();
        let d = dir.clone();
        std::thread::spawn(move || {
            let r = crate::demo::ensure_demo_project_with(&d, &options, &mut |line| {
                let _ = tx.send(Progress::Line(line.to_owned()));
                ctx.request_repaint();
            });
            let _ = tx.send(Progress::Done(r));
            ctx.request_repaint();
        });
        Self {
            render_state: cc.wgpu_render_state.clone(),
            robot,
            state: State::Preparing {
                rx,
                dir,
                lines: Vec::new(),
                started: 0,
            },
        }
    }

    /// The studio, once the demo is written.
    pub fn studio(&self) -> Option<&StudioApp> {
        match &self.state {
            State::Studio(app) => Some(app),
            _ => None,
        }
    }

    /// Why the demo could not be written.
    pub fn error(&self) -> Option<&str> {
        match &self.state {
            State::Failed(e) => Some(e),
            _ => None,
        }
    }

    /// Takes the thread's reports; opens the studio when the project is written.
    fn poll(&mut self, ctx: &egui::Context) {
        let State::Preparing {
            rx, lines, started, ..
        } = &mut self.state
        else {
            return;
        };
        let mut done = None;
        while let Ok(p) = rx.try_recv() {
            match p {
                Progress::Line(l) => {
                    if let Some(k) = SceneKind::ALL
                        .iter()
                        .position(|s| l.starts_with(&format!("{}:", s.name())))
                    {
                        *started = (*started).max(k + 1);
                    }
                    lines.push(l);
                }
                Progress::Done(r) => done = Some(r),
            }
        }
        match done {
            None => {}
            Some(Err(e)) => self.state = State::Failed(format!("{e:#}")),
            Some(Ok(path)) => match Project::recover(&path) {
                Err(e) => self.state = State::Failed(format!("{}: {e}", path.display())),
                Ok(r) => {
                    let mut project = r.project;
                    if self.robot.is_some() {
                        project.robot = self.robot.clone();
                    }
                    self.state = State::Studio(Box::new(StudioApp::with_context(
                        ctx,
                        self.render_state.as_ref(),
                        project,
                        Some(path),
                    )));
                }
            },
        }
    }
}

/// Opens the window on the splash screen, writes the demo project into `dir`, then runs
/// the studio on it.
pub fn run(dir: PathBuf, robot: Option<ProjectRobot>) -> anyhow::Result<()> {
    eframe::run_native(
        "MeshMimic Studio",
        super::native_options(),
        Box::new(move |cc| {
            Ok(Box::new(Launcher::new(
                cc,
                dir,
                meshmimic_core::synth::SynthOptions::default(),
                robot,
            )))
        }),
    )
    .map_err(|e| anyhow::anyhow!("the studio window could not start: {e}"))
}

impl eframe::App for Launcher {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.poll(&ctx);
        match &mut self.state {
            State::Studio(app) => app.ui(ui, frame),
            State::Failed(e) => {
                egui::CentralPanel::default().show(ui, |ui| {
                    ui.heading("The demo project could not be written");
                    ui.label(e.as_str());
                });
            }
            State::Preparing {
                dir,
                lines,
                started,
                ..
            } => {
                egui::CentralPanel::default().show(ui, |ui| {
                    ui.add_space(ui.available_height() * 0.3);
                    ui.vertical_centered(|ui| {
                        ui.heading("MeshMimic Studio");
                        ui.label(format!(
                            "First start: writing the demo project (eight synthetic clips) into {}",
                            dir.display()
                        ));
                        ui.add_space(8.0);
                        let n = SceneKind::ALL.len();
                        // A clip counts half when started, whole when the next one starts.
                        let fraction = ((*started as f32 - 0.5).max(0.0) / n as f32).min(1.0);
                        ui.add(
                            egui::ProgressBar::new(fraction)
                                .desired_width(420.0)
                                .text(format!("clip {} of {n}", (*started).max(1))),
                        );
                        ui.add_space(4.0);
                        if let Some(l) = lines.last() {
                            ui.label(egui::RichText::new(l.as_str()).weak());
                        }
                    });
                });
            }
        }
    }

    fn on_exit(&mut self) {
        if let State::Studio(app) = &mut self.state {
            app.on_exit();
        }
    }
}
