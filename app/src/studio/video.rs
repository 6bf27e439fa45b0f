//! The video panel: the clip's frames, decoded ahead on a loader thread and cached as
//! textures, with toggleable overlays (person mask, contact band, depth edges, 2D
//! keypoints with skeleton, the current solution's projected joints, terrain polygons
//! projected into the frame) and the contact-band brush.

use eframe::egui::{self, Color32, ColorImage, Pos2, Rect, Stroke, TextureHandle, TextureOptions};
use meshmimic_core::bundle::Clip;
use meshmimic_core::recon::contacts::{BandEdits, ContactSettings, contact_band, depth_edge_map};
use meshmimic_core::recon::solver::State;
use meshmimic_core::scene::primitives::PrimitiveSet;
use meshmimic_core::skeleton::BODY_JOINT_PARENTS;
use nalgebra::{Matrix4, Vector3, Vector4};
use std::collections::{HashMap, HashSet};
use std::path::PathBuf;
#[cfg(not(target_arch = "wasm32"))]
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

/// Which overlays are drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Overlays {
    pub mask: bool,
    pub keypoints: bool,
    pub solution: bool,
    pub band: bool,
    pub depth_edges: bool,
    pub terrain: bool,
}

impl Default for Overlays {
    fn default() -> Self {
        Self {
            mask: true,
            keypoints: true,
            solution: true,
            band: true,
            depth_edges: false,
            terrain: true,
        }
    }
}

/// Decodes frames ahead of the playhead on its own thread (in the browser: fetched from
/// the server and decoded as they arrive); keeps the nearest ones.
pub struct FrameCache {
    clip: String,
    /// Whether the current clip has frame files at all.
    has_frames: bool,
    textures: HashMap<usize, TextureHandle>,
    pending: HashSet<usize>,
    loader: Loader,
    /// Frames that cannot be shown (missing or undecodable; shown as depth instead).
    failed: HashSet<usize>,
    /// How often each frame's load failed for a reason that may pass (a dropped fetch).
    tries: HashMap<usize, u32>,
}

/// What the video panel shows for one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameStatus {
    /// The clip's RGB frame.
    Video,
    /// Requested, not yet decoded (the depth map is shown meanwhile).
    Loading,
    /// No frame file, or one that cannot be read: the depth map is shown.
    Depth,
}

impl FrameStatus {
    pub fn label(self) -> &'static str {
        match self {
            Self::Video => "video",
            Self::Loading => "loading video",
            Self::Depth => "depth",
        }
    }
}

/// How one frame's load ended.
enum Outcome {
    Image(ColorImage),
    /// For good: the file is missing or not an image.
    Unreadable(String),
    /// Worth another try (a fetch that failed on the way).
    #[cfg_attr(
        not(target_arch = "wasm32"),
        expect(dead_code, reason = "a file read natively fails for good")
    )]
    Retry(String),
}

/// A transient failure is retried this many times in all before the frame is given up.
const MAX_TRIES: u32 = 4;
/// A frame's fetch that has not finished after this long is aborted and tried again.
#[cfg(target_arch = "wasm32")]
const FETCH_TIMEOUT_MS: i32 = 10_000;

fn decode(bytes: &[u8]) -> Result<ColorImage, String> {
    let i = image::load_from_memory(bytes).map_err(|e| format!("not a readable image: {e}"))?;
    let rgba = i.to_rgba8();
    Ok(ColorImage::from_rgba_unmultiplied(
        [rgba.width() as usize, rgba.height() as usize],
        rgba.as_raw(),
    ))
}

type Loaded = (String, usize, Outcome);

/// The loader thread: paths in, decoded images out.
#[cfg(not(target_arch = "wasm32"))]
struct Loader {
    tx: SyncSender<(String, usize, PathBuf)>,
    rx: Receiver<Loaded>,
}

#[cfg(not(target_arch = "wasm32"))]
impl Loader {
    fn new(wake: impl Fn() + Send + 'static) -> Self {
        // Bounded both ways: the cache never has more than KEEP frames outstanding, so a
        // request never waits; the loader waits when the UI has not taken its images.
        let (tx, rx_req) = sync_channel::<(String, usize, PathBuf)>(2 * KEEP);
        let (tx_img, rx) = sync_channel(2 * KEEP);
        let _ = std::thread::Builder::new()
            .name("meshmimic-frames".into())
            .spawn(move || {
                while let Ok((clip, t, path)) = rx_req.recv() {
                    let out = match std::fs::read(&path) {
                        Ok(bytes) => {
                            decode(&bytes).map_or_else(Outcome::Unreadable, Outcome::Image)
                        }
                        Err(e) => Outcome::Unreadable(format!("{}: {e}", path.display())),
                    };
                    if tx_img.send((clip, t, out)).is_err() {
                        return;
                    }
                    wake();
                }
            });
        Self { tx, rx }
    }

    fn request(&self, clip: String, t: usize, path: PathBuf) {
        let _ = self.tx.send((clip, t, path));
    }

    fn received(&self) -> Vec<Loaded> {
        self.rx.try_iter().collect()
    }
}

/// In the browser: each frame fetched (`project/<bundle path>`) and decoded when it comes.
#[cfg(target_arch = "wasm32")]
struct Loader {
    done: std::rc::Rc<std::cell::RefCell<Vec<Loaded>>>,
    wake: std::rc::Rc<dyn Fn()>,
}

#[cfg(target_arch = "wasm32")]
impl Loader {
    fn new(wake: impl Fn() + Send + 'static) -> Self {
        Self {
            done: Default::default(),
            wake: std::rc::Rc::new(wake),
        }
    }

    fn request(&self, clip: String, t: usize, path: PathBuf) {
        let done = self.done.clone();
        let wake = self.wake.clone();
        wasm_bindgen_futures::spawn_local(async move {
            let url = super::web::project_url(&path);
            let out = match super::web::fetch_bytes_within(&url, Some(FETCH_TIMEOUT_MS)).await {
                Ok(Some(bytes)) => decode(&bytes).map_or_else(
                    |e| Outcome::Unreadable(format!("{url}: {e}")),
                    Outcome::Image,
                ),
                Ok(None) => Outcome::Unreadable(format!("{url}: not found (404)")),
                Err(e) => Outcome::Retry(e),
            };
            done.borrow_mut().push((clip, t, out));
            wake();
        });
    }

    fn received(&self) -> Vec<Loaded> {
        std::mem::take(&mut *self.done.borrow_mut())
    }
}

/// Says why a frame is not shown: the browser's console, or stderr natively.
fn warn(msg: &str) {
    #[cfg(target_arch = "wasm32")]
    super::web::warn(msg);
    #[cfg(not(target_arch = "wasm32"))]
    eprintln!("meshmimic: {msg}");
}

const AHEAD: usize = 12;
const KEEP: usize = 48;

impl FrameCache {
    pub fn new(wake: impl Fn() + Send + 'static) -> Self {
        Self {
            clip: String::new(),
            has_frames: false,
            textures: HashMap::new(),
            pending: HashSet::new(),
            loader: Loader::new(wake),
            failed: HashSet::new(),
            tries: HashMap::new(),
        }
    }

    /// The texture of frame `t` (requests it and the next few when missing).
    pub fn get(&mut self, ctx: &egui::Context, clip: &Clip, t: usize) -> Option<TextureHandle> {
        if self.clip != clip.meta.name {
            self.clip = clip.meta.name.clone();
            self.textures.clear();
            self.pending.clear();
            self.failed.clear();
            self.tries.clear();
        }
        self.has_frames = clip.frames.is_some();
        for (name, f, out) in self.loader.received() {
            if name != self.clip {
                continue;
            }
            self.pending.remove(&f);
            match out {
                Outcome::Image(img) => {
                    let h = ctx.load_texture(format!("frame-{f}"), img, TextureOptions::LINEAR);
                    self.textures.insert(f, h);
                    self.tries.remove(&f);
                }
                Outcome::Unreadable(why) => {
                    warn(&format!("frame {f} of {name} is shown as depth: {why}"));
                    self.failed.insert(f);
                }
                Outcome::Retry(why) => {
                    let n = self.tries.entry(f).or_insert(0);
                    *n += 1;
                    if *n >= MAX_TRIES {
                        warn(&format!(
                            "frame {f} of {name} is shown as depth after {n} tries: {why}"
                        ));
                        self.failed.insert(f);
                    } else {
                        warn(&format!("frame {f} of {name}: {why} (trying again)"));
                    }
                }
            }
        }
        let files = clip.frames.as_ref()?;
        for f in t..(t + AHEAD).min(files.paths.len()) {
            if !self.textures.contains_key(&f)
                && !self.pending.contains(&f)
                && !self.failed.contains(&f)
                && let Some(p) = files.paths.get(f)
            {
                self.pending.insert(f);
                self.loader.request(self.clip.clone(), f, p.clone());
            }
        }
        self.textures
            .retain(|&f, _| f + KEEP / 2 >= t && f <= t + KEEP);
        self.textures.get(&t).cloned()
    }

    /// What the panel shows for frame `t` of the clip last passed to [`Self::get`].
    pub fn status(&self, t: usize) -> FrameStatus {
        if self.textures.contains_key(&t) {
            FrameStatus::Video
        } else if !self.has_frames || self.failed.contains(&t) {
            FrameStatus::Depth
        } else {
            FrameStatus::Loading
        }
    }

    /// Blocks until frame `t` is decoded (tests and screenshots).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn wait_for(&mut self, ctx: &egui::Context, clip: &Clip, t: usize) {
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while self.get(ctx, clip, t).is_none()
            && !self.failed.contains(&t)
            && clip.frames.is_some()
            && std::time::Instant::now() < deadline
        {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }
}

/// The overlay image (mask, band, depth edges) of one frame, at depth resolution.
pub fn overlay_image(
    clip: &Clip,
    t: usize,
    overlays: Overlays,
    settings: &ContactSettings,
    band: &BandEdits,
) -> ColorImage {
    let (w, h) = (clip.meta.depth_w(), clip.meta.depth_h());
    let n = w * h;
    let mut px = vec![Color32::TRANSPARENT; n];
    if overlays.mask
        && let Some(m) = clip.masks.person.get(t * n..(t + 1) * n)
    {
        for (p, &v) in px.iter_mut().zip(m) {
            if v != 0 {
                *p = Color32::from_rgba_unmultiplied(70, 130, 255, 80);
            }
        }
    }
    if overlays.depth_edges
        && let Some(d) = clip.scene.depth.get(t * n..(t + 1) * n)
    {
        for (p, e) in px
            .iter_mut()
            .zip(depth_edge_map(d, w, h, settings.edge_relative_jump))
        {
            if e {
                *p = Color32::from_rgba_unmultiplied(255, 255, 255, 150);
            }
        }
    }
    if overlays.band {
        let b = contact_band(&clip.meta, &clip.scene, &clip.masks, t, settings, band);
        for (p, on) in px.iter_mut().zip(b) {
            if on {
                *p = Color32::from_rgba_unmultiplied(255, 215, 0, 200);
            }
        }
    }
    ColorImage::new([w, h], px)
}

/// A depth frame as a grey image (shown when the clip has no RGB frames).
pub fn depth_image(clip: &Clip, t: usize) -> ColorImage {
    let (w, h) = (clip.meta.depth_w(), clip.meta.depth_h());
    let n = w * h;
    let d = clip.scene.depth.get(t * n..(t + 1) * n).unwrap_or(&[]);
    let valid: Vec<f32> = d
        .iter()
        .copied()
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    let (lo, hi) = valid
        .iter()
        .fold((f32::INFINITY, 0f32), |(a, b), &v| (a.min(v), b.max(v)));
    let px = (0..n)
        .map(|i| {
            let v = d.get(i).copied().unwrap_or(0.0);
            if v.is_finite() && v > 0.0 && hi > lo {
                let g = (255.0 * (1.0 - (v - lo) / (hi - lo))) as u8;
                Color32::from_gray(g)
            } else {
                Color32::BLACK
            }
        })
        .collect();
    ColorImage::new([w, h], px)
}

/// Camera-from-world (π³ units) of frame `t`.
fn camera_from_world(clip: &Clip, t: usize) -> Option<Matrix4<f64>> {
    let m = clip.scene.world_from_camera.get(t)?;
    let w = Matrix4::from_fn(|r, c| m[r][c]);
    w.try_inverse()
}

/// Projects a camera-frame point to depth-resolution pixels.
fn project_depth_px(clip: &Clip, p: &Vector3<f64>) -> Option<[f64; 2]> {
    if p.z <= 1e-6 {
        return None;
    }
    let k = clip.scene.intrinsics;
    Some([k[0][0] * p.x / p.z + k[0][2], k[1][1] * p.y / p.z + k[1][2]])
}

/// Maps depth-resolution pixels (centres at integers) into the panel's image rect.
pub fn depth_px_to_screen(clip: &Clip, rect: Rect, uv: [f64; 2]) -> Pos2 {
    let (w, h) = (clip.meta.depth_w() as f32, clip.meta.depth_h() as f32);
    egui::pos2(
        rect.left() + (uv[0] as f32 + 0.5) / w * rect.width(),
        rect.top() + (uv[1] as f32 + 0.5) / h * rect.height(),
    )
}

/// The inverse: a screen point to depth pixels.
pub fn screen_to_depth_px(clip: &Clip, rect: Rect, p: Pos2) -> [f32; 2] {
    let (w, h) = (clip.meta.depth_w() as f32, clip.meta.depth_h() as f32);
    [
        (p.x - rect.left()) / rect.width() * w - 0.5,
        (p.y - rect.top()) / rect.height() * h - 0.5,
    ]
}

/// Keypoints (image pixels) into the rect.
fn image_px_to_screen(clip: &Clip, rect: Rect, u: f32, v: f32) -> Pos2 {
    let [iw, ih] = clip.meta.image_size;
    egui::pos2(
        rect.left() + u / iw.max(1) as f32 * rect.width(),
        rect.top() + v / ih.max(1) as f32 * rect.height(),
    )
}

/// Vector overlays: keypoints and skeleton, solution joints, terrain polygons.
pub fn paint_vectors(
    painter: &egui::Painter,
    rect: Rect,
    clip: &Clip,
    t: usize,
    overlays: Overlays,
    state: Option<&State>,
    primitives: Option<&PrimitiveSet>,
) {
    if overlays.terrain
        && let (Some(set), Some(cam)) = (primitives, camera_from_world(clip, t))
    {
        for poly in &set.polygons {
            let pts: Vec<Pos2> = poly
                .world_outline()
                .iter()
                .filter_map(|p| {
                    let c = cam * Vector4::new(p.x, p.y, p.z, 1.0);
                    project_depth_px(clip, &c.xyz()).map(|uv| depth_px_to_screen(clip, rect, uv))
                })
                .collect();
            if pts.len() >= 2 {
                let mut closed = pts.clone();
                closed.push(pts[0]);
                painter.add(egui::Shape::line(
                    closed,
                    Stroke::new(1.5, Color32::from_rgb(120, 230, 140)),
                ));
            }
        }
    }
    let kjoints = &clip.meta.keypoint_joints;
    let k = kjoints.len();
    if overlays.keypoints && k > 0 {
        let kp = clip
            .human
            .keypoints_2d
            .get(t * k * 3..(t + 1) * k * 3)
            .unwrap_or(&[]);
        let pos: Vec<Option<Pos2>> = (0..k)
            .map(|i| {
                let c = kp.get(i * 3 + 2).copied().unwrap_or(0.0);
                (c > 0.2).then(|| image_px_to_screen(clip, rect, kp[i * 3], kp[i * 3 + 1]))
            })
            .collect();
        // Skeleton between keypoints whose joints are parent and child.
        for (i, ji) in kjoints.iter().enumerate() {
            if let Some(Some(parent)) = BODY_JOINT_PARENTS.get(*ji)
                && let Some(pi) = kjoints.iter().position(|j| j == parent)
                && let (Some(a), Some(b)) = (pos[i], pos[pi])
            {
                painter.line_segment([a, b], Stroke::new(1.5, Color32::from_rgb(255, 120, 40)));
            }
        }
        for p in pos.iter().flatten() {
            painter.circle_filled(*p, 2.5, Color32::from_rgb(255, 120, 40));
        }
    }
    if overlays.solution
        && let Some(s) = state
        && let Some(d) = s.delta.get(t)
    {
        // Camera-frame joints of the solution: the bundle's joints plus δ_t.
        let nj = clip.meta.joint_names.len();
        let j = clip
            .human
            .joints
            .get(t * nj * 3..(t + 1) * nj * 3)
            .unwrap_or(&[]);
        let pts: Vec<Option<Pos2>> = (0..nj.min(BODY_JOINT_PARENTS.len()))
            .map(|i| {
                let p = Vector3::new(
                    f64::from(j[i * 3]),
                    f64::from(j[i * 3 + 1]),
                    f64::from(j[i * 3 + 2]),
                ) + d;
                project_depth_px(clip, &p).map(|uv| depth_px_to_screen(clip, rect, uv))
            })
            .collect();
        for (i, parent) in BODY_JOINT_PARENTS.iter().enumerate() {
            if let (Some(pa), Some(Some(a))) = (parent, pts.get(i))
                && let Some(Some(b)) = pts.get(*pa)
            {
                painter.line_segment([*a, *b], Stroke::new(2.0, Color32::from_rgb(80, 220, 255)));
            }
        }
    }
}
