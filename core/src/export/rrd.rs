//! `recording.rrd`: the run for the rerun viewer (rerun SDK 0.36), DESIGN.md's export
//! folder, and the same data streamed live to a viewer (`meshmimic run --rerun`).
//!
//! It holds the same [`Recording`] as `recording.mcap`, plus the solvers' per-iteration
//! losses. Everything is in the export frame (z up, metres; `world` is logged as
//! right-handed z-up). Timelines:
//!
//! | timeline | kind | what |
//! |---|---|---|
//! | `frame` | sequence | the clip's frame index `t` |
//! | `time` | duration | `t / fps` seconds |
//! | `iteration` | sequence | a solver's iteration number (1, 2, …, as in report.json's histories) |
//!
//! | entity | archetype | rows |
//! |---|---|---|
//! | `world` | ViewCoordinates (z up) | static |
//! | `world/terrain` | Mesh3D (positions, normals, triangles) | static |
//! | `world/terrain/outlines` | LineStrips3D: the mesh's boundary edges (the polygons' outlines) | static |
//! | `world/scene_points` | Points3D | static |
//! | `world/camera_path` | LineStrips3D: the camera centres in frame order | static |
//! | `world/camera` | Transform3D `world` → camera (OpenCV axes) | 1 per frame |
//! | `world/camera/image` | Pinhole (static, RDF) + EncodedImage | 1 per frame that has an image file |
//! | `world/human` | Mesh3D: triangles static, vertex positions | 1 per frame |
//! | `world/robot/capsules`, `…/spheres`, `…/boxes` | Capsules3D / Ellipsoids3D / Boxes3D, link geometry in `world` | 1 per frame (for the shapes the robot has) |
//! | `world/robot/skeleton` | LineStrips3D: parent → child body origins | 1 per frame |
//! | `contacts/<part>` | Scalars: 1 in contact, 0 not (`left_foot`, `right_foot`, `left_hand`, `right_hand`) | 1 per frame |
//! | `contacts/events` | TextLog: a contact band starts / ends | 1 per band start and end |
//! | `loss/alignment/<term>`, `loss/consistency/<term>` | Scalars on `iteration` (terms [`LOSS_TERMS`]) | 1 per iteration |
//! | `solver/alignment/alpha`, `solver/consistency/alpha` | Scalars on `iteration`: the scale α | 1 per iteration |
//! | `retarget/laplacian`, `retarget/slack`, `retarget/iterations` | Scalars: per-frame retarget energy | 1 per frame |
//!
//! Per-frame rows carry both `frame` and `time`; iteration rows carry `iteration` only.
//! The file is written to `PATH.partial` and renamed, so a failed write never leaves a
//! half-written `PATH`. Rerun stamps every row with a time-based id, so two files of the
//! same run are equal in content but not byte for byte.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Duration;

use nalgebra::{Isometry3, Point3};
use rerun::{AsComponents, RecordingStream, RecordingStreamBuilder};
use serde::Serialize;

use super::mcap::{CONTACT_PARTS, LinkShape, McapError, Pose, Recording, contact_bands, validate};
use super::recording::read_frame_image;
use crate::mesh::TriangleMesh;
use crate::recon::solver::{Snapshot, Stage};

/// The rerun application id of every recording this writes.
pub const APPLICATION_ID: &str = "meshmimic";
/// The frame-index timeline.
pub const FRAME: &str = "frame";
/// The `t / fps` seconds timeline.
pub const TIME: &str = "time";
/// The solver-iteration timeline.
pub const ITERATION: &str = "iteration";
/// The loss terms logged per iteration, as `report.json`'s `losses` names them.
pub const LOSS_TERMS: [&str; 8] = [
    "j2d",
    "depth",
    "contact",
    "penetration",
    "smooth",
    "foot_snap",
    "still",
    "total",
];
/// The default URL of a rerun viewer's gRPC proxy (the viewer's own default).
pub const DEFAULT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// What was written (or streamed).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RrdSummary {
    pub path: PathBuf,
    pub bytes: u64,
    /// Entity path → rows logged (a static row counts 1).
    pub entities: BTreeMap<String, u64>,
    /// The timelines the rows use.
    pub timelines: Vec<String>,
}

/// Errors writing `recording.rrd` or streaming to a viewer.
#[derive(Debug, thiserror::Error)]
pub enum RrdError {
    /// The recording is inconsistent (the same checks as `recording.mcap`'s), or one of
    /// its files (a frame image, the output) cannot be read or written: the same errors
    /// as `recording.mcap`'s.
    #[error("recording: {0}")]
    Recording(#[from] McapError),
    #[error("rerun SDK ({op}): {source}")]
    Stream {
        op: &'static str,
        #[source]
        source: rerun::RecordingStreamError,
    },
    #[error("rerun SDK: cannot log {entity}: {source}")]
    Log {
        entity: String,
        #[source]
        source: rerun::RecordingStreamError,
    },
    #[error("rerun SDK: flushing: {message}: {what}")]
    Flush { what: String, message: String },
    #[error("not a rerun gRPC proxy URL (rerun+http://HOST:PORT/proxy): {source}: {url}")]
    BadUrl {
        url: String,
        #[source]
        source: rerun::RecordingStreamError,
    },
    #[error("no rerun viewer answered at {url} within {timeout_s} s ({message})")]
    NoViewer {
        url: String,
        timeout_s: f64,
        message: String,
    },
}

/// Logs rows into a stream and counts them per entity.
struct Logger<'a> {
    stream: &'a RecordingStream,
    rows: BTreeMap<String, u64>,
    timelines: BTreeSet<&'static str>,
    fps: f64,
}

impl<'a> Logger<'a> {
    fn new(stream: &'a RecordingStream, fps: f64) -> Self {
        Logger {
            stream,
            rows: BTreeMap::new(),
            timelines: BTreeSet::new(),
            fps,
        }
    }

    fn put(
        &mut self,
        entity: &str,
        what: &(impl AsComponents + ?Sized),
        is_static: bool,
    ) -> Result<(), RrdError> {
        let r = if is_static {
            self.stream.log_static(entity, what)
        } else {
            self.stream.log(entity, what)
        };
        r.map_err(|source| RrdError::Log {
            entity: entity.to_string(),
            source,
        })?;
        *self.rows.entry(entity.to_string()).or_insert(0) += 1;
        Ok(())
    }

    fn log(&mut self, entity: &str, what: &(impl AsComponents + ?Sized)) -> Result<(), RrdError> {
        self.put(entity, what, false)
    }

    fn log_static(
        &mut self,
        entity: &str,
        what: &(impl AsComponents + ?Sized),
    ) -> Result<(), RrdError> {
        self.put(entity, what, true)
    }

    fn at_frame(&mut self, t: usize) {
        self.stream.reset_time();
        self.stream.set_time_sequence(FRAME, t as i64);
        self.stream.set_duration_secs(TIME, t as f64 / self.fps);
        self.timelines.insert(FRAME);
        self.timelines.insert(TIME);
    }

    fn at_iteration(&mut self, i: usize) {
        self.stream.reset_time();
        self.stream.set_time_sequence(ITERATION, i as i64);
        self.timelines.insert(ITERATION);
    }

    fn summary(self, path: PathBuf, bytes: u64) -> RrdSummary {
        self.stream.reset_time();
        RrdSummary {
            path,
            bytes,
            entities: self.rows,
            timelines: self.timelines.iter().map(|s| s.to_string()).collect(),
        }
    }
}

fn stage_name(stage: Stage) -> &'static str {
    match stage {
        Stage::Alignment => "alignment",
        Stage::Consistency => "consistency",
    }
}

fn loss_values(s: &Snapshot) -> [f64; 8] {
    let l = &s.losses;
    [
        l.j2d,
        l.depth,
        l.contact,
        l.penetration,
        l.smooth,
        l.foot_snap,
        l.still,
        l.total,
    ]
}

fn log_iteration_rows(log: &mut Logger, stage: Stage, s: &Snapshot) -> Result<(), RrdError> {
    let name = stage_name(stage);
    log.at_iteration(s.iteration);
    for (term, v) in LOSS_TERMS.iter().zip(loss_values(s)) {
        log.log(&format!("loss/{name}/{term}"), &rerun::Scalars::single(v))?;
    }
    log.log(
        &format!("solver/{name}/alpha"),
        &rerun::Scalars::single(s.alpha),
    )?;
    Ok(())
}

fn f32x3(p: &Point3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

fn quat_xyzw(iso: &Isometry3<f64>) -> rerun::Quaternion {
    let q = iso.rotation.quaternion();
    rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32])
}

fn rgba(r: u8, g: u8, b: u8, a: u8) -> rerun::Rgba32 {
    rerun::Rgba32::from_unmultiplied_rgba(r, g, b, a)
}

/// The mesh's vertex normals as the SDK takes them.
fn vertex_normals(mesh: &TriangleMesh) -> Vec<[f32; 3]> {
    crate::mesh::vertex_normals(&mesh.vertices, &mesh.faces, 0)
        .iter()
        .map(|u| [u.x as f32, u.y as f32, u.z as f32])
        .collect()
}

/// The mesh's boundary edges (used by exactly one triangle): the outlines of the terrain
/// polygons where they are not shared with a neighbour.
fn boundary_edges(mesh: &TriangleMesh) -> Vec<[u32; 2]> {
    let mut count: BTreeMap<(u32, u32), (u32, [u32; 2])> = BTreeMap::new();
    for f in &mesh.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            let e = count.entry((a.min(b), a.max(b))).or_insert((0, [a, b]));
            e.0 += 1;
        }
    }
    count
        .into_values()
        .filter(|(n, _)| *n == 1)
        .map(|(_, e)| e)
        .collect()
}

fn log_statics(log: &mut Logger, rec: &Recording) -> Result<(), RrdError> {
    log.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
    let terrain = &rec.terrain;
    if !terrain.faces.is_empty() {
        log.log_static(
            "world/terrain",
            &rerun::Mesh3D::new(terrain.vertices.iter().map(f32x3))
                .with_vertex_normals(vertex_normals(terrain))
                .with_triangle_indices(terrain.faces.iter().copied())
                .with_albedo_factor(rgba(158, 153, 143, 255)),
        )?;
        let outline: Vec<[[f32; 3]; 2]> = boundary_edges(terrain)
            .iter()
            .map(|e| e.map(|i| f32x3(&terrain.vertices[i as usize])))
            .collect();
        log.log_static(
            "world/terrain/outlines",
            &rerun::LineStrips3D::new(outline)
                .with_radii([rerun::Radius::new_ui_points(1.0)])
                .with_colors([rgba(40, 40, 46, 255)]),
        )?;
    }
    if !rec.scene_points.is_empty() {
        log.log_static(
            "world/scene_points",
            &rerun::Points3D::new(rec.scene_points.iter().copied())
                .with_radii([rerun::Radius::new_ui_points(2.0)])
                .with_colors([rgba(120, 160, 120, 255)]),
        )?;
    }
    if !rec.cameras.is_empty() {
        let path: Vec<[f32; 3]> = rec
            .cameras
            .iter()
            .map(|c| c.pose.position.map(|v| v as f32))
            .collect();
        log.log_static(
            "world/camera_path",
            &rerun::LineStrips3D::new([path]).with_colors([rgba(230, 160, 40, 255)]),
        )?;
        if let Some(k) = &rec.intrinsics {
            log.log_static(
                "world/camera/image",
                &rerun::Pinhole::from_focal_length_and_resolution(
                    [k.focal[0] as f32, k.focal[1] as f32],
                    [k.resolution[0] as f32, k.resolution[1] as f32],
                )
                .with_principal_point([k.principal[0] as f32, k.principal[1] as f32])
                .with_camera_xyz(rerun::components::ViewCoordinates::RDF)
                .with_image_plane_distance(0.3),
            )?;
        }
    }
    if let Some(h) = &rec.human {
        log.log_static(
            "world/human",
            &rerun::Mesh3D::update_fields()
                .with_triangle_indices(h.faces.iter().copied())
                .with_albedo_factor(rgba(230, 171, 133, 217)),
        )?;
    }
    Ok(())
}

/// The world poses of a robot's link geometry in frame `t`, by shape.
struct RobotFrame {
    capsules: (Vec<f32>, Vec<f32>, Vec<[f32; 3]>, Vec<rerun::Quaternion>),
    spheres: (Vec<[f32; 3]>, Vec<f32>),
    boxes: (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<rerun::Quaternion>),
    skeleton: Vec<[[f32; 3]; 2]>,
}

fn robot_frame(r: &super::mcap::RobotTrack, poses: &[Pose]) -> RobotFrame {
    let body: Vec<Isometry3<f64>> = poses.iter().map(Pose::to_isometry).collect();
    let mut f = RobotFrame {
        capsules: Default::default(),
        spheres: Default::default(),
        boxes: Default::default(),
        skeleton: Vec::new(),
    };
    for g in &r.geoms {
        let w = body[g.body] * g.pose.to_isometry();
        match g.shape {
            LinkShape::Sphere { radius } => {
                f.spheres.0.push(f32x3(&Point3::from(w.translation.vector)));
                f.spheres.1.push(radius as f32);
            }
            LinkShape::Capsule { radius, length } => {
                // Rerun's capsule runs from its origin along +z; ours is centred.
                let start = w * Point3::new(0.0, 0.0, -length / 2.0);
                f.capsules.0.push(length as f32);
                f.capsules.1.push(radius as f32);
                f.capsules.2.push(f32x3(&start));
                f.capsules.3.push(quat_xyzw(&w));
            }
            LinkShape::Box { size } => {
                f.boxes.0.push(f32x3(&Point3::from(w.translation.vector)));
                f.boxes.1.push(size.map(|v| v as f32));
                f.boxes.2.push(quat_xyzw(&w));
            }
        }
    }
    for (i, p) in r.parents.iter().enumerate() {
        if let Some(p) = *p {
            let a = Point3::from(body[p].translation.vector);
            let b = Point3::from(body[i].translation.vector);
            f.skeleton.push([f32x3(&a), f32x3(&b)]);
        }
    }
    f
}

fn log_frames(log: &mut Logger, rec: &Recording) -> Result<(), RrdError> {
    let robot_color = rgba(77, 140, 230, 255);
    let bands = contact_bands(&rec.contacts);
    for t in 0..rec.frames {
        log.at_frame(t);
        if let Some(c) = rec.cameras.get(t) {
            let iso = c.pose.to_isometry();
            log.log(
                "world/camera",
                &rerun::Transform3D::from_translation_rotation(
                    c.pose.position.map(|v| v as f32),
                    quat_xyzw(&iso),
                ),
            )?;
            if let Some(path) = &c.image {
                let (bytes, format) = read_frame_image(t, path).map_err(McapError::from)?;
                let media = match format {
                    "png" => rerun::MediaType::png(),
                    _ => rerun::MediaType::jpeg(),
                };
                let img = rerun::EncodedImage::new(bytes).with_media_type(media);
                log.log("world/camera/image", &img)?;
            }
        }
        if let Some(h) = &rec.human {
            log.log(
                "world/human",
                &rerun::Mesh3D::update_fields()
                    .with_vertex_positions(h.vertices[t].iter().copied()),
            )?;
        }
        if let Some(r) = &rec.robot {
            let f = robot_frame(r, &r.poses[t]);
            if !f.capsules.0.is_empty() {
                let (lengths, radii, starts, quats) = f.capsules;
                log.log(
                    "world/robot/capsules",
                    &rerun::Capsules3D::from_lengths_and_radii(lengths, radii)
                        .with_translations(starts)
                        .with_quaternions(quats)
                        .with_colors([robot_color]),
                )?;
            }
            if !f.spheres.0.is_empty() {
                let (centers, radii) = f.spheres;
                log.log(
                    "world/robot/spheres",
                    &rerun::Ellipsoids3D::from_centers_and_radii(centers, radii)
                        .with_colors([robot_color])
                        .with_fill_mode(rerun::FillMode::Solid),
                )?;
            }
            if !f.boxes.0.is_empty() {
                let (centers, sizes, quats) = f.boxes;
                log.log(
                    "world/robot/boxes",
                    &rerun::Boxes3D::from_centers_and_sizes(centers, sizes)
                        .with_quaternions(quats)
                        .with_colors([robot_color])
                        .with_fill_mode(rerun::FillMode::Solid),
                )?;
            }
            log.log(
                "world/robot/skeleton",
                &rerun::LineStrips3D::new(f.skeleton).with_colors([rgba(26, 26, 31, 255)]),
            )?;
        }
        if let Some(state) = rec.contacts.get(t) {
            for (part, on) in CONTACT_PARTS.iter().zip(state) {
                log.log(
                    &format!("contacts/{part}"),
                    &rerun::Scalars::single(if *on { 1.0 } else { 0.0 }),
                )?;
            }
            for b in bands.iter().filter(|b| b.start == t || b.end == t) {
                let part = CONTACT_PARTS[b.part];
                let text = |what: &str| {
                    format!(
                        "{part} contact {what} (frames {}..={}, {:.3}-{:.3} s)",
                        b.start,
                        b.end,
                        b.start as f64 / rec.fps,
                        b.end as f64 / rec.fps
                    )
                };
                if b.start == t {
                    log.log("contacts/events", &rerun::TextLog::new(text("starts")))?;
                }
                if b.end == t {
                    log.log("contacts/events", &rerun::TextLog::new(text("ends")))?;
                }
            }
        }
        if let Some(e) = rec.retarget.get(t) {
            log.log("retarget/laplacian", &rerun::Scalars::single(e.laplacian))?;
            log.log("retarget/slack", &rerun::Scalars::single(e.slack))?;
            log.log(
                "retarget/iterations",
                &rerun::Scalars::single(e.iterations as f64),
            )?;
        }
    }
    Ok(())
}

fn log_losses(log: &mut Logger, rec: &Recording) -> Result<(), RrdError> {
    for s in &rec.alignment {
        log_iteration_rows(log, Stage::Alignment, s)?;
    }
    for s in &rec.consistency {
        log_iteration_rows(log, Stage::Consistency, s)?;
    }
    Ok(())
}

/// Logs all of `rec` into `stream` (the statics, every frame, and the losses unless
/// `losses` is false, e.g. when they were streamed live already). Checks the recording
/// first ([`validate`]). Returns the rows logged per entity; `path` and `bytes` are empty.
pub fn log_recording(
    stream: &RecordingStream,
    rec: &Recording,
    losses: bool,
) -> Result<RrdSummary, RrdError> {
    validate(rec).map_err(McapError::from)?;
    let mut log = Logger::new(stream, rec.fps);
    log_statics(&mut log, rec)?;
    log_frames(&mut log, rec)?;
    if losses {
        log_losses(&mut log, rec)?;
    }
    Ok(log.summary(PathBuf::new(), 0))
}

fn flush(stream: &RecordingStream, what: &str) -> Result<(), RrdError> {
    stream.flush_blocking().map_err(|e| RrdError::Flush {
        what: what.to_string(),
        message: e.to_string(),
    })
}

/// Writes `rec` as `path` (see the module docs for the entities). Checks the recording
/// first ([`validate`]); reads each frame's image file as it goes. Written to
/// `PATH.partial`, then renamed.
pub fn write_recording_rrd(path: &Path, rec: &Recording) -> Result<RrdSummary, RrdError> {
    validate(rec).map_err(McapError::from)?;
    let mut partial = path.as_os_str().to_owned();
    partial.push(".partial");
    let partial = PathBuf::from(partial);
    let result = (|| {
        // `enabled(true)`: the export file does not depend on a `RERUN` environment variable.
        let stream = RecordingStreamBuilder::new(APPLICATION_ID)
            .recording_name(rec.clip.clone())
            .enabled(true)
            .save(&partial)
            .map_err(|source| RrdError::Stream {
                op: "create the file sink",
                source,
            })?;
        let summary = log_recording(&stream, rec, true)?;
        flush(&stream, &partial.display().to_string())?;
        // Dropping the only handle closes the file sink, which writes the footer.
        drop(stream);
        Ok::<_, RrdError>(summary)
    })();
    let summary = match result {
        Ok(s) => s,
        Err(e) => {
            let _ = std::fs::remove_file(&partial);
            return Err(e);
        }
    };
    std::fs::rename(&partial, path).map_err(|source| {
        let _ = std::fs::remove_file(&partial);
        McapError::Io {
            op: "rename the finished recording to",
            path: path.to_path_buf(),
            source,
        }
    })?;
    let bytes = std::fs::metadata(path)
        .map_err(|source| McapError::Io {
            op: "stat",
            path: path.to_path_buf(),
            source,
        })?
        .len();
    Ok(RrdSummary {
        path: path.to_path_buf(),
        bytes,
        ..summary
    })
}

/// A run streamed live to a rerun viewer: the solvers' losses as each iteration happens
/// ([`LiveRecording::iteration`]), then the results ([`LiveRecording::results`]).
pub struct LiveRecording {
    stream: RecordingStream,
    url: String,
    rows: BTreeMap<String, u64>,
    timelines: BTreeSet<&'static str>,
}

impl LiveRecording {
    /// Connects to the viewer at `url` (a `rerun+http://HOST:PORT/proxy` URL; `None`:
    /// [`DEFAULT_URL`]) and waits up to `timeout` for it to take a first message: an error
    /// if the URL is not a proxy URL ([`RrdError::BadUrl`]) or nothing answered
    /// ([`RrdError::NoViewer`]).
    pub fn connect(
        url: Option<&str>,
        recording_name: &str,
        timeout: Duration,
    ) -> Result<Self, RrdError> {
        let url = url.unwrap_or(DEFAULT_URL).to_string();
        let stream = RecordingStreamBuilder::new(APPLICATION_ID)
            .recording_name(recording_name.to_string())
            .enabled(true)
            .connect_grpc_opts(url.clone())
            .map_err(|source| RrdError::BadUrl {
                url: url.clone(),
                source,
            })?;
        stream
            .log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(|source| RrdError::Log {
                entity: "world".into(),
                source,
            })?;
        if let Err(e) = stream.flush_with_timeout(timeout) {
            return Err(RrdError::NoViewer {
                url,
                timeout_s: timeout.as_secs_f64(),
                message: e.to_string(),
            });
        }
        Ok(LiveRecording {
            stream,
            url,
            rows: BTreeMap::new(),
            timelines: BTreeSet::new(),
        })
    }

    /// The viewer's URL.
    pub fn url(&self) -> &str {
        &self.url
    }

    fn logger(&self, fps: f64) -> Logger<'_> {
        Logger::new(&self.stream, fps)
    }

    fn absorb(&mut self, rows: BTreeMap<String, u64>, timelines: BTreeSet<&'static str>) {
        for (k, v) in rows {
            *self.rows.entry(k).or_insert(0) += v;
        }
        self.timelines.extend(timelines);
    }

    /// One solver iteration's losses, sent at once.
    pub fn iteration(&mut self, stage: Stage, s: &Snapshot) -> Result<(), RrdError> {
        let mut log = self.logger(1.0);
        log_iteration_rows(&mut log, stage, s)?;
        let (rows, timelines) = (log.rows, log.timelines);
        self.stream.flush_async().map_err(|e| RrdError::Flush {
            what: self.url.clone(),
            message: e.to_string(),
        })?;
        self.absorb(rows, timelines);
        Ok(())
    }

    /// The finished run (everything but the losses, already sent), then a flush that
    /// waits up to `timeout`. Returns what was sent over the whole stream.
    pub fn results(mut self, rec: &Recording, timeout: Duration) -> Result<RrdSummary, RrdError> {
        let s = log_recording(&self.stream, rec, false)?;
        self.absorb(
            s.entities,
            s.timelines.iter().filter_map(|t| timeline(t)).collect(),
        );
        self.stream
            .flush_with_timeout(timeout)
            .map_err(|e| RrdError::Flush {
                what: self.url.clone(),
                message: e.to_string(),
            })?;
        Ok(RrdSummary {
            path: PathBuf::new(),
            bytes: 0,
            entities: std::mem::take(&mut self.rows),
            timelines: self.timelines.iter().map(|s| s.to_string()).collect(),
        })
    }
}

fn timeline(name: &str) -> Option<&'static str> {
    [FRAME, TIME, ITERATION].into_iter().find(|t| *t == name)
}
