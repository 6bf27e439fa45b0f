//! "Import video…": the front-end tools' outputs → a clip bundle → a new clip of the project,
//! through the same `meshmimic_core::import` the command line runs, on a background thread.
//! The dialog says for each input what it found or what is missing before anything runs.
//! (Native only: the browser studio cannot read local folders; it says so.)

use eframe::egui;
#[cfg(not(target_arch = "wasm32"))]
use eframe::egui::{Color32, RichText};
use std::path::{Path, PathBuf};

#[cfg(not(target_arch = "wasm32"))]
use meshmimic_core::import::{ImportOptions, ImportReport, PersonChoice, import_clip};

/// A finished import: the clip's name and bundle folder.
pub struct Imported {
    pub name: String,
    pub dir: PathBuf,
    pub warnings: Vec<String>,
}

#[cfg(not(target_arch = "wasm32"))]
struct Job {
    stage: std::sync::Arc<std::sync::Mutex<String>>,
    done: std::sync::mpsc::Receiver<Result<ImportReport, String>>,
    name: String,
    dir: PathBuf,
}

/// One input as the dialog sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct Check {
    pub what: &'static str,
    /// Found (and what), or missing (and why it matters).
    pub ok: bool,
    pub text: String,
}

/// The dialog's state.
#[derive(Default)]
pub struct ImportDialog {
    pub open: bool,
    /// A `meshmimic-frontend` output folder: fills the fields below.
    pub folder: String,
    pub video: String,
    pub fps: String,
    pub pi3: String,
    pub masks: String,
    pub sam3d: String,
    pub person: String,
    pub name: String,
    /// Where the bundle is written (default: `clips/NAME` beside the project).
    pub out: String,
    pub error: Option<String>,
    #[cfg(not(target_arch = "wasm32"))]
    job: Option<Job>,
    checks: Option<(String, Vec<Check>)>,
}

fn count_files(dir: &Path, ext: &[&str]) -> usize {
    std::fs::read_dir(dir).map_or(0, |d| {
        d.flatten()
            .filter(|e| {
                e.path()
                    .extension()
                    .is_some_and(|x| ext.iter().any(|w| x.eq_ignore_ascii_case(w)))
            })
            .count()
    })
}

impl ImportDialog {
    /// Fills the inputs from a front-end output folder (`frames/`, `pi3.npz`, `masks/`,
    /// `sam3d/`, as `meshmimic-frontend` writes them).
    pub fn fill_from_folder(&mut self) {
        let dir = PathBuf::from(self.folder.trim());
        let s = |p: PathBuf| p.display().to_string();
        let video = ["video.mp4", "frames"]
            .into_iter()
            .map(|f| dir.join(f))
            .find(|p| p.exists())
            .unwrap_or_else(|| dir.join("frames"));
        self.video = s(video);
        self.pi3 = s(dir.join("pi3.npz"));
        self.masks = s(dir.join("masks"));
        self.sam3d = s(dir.join("sam3d"));
        if self.name.is_empty() {
            self.name = dir
                .file_name()
                .map_or_else(|| "imported".into(), |n| n.to_string_lossy().to_string());
        }
        self.checks = None;
    }

    /// The bundle folder this import writes.
    pub fn out_dir(&self, clips_dir: &Path) -> PathBuf {
        if self.out.trim().is_empty() {
            clips_dir.join(self.clip_name())
        } else {
            PathBuf::from(self.out.trim())
        }
    }

    fn clip_name(&self) -> String {
        let n = self.name.trim();
        if n.is_empty() {
            "imported".into()
        } else {
            n.to_string()
        }
    }

    /// What each input is, from the file system (cheap: no array is read).
    pub fn checks(&self, clips_dir: &Path) -> Vec<Check> {
        let mut out = Vec::new();
        let video = PathBuf::from(self.video.trim());
        let images = if video.is_dir() {
            count_files(&video, &["png", "jpg", "jpeg"])
        } else {
            0
        };
        out.push(Check {
            what: "video",
            ok: video.is_file() || images > 0,
            text: if video.is_file() {
                "a video file (decoded with ffmpeg)".into()
            } else if video.is_dir() {
                format!("{images} frame images")
            } else {
                "missing: a video file or a folder of frames".into()
            },
        });
        let pi3 = PathBuf::from(self.pi3.trim());
        let pi3_keys = meshmimic_core::npz::NpzReader::open(&pi3)
            .map(|r| r.keys().to_vec())
            .ok();
        out.push(Check {
            what: "π³",
            ok: pi3_keys.as_ref().is_some_and(|k| {
                k.iter().any(|x| x == "local_points") && k.iter().any(|x| x == "camera_poses")
            }),
            text: match &pi3_keys {
                Some(k) if k.iter().any(|x| x == "local_points") => {
                    format!("arrays: {}", k.join(", "))
                }
                Some(k) => format!("no local_points (keys: {})", k.join(", ")),
                None => "missing: π³'s output npz (depth, cameras)".into(),
            },
        });
        let masks = PathBuf::from(self.masks.trim());
        let n_masks = count_files(&masks, &["png"]);
        out.push(Check {
            what: "SAM2 masks",
            // Optional: without them the mesh silhouette is the mask.
            ok: true,
            text: if masks.is_dir() && n_masks > 0 {
                format!("{n_masks} mask PNGs")
            } else if masks.is_dir() {
                "a folder (per-object sub-folders?)".into()
            } else {
                "none: the person's mask will be its mesh silhouette".into()
            },
        });
        let sam3d = PathBuf::from(self.sam3d.trim());
        let n_people = count_files(&sam3d, &["npz"]);
        let faces = sam3d.join("faces.npy").is_file();
        out.push(Check {
            what: "SAM 3D Body",
            ok: n_people > 0 && faces,
            text: match (n_people, faces) {
                (0, _) => "missing: SAM 3D Body's FRAME_PERSON.npz files".into(),
                (n, true) => format!("{n} detections, faces.npy"),
                (n, false) => format!("{n} detections, but no faces.npy"),
            },
        });
        let dest = self.out_dir(clips_dir);
        let taken =
            dest.exists() && std::fs::read_dir(&dest).map_or(true, |mut d| d.next().is_some());
        out.push(Check {
            what: "writes",
            ok: !taken,
            text: if taken {
                format!("{} already exists", dest.display())
            } else {
                dest.display().to_string()
            },
        });
        out
    }

    /// Shows the dialog; returns a finished import once.
    pub fn show(&mut self, ctx: &egui::Context, clips_dir: &Path) -> Option<Imported> {
        let finished = self.poll();
        if !self.open {
            return finished;
        }
        let mut open = self.open;
        egui::Window::new("Import video")
            .open(&mut open)
            .resizable(true)
            .default_width(520.0)
            .show(ctx, |ui| self.form(ui, clips_dir));
        self.open = open && finished.is_none();
        finished
    }

    fn form(&mut self, ui: &mut egui::Ui, clips_dir: &Path) {
        #[cfg(target_arch = "wasm32")]
        {
            let _ = clips_dir;
            ui.label("Importing reads local files: use the native studio or `meshmimic import`.");
        }
        #[cfg(not(target_arch = "wasm32"))]
        {
            ui.label(
                RichText::new(
                    "The front-end tools' own outputs: π³'s arrays, SAM2's masks, SAM 3D Body's \
                     detections (meshmimic-frontend writes them all in one folder).",
                )
                .small(),
            );
            let mut changed = false;
            egui::Grid::new("import_fields")
                .num_columns(2)
                .show(ui, |ui| {
                    ui.label("front-end folder");
                    ui.horizontal(|ui| {
                        changed |= ui.text_edit_singleline(&mut self.folder).changed();
                        if ui
                            .button("fill")
                            .on_hover_text(
                                "Take frames/, pi3.npz, masks/ and sam3d/ from this folder",
                            )
                            .clicked()
                        {
                            self.fill_from_folder();
                            changed = true;
                        }
                    });
                    ui.end_row();
                    let default_out = self.out_dir(clips_dir).display().to_string();
                    for (label, field, hint) in [
                        (
                            "video or frames",
                            &mut self.video,
                            "a video file or a folder of frames",
                        ),
                        ("fps", &mut self.fps, "the video's own rate"),
                        ("π³ npz", &mut self.pi3, "pi3.npz"),
                        (
                            "SAM2 masks",
                            &mut self.masks,
                            "optional: the mesh silhouette",
                        ),
                        (
                            "SAM 3D Body",
                            &mut self.sam3d,
                            "FRAME_PERSON.npz + faces.npy",
                        ),
                        ("person", &mut self.person, "auto, or the SAM2 object id"),
                        ("clip name", &mut self.name, "imported"),
                        ("bundle folder", &mut self.out, default_out.as_str()),
                    ] {
                        ui.label(label);
                        changed |= ui
                            .add(egui::TextEdit::singleline(field).hint_text(hint))
                            .changed();
                        ui.end_row();
                    }
                });
            let key = format!(
                "{}|{}|{}|{}|{}|{}",
                self.video, self.pi3, self.masks, self.sam3d, self.name, self.out
            );
            if changed || self.checks.as_ref().is_none_or(|(k, _)| *k != key) {
                self.checks = Some((key, self.checks(clips_dir)));
            }
            ui.separator();
            let mut ready = true;
            if let Some((_, checks)) = &self.checks {
                egui::Grid::new("import_checks")
                    .num_columns(3)
                    .show(ui, |ui| {
                        for c in checks {
                            let color = if c.ok {
                                Color32::from_rgb(80, 200, 110)
                            } else {
                                Color32::from_rgb(230, 80, 80)
                            };
                            ready &= c.ok;
                            // A dot, not a glyph: the default fonts have no check marks.
                            let (rect, _) = ui
                                .allocate_exact_size(egui::vec2(12.0, 12.0), egui::Sense::hover());
                            ui.painter().circle_filled(rect.center(), 4.5, color);
                            ui.label(c.what);
                            ui.label(RichText::new(&c.text).small());
                            ui.end_row();
                        }
                    });
            }
            ui.separator();
            if let Some(job) = &self.job {
                let stage = job.stage.lock().map(|s| s.clone()).unwrap_or_default();
                ui.horizontal(|ui| {
                    ui.spinner();
                    ui.label(format!("importing: {stage}"));
                });
                ui.ctx()
                    .request_repaint_after(std::time::Duration::from_millis(100));
            } else if ui
                .add_enabled(ready, egui::Button::new("Import"))
                .on_disabled_hover_text("Fix what is marked red first")
                .clicked()
            {
                self.start(clips_dir);
            }
            if let Some(e) = &self.error {
                ui.label(RichText::new(e).color(Color32::RED));
            }
        }
    }

    /// The options the fields say, or why they cannot be used.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn options(&self) -> Result<ImportOptions, String> {
        let path = |s: &str| PathBuf::from(s.trim());
        let fps = match self.fps.trim() {
            "" => None,
            s => Some(
                s.parse::<f64>()
                    .ok()
                    .filter(|f| f.is_finite() && *f > 0.0)
                    .ok_or_else(|| format!("fps: expected a positive number, found \"{s}\""))?,
            ),
        };
        let person: PersonChoice = match self.person.trim() {
            "" => PersonChoice::Auto,
            s => s.parse()?,
        };
        Ok(ImportOptions {
            video: path(&self.video),
            fps,
            pi3: path(&self.pi3),
            masks: (!self.masks.trim().is_empty() && path(&self.masks).is_dir())
                .then(|| path(&self.masks)),
            sam3d: path(&self.sam3d),
            person,
            name: Some(self.clip_name()),
            ..Default::default()
        })
    }

    /// Starts the import on a background thread.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn start(&mut self, clips_dir: &Path) {
        self.error = None;
        let opts = match self.options() {
            Ok(o) => o,
            Err(e) => {
                self.error = Some(e);
                return;
            }
        };
        let dir = self.out_dir(clips_dir);
        let stage = std::sync::Arc::new(std::sync::Mutex::new("starting".to_string()));
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        let (stage2, dir2) = (stage.clone(), dir.clone());
        std::thread::spawn(move || {
            if let Some(parent) = dir2.parent() {
                let _ = std::fs::create_dir_all(parent);
            }
            let r = import_clip(&opts, &dir2, &mut |s, _| {
                if let Ok(mut g) = stage2.lock() {
                    *g = s.to_string();
                }
            })
            .map_err(|e| e.to_string());
            let _ = tx.send(r);
        });
        self.job = Some(Job {
            stage,
            done: rx,
            name: self.clip_name(),
            dir,
        });
    }

    /// Whether an import is running.
    pub fn busy(&self) -> bool {
        #[cfg(not(target_arch = "wasm32"))]
        {
            self.job.is_some()
        }
        #[cfg(target_arch = "wasm32")]
        {
            false
        }
    }

    fn poll(&mut self) -> Option<Imported> {
        #[cfg(not(target_arch = "wasm32"))]
        {
            let job = self.job.as_ref()?;
            match job.done.try_recv() {
                Ok(Ok(report)) => {
                    let job = self.job.take()?;
                    self.checks = None;
                    Some(Imported {
                        name: job.name,
                        dir: job.dir,
                        warnings: report.warnings,
                    })
                }
                Ok(Err(e)) => {
                    self.error = Some(e);
                    self.job = None;
                    None
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => None,
                Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                    self.error = Some("the import thread stopped without a result".into());
                    self.job = None;
                    None
                }
            }
        }
        #[cfg(target_arch = "wasm32")]
        {
            None
        }
    }
}
