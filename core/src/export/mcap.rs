//! `recording.mcap`: the run for Foxglove (and any MCAP reader), DESIGN.md's export folder.
//!
//! Everything is in the export frame (z up, metres), frame `world`. Frame `t` is logged at
//! `t / fps` seconds (log time = publish time = the message's `timestamp`, in ns). Messages
//! are JSON (`json` message encoding) with Foxglove's well-known schemas, written by hand
//! from Foxglove's published definitions (`@foxglove/schemas`), as `jsonschema` schemas:
//!
//! | topic | schema | messages |
//! |---|---|---|
//! | `/terrain` | `foxglove.SceneUpdate` | 1 (time 0): entity `terrain`, one triangle list |
//! | `/scene/points` | `foxglove.PointCloud` | 1 (time 0): x y z float32, 12-byte stride |
//! | `/human` | `foxglove.SceneUpdate` | 1 per frame: entity `human`, one triangle list |
//! | `/robot` | `foxglove.SceneUpdate` | 1 per frame: entity `robot`, link spheres/cylinders/cubes in `world` plus a line-list skeleton |
//! | `/tf` | `foxglove.FrameTransform` | 1 per robot body per frame: `world` → body name |
//! | `/camera/tf` | `foxglove.FrameTransform` | 1 per frame: `world` → `camera` (OpenCV: x right, y down, z forward) |
//! | `/camera/image` | `foxglove.CompressedImage` | 1 per frame that has an image file (`png` / `jpeg`), frame `camera` |
//! | `/contacts` | `meshmimic.ContactEvent` | 1 when a part's contact band starts and 1 when it ends |
//! | `/contacts/log` | `foxglove.Log` | the same events as text, for the Log panel |
//! | `/contacts/state` | `meshmimic.ContactState` | 1 per frame: the 4 booleans, for Plot / State Transitions |
//!
//! A band's `end` event is logged at its last contact frame (inclusive, like Foxglove
//! events' `end_time`). Mesh coordinates in triangle lists are rounded to 0.1 mm to keep
//! the JSON short. Chunks are zstd-compressed. The file is written to `PATH.partial` and
//! renamed, so a failed write never leaves a half-written `PATH`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3};
use serde::Serialize;
use serde_json::{Value, json};

use super::recording::read_frame_image;
pub use super::recording::{
    CONTACT_PARTS, CameraFrame, ContactBand, HumanTrack, Intrinsics, LinkGeom, LinkShape, Pose,
    Recording, RecordingError, RetargetEnergy, RobotTrack, contact_bands, validate, voxel_decimate,
};

/// What was written.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct McapSummary {
    pub path: PathBuf,
    pub bytes: u64,
    pub messages: u64,
    /// Topic → message count.
    pub channels: BTreeMap<String, u64>,
    /// Topic → schema name.
    pub schemas: BTreeMap<String, String>,
    /// Log time of the last message, ns.
    pub end_time_ns: u64,
}

/// Errors writing `recording.mcap`: what is wrong with the recording, or which IO failed.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error("cannot {op}: {source}: {}", .path.display())]
    Io {
        op: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("MCAP writer ({op}): {source}: {}", .path.display())]
    Mcap {
        op: &'static str,
        path: PathBuf,
        #[source]
        source: ::mcap::McapError,
    },
    #[error("cannot encode a {topic} message as JSON: {source}")]
    Json {
        topic: &'static str,
        #[source]
        source: serde_json::Error,
    },
}

// ---------------------------------------------------------------------------------------
// Foxglove messages (field names as Foxglove defines them).

#[derive(Serialize, Clone, Copy)]
struct Time {
    sec: u32,
    nsec: u32,
}

impl Time {
    fn from_ns(ns: u64) -> Self {
        Time {
            sec: (ns / 1_000_000_000).min(u64::from(u32::MAX)) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

#[derive(Serialize)]
struct Duration {
    sec: i32,
    nsec: u32,
}

#[derive(Serialize, Clone, Copy)]
struct Vector3J {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize, Clone, Copy)]
struct QuaternionJ {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize, Clone, Copy)]
struct PoseJ {
    position: Vector3J,
    orientation: QuaternionJ,
}

impl From<&Pose> for PoseJ {
    fn from(p: &Pose) -> Self {
        let [x, y, z] = p.position;
        let [qw, qx, qy, qz] = p.quat_wxyz;
        PoseJ {
            position: Vector3J { x, y, z },
            orientation: QuaternionJ {
                x: qx,
                y: qy,
                z: qz,
                w: qw,
            },
        }
    }
}

#[derive(Serialize, Clone, Copy)]
struct Color {
    r: f64,
    g: f64,
    b: f64,
    a: f64,
}

const TERRAIN_COLOR: Color = Color {
    r: 0.62,
    g: 0.60,
    b: 0.56,
    a: 1.0,
};
const HUMAN_COLOR: Color = Color {
    r: 0.90,
    g: 0.67,
    b: 0.52,
    a: 0.85,
};
const ROBOT_COLOR: Color = Color {
    r: 0.30,
    g: 0.55,
    b: 0.90,
    a: 1.0,
};
const SKELETON_COLOR: Color = Color {
    r: 0.10,
    g: 0.10,
    b: 0.12,
    a: 1.0,
};

#[derive(Serialize)]
struct KeyValuePair {
    key: String,
    value: String,
}

/// Point3 rounded to 0.1 mm (shorter JSON; far below any mesh's accuracy).
#[derive(Serialize, Clone, Copy)]
struct Point3J {
    x: f64,
    y: f64,
    z: f64,
}

fn point_0_1mm(p: [f64; 3]) -> Point3J {
    let r = |v: f64| (v * 1e4).round() / 1e4;
    Point3J {
        x: r(p[0]),
        y: r(p[1]),
        z: r(p[2]),
    }
}

#[derive(Serialize)]
struct TriangleListPrimitive {
    pose: PoseJ,
    points: Vec<Point3J>,
    color: Color,
    colors: [Color; 0],
    indices: Vec<u32>,
}

#[derive(Serialize)]
struct SizedPrimitive {
    pose: PoseJ,
    size: Vector3J,
    color: Color,
}

#[derive(Serialize)]
struct CylinderPrimitive {
    pose: PoseJ,
    size: Vector3J,
    bottom_scale: f64,
    top_scale: f64,
    color: Color,
}

#[derive(Serialize)]
struct LinePrimitive {
    #[serde(rename = "type")]
    kind: u8,
    pose: PoseJ,
    thickness: f64,
    scale_invariant: bool,
    points: Vec<Point3J>,
    color: Color,
    colors: [Color; 0],
    indices: [u32; 0],
}

/// LineType LINE_LIST.
const LINE_LIST: u8 = 2;

#[derive(Serialize)]
struct SceneEntity {
    timestamp: Time,
    frame_id: &'static str,
    id: &'static str,
    lifetime: Duration,
    frame_locked: bool,
    metadata: Vec<KeyValuePair>,
    arrows: [u8; 0],
    cubes: Vec<SizedPrimitive>,
    spheres: Vec<SizedPrimitive>,
    cylinders: Vec<CylinderPrimitive>,
    lines: Vec<LinePrimitive>,
    triangles: Vec<TriangleListPrimitive>,
    texts: [u8; 0],
    models: [u8; 0],
}

impl SceneEntity {
    fn new(timestamp: Time, id: &'static str, metadata: Vec<KeyValuePair>) -> Self {
        SceneEntity {
            timestamp,
            frame_id: WORLD,
            id,
            // Zero: the entity stays until replaced by a message with the same id.
            lifetime: Duration { sec: 0, nsec: 0 },
            frame_locked: false,
            metadata,
            arrows: [],
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: [],
            models: [],
        }
    }
}

#[derive(Serialize)]
struct SceneUpdate {
    deletions: [u8; 0],
    entities: Vec<SceneEntity>,
}

#[derive(Serialize)]
struct FrameTransform<'a> {
    timestamp: Time,
    parent_frame_id: &'a str,
    child_frame_id: &'a str,
    translation: Vector3J,
    rotation: QuaternionJ,
}

#[derive(Serialize)]
struct CompressedImage {
    timestamp: Time,
    frame_id: &'static str,
    data: String,
    format: &'static str,
}

#[derive(Serialize)]
struct PackedElementField {
    name: &'static str,
    offset: u32,
    #[serde(rename = "type")]
    kind: u8,
}

/// NumericType FLOAT32.
const FLOAT32: u8 = 7;

#[derive(Serialize)]
struct PointCloud {
    timestamp: Time,
    frame_id: &'static str,
    pose: PoseJ,
    point_stride: u32,
    fields: Vec<PackedElementField>,
    data: String,
}

#[derive(Serialize)]
struct Log {
    timestamp: Time,
    level: u8,
    message: String,
    name: &'static str,
    file: &'static str,
    line: u32,
}

/// LogLevel INFO.
const INFO: u8 = 2;

#[derive(Serialize)]
struct ContactEvent {
    timestamp: Time,
    part: &'static str,
    event: &'static str,
    frame: usize,
    band_start_frame: usize,
    band_end_frame: usize,
    band_start_time: Time,
    band_end_time: Time,
}

#[derive(Serialize)]
struct ContactState {
    timestamp: Time,
    frame: usize,
    left_foot: bool,
    right_foot: bool,
    left_hand: bool,
    right_hand: bool,
}

const WORLD: &str = "world";
const CAMERA: &str = "camera";

// ---------------------------------------------------------------------------------------
// JSON schemas (Foxglove's definitions; `description`s left out).

fn s_time() -> Value {
    json!({"type": "object", "title": "time", "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}})
}

fn s_duration() -> Value {
    json!({"type": "object", "title": "duration", "properties": {
        "sec": {"type": "integer"},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}})
}

fn s_xyz(title: &str) -> Value {
    json!({"title": title, "type": "object", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}},
        "required": ["x", "y", "z"]})
}

fn s_quaternion() -> Value {
    json!({"title": "foxglove.Quaternion", "type": "object", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"},
        "z": {"type": "number"}, "w": {"type": "number"}},
        "required": ["x", "y", "z", "w"]})
}

fn s_pose() -> Value {
    json!({"title": "foxglove.Pose", "type": "object", "properties": {
        "position": s_xyz("foxglove.Vector3"), "orientation": s_quaternion()},
        "required": ["position", "orientation"]})
}

fn s_color() -> Value {
    json!({"title": "foxglove.Color", "type": "object", "properties": {
        "r": {"type": "number"}, "g": {"type": "number"},
        "b": {"type": "number"}, "a": {"type": "number"}},
        "required": ["r", "g", "b", "a"]})
}

fn s_enum(title: &str, values: &[&str]) -> Value {
    let one_of: Vec<Value> = values
        .iter()
        .enumerate()
        .map(|(i, v)| json!({"title": v, "const": i}))
        .collect();
    json!({"title": title, "oneOf": one_of})
}

fn s_array(items: Value) -> Value {
    json!({"type": "array", "items": items})
}

fn s_object(title: &str, properties: Value, required: &[&str]) -> Value {
    json!({"title": title, "type": "object", "properties": properties, "required": required})
}

fn s_base64() -> Value {
    json!({"type": "string", "contentEncoding": "base64"})
}

fn schema_frame_transform() -> Value {
    s_object(
        "foxglove.FrameTransform",
        json!({"timestamp": s_time(), "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"}, "translation": s_xyz("foxglove.Vector3"),
            "rotation": s_quaternion()}),
        &[
            "timestamp",
            "parent_frame_id",
            "child_frame_id",
            "translation",
            "rotation",
        ],
    )
}

fn schema_compressed_image() -> Value {
    s_object(
        "foxglove.CompressedImage",
        json!({"timestamp": s_time(), "frame_id": {"type": "string"}, "data": s_base64(),
            "format": {"type": "string"}}),
        &["timestamp", "frame_id", "data", "format"],
    )
}

fn schema_point_cloud() -> Value {
    let field = s_object(
        "foxglove.PackedElementField",
        json!({"name": {"type": "string"}, "offset": {"type": "integer", "minimum": 0},
            "type": s_enum("foxglove.NumericType", &["UNKNOWN", "UINT8", "INT8", "UINT16",
                "INT16", "UINT32", "INT32", "FLOAT32", "FLOAT64"])}),
        &["name", "offset", "type"],
    );
    s_object(
        "foxglove.PointCloud",
        json!({"timestamp": s_time(), "frame_id": {"type": "string"}, "pose": s_pose(),
            "point_stride": {"type": "integer", "minimum": 0}, "fields": s_array(field),
            "data": s_base64()}),
        &[
            "timestamp",
            "frame_id",
            "pose",
            "point_stride",
            "fields",
            "data",
        ],
    )
}

fn schema_log() -> Value {
    s_object(
        "foxglove.Log",
        json!({"timestamp": s_time(),
            "level": s_enum("foxglove.LogLevel", &["UNKNOWN", "DEBUG", "INFO", "WARNING",
                "ERROR", "FATAL"]),
            "message": {"type": "string"}, "name": {"type": "string"},
            "file": {"type": "string"}, "line": {"type": "integer", "minimum": 0}}),
        &["timestamp", "level", "message", "name", "file", "line"],
    )
}

fn schema_scene_update() -> Value {
    let pose = s_pose;
    let color = s_color;
    let points = || s_array(s_xyz("foxglove.Point3"));
    let colors = || s_array(s_color());
    let indices = || s_array(json!({"type": "integer", "minimum": 0}));
    let arrow = s_object(
        "foxglove.ArrowPrimitive",
        json!({"pose": pose(), "shaft_length": {"type": "number"},
            "shaft_diameter": {"type": "number"}, "head_length": {"type": "number"},
            "head_diameter": {"type": "number"}, "color": color()}),
        &[
            "pose",
            "shaft_length",
            "shaft_diameter",
            "head_length",
            "head_diameter",
            "color",
        ],
    );
    let sized = |title: &str| {
        s_object(
            title,
            json!({"pose": pose(), "size": s_xyz("foxglove.Vector3"), "color": color()}),
            &["pose", "size", "color"],
        )
    };
    let cylinder = s_object(
        "foxglove.CylinderPrimitive",
        json!({"pose": pose(), "size": s_xyz("foxglove.Vector3"),
            "bottom_scale": {"type": "number"}, "top_scale": {"type": "number"},
            "color": color()}),
        &["pose", "size", "bottom_scale", "top_scale", "color"],
    );
    let line = s_object(
        "foxglove.LinePrimitive",
        json!({"type": s_enum("foxglove.LineType", &["LINE_STRIP", "LINE_LOOP", "LINE_LIST"]),
            "pose": pose(), "thickness": {"type": "number"},
            "scale_invariant": {"type": "boolean"}, "points": points(), "color": color(),
            "colors": colors(), "indices": indices()}),
        &[
            "type",
            "pose",
            "thickness",
            "scale_invariant",
            "points",
            "color",
            "colors",
            "indices",
        ],
    );
    let triangles = s_object(
        "foxglove.TriangleListPrimitive",
        json!({"pose": pose(), "points": points(), "color": color(), "colors": colors(),
            "indices": indices()}),
        &["pose", "points", "color", "colors", "indices"],
    );
    let text = s_object(
        "foxglove.TextPrimitive",
        json!({"pose": pose(), "billboard": {"type": "boolean"},
            "font_size": {"type": "number"}, "scale_invariant": {"type": "boolean"},
            "color": color(), "text": {"type": "string"}}),
        &[
            "pose",
            "billboard",
            "font_size",
            "scale_invariant",
            "color",
            "text",
        ],
    );
    let model = s_object(
        "foxglove.ModelPrimitive",
        json!({"pose": pose(), "scale": s_xyz("foxglove.Vector3"), "color": color(),
            "override_color": {"type": "boolean"}, "url": {"type": "string"},
            "media_type": {"type": "string"}, "data": s_base64()}),
        &[
            "pose",
            "scale",
            "color",
            "override_color",
            "url",
            "media_type",
            "data",
        ],
    );
    let kv = s_object(
        "foxglove.KeyValuePair",
        json!({"key": {"type": "string"}, "value": {"type": "string"}}),
        &["key", "value"],
    );
    let entity = s_object(
        "foxglove.SceneEntity",
        json!({"timestamp": s_time(), "frame_id": {"type": "string"}, "id": {"type": "string"},
            "lifetime": s_duration(), "frame_locked": {"type": "boolean"},
            "metadata": s_array(kv), "arrows": s_array(arrow),
            "cubes": s_array(sized("foxglove.CubePrimitive")),
            "spheres": s_array(sized("foxglove.SpherePrimitive")),
            "cylinders": s_array(cylinder), "lines": s_array(line),
            "triangles": s_array(triangles), "texts": s_array(text),
            "models": s_array(model)}),
        &[
            "timestamp",
            "frame_id",
            "id",
            "lifetime",
            "frame_locked",
            "metadata",
            "arrows",
            "cubes",
            "spheres",
            "cylinders",
            "lines",
            "triangles",
            "texts",
            "models",
        ],
    );
    let deletion = s_object(
        "foxglove.SceneEntityDeletion",
        json!({"timestamp": s_time(),
            "type": s_enum("foxglove.SceneEntityDeletionType", &["MATCHING_ID", "ALL"]),
            "id": {"type": "string"}}),
        &["timestamp", "type", "id"],
    );
    s_object(
        "foxglove.SceneUpdate",
        json!({"deletions": s_array(deletion), "entities": s_array(entity)}),
        &["deletions", "entities"],
    )
}

fn schema_contact_event() -> Value {
    s_object(
        "meshmimic.ContactEvent",
        json!({"timestamp": s_time(),
            "part": {"type": "string", "enum": CONTACT_PARTS},
            "event": {"type": "string", "enum": ["start", "end"]},
            "frame": {"type": "integer", "minimum": 0},
            "band_start_frame": {"type": "integer", "minimum": 0},
            "band_end_frame": {"type": "integer", "minimum": 0},
            "band_start_time": s_time(), "band_end_time": s_time()}),
        &[
            "timestamp",
            "part",
            "event",
            "frame",
            "band_start_frame",
            "band_end_frame",
            "band_start_time",
            "band_end_time",
        ],
    )
}

fn schema_contact_state() -> Value {
    let mut props = serde_json::Map::new();
    props.insert("timestamp".into(), s_time());
    props.insert("frame".into(), json!({"type": "integer", "minimum": 0}));
    let mut required = vec!["timestamp", "frame"];
    for p in CONTACT_PARTS {
        props.insert(p.into(), json!({"type": "boolean"}));
        required.push(p);
    }
    s_object("meshmimic.ContactState", Value::Object(props), &required)
}

/// `(schema name, JSON schema)` of every schema the recording uses, for readers and tests.
pub fn schemas() -> Vec<(&'static str, Value)> {
    vec![
        ("foxglove.SceneUpdate", schema_scene_update()),
        ("foxglove.FrameTransform", schema_frame_transform()),
        ("foxglove.CompressedImage", schema_compressed_image()),
        ("foxglove.PointCloud", schema_point_cloud()),
        ("foxglove.Log", schema_log()),
        ("meshmimic.ContactEvent", schema_contact_event()),
        ("meshmimic.ContactState", schema_contact_state()),
    ]
}

// ---------------------------------------------------------------------------------------

/// Standard base64 (RFC 4648, with padding), as Foxglove's JSON encoding expects for bytes.
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(c.get(1).copied().unwrap_or(0)) << 8)
            | u32::from(c.get(2).copied().unwrap_or(0));
        let sym = |k: u32| char::from(A[((n >> k) & 63) as usize]);
        out.push(sym(18));
        out.push(sym(12));
        out.push(if c.len() > 1 { sym(6) } else { '=' });
        out.push(if c.len() > 2 { sym(0) } else { '=' });
    }
    out
}

struct Out {
    writer: ::mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    channels: BTreeMap<&'static str, u16>,
    topics: BTreeMap<&'static str, &'static str>,
    sequence: u32,
    counts: BTreeMap<String, u64>,
    end_ns: u64,
}

impl Out {
    fn channel(&mut self, topic: &'static str, schema: &'static str) -> Result<(), McapError> {
        let data = schemas()
            .into_iter()
            .find(|(n, _)| *n == schema)
            .map(|(_, s)| s.to_string())
            .unwrap_or_default();
        let path = &self.path;
        let mcap_err = |op| {
            move |source| McapError::Mcap {
                op,
                path: path.clone(),
                source,
            }
        };
        let sid = self
            .writer
            .add_schema(schema, "jsonschema", data.as_bytes())
            .map_err(mcap_err("add schema"))?;
        let cid = self
            .writer
            .add_channel(sid, topic, "json", &BTreeMap::new())
            .map_err(mcap_err("add channel"))?;
        self.channels.insert(topic, cid);
        self.topics.insert(topic, schema);
        self.counts.insert(topic.to_string(), 0);
        Ok(())
    }

    fn write<T: Serialize>(
        &mut self,
        topic: &'static str,
        time_ns: u64,
        msg: &T,
    ) -> Result<(), McapError> {
        let data = serde_json::to_vec(msg).map_err(|source| McapError::Json { topic, source })?;
        let channel_id = self.channels.get(topic).copied().unwrap_or(0);
        self.sequence = self.sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(
                &::mcap::records::MessageHeader {
                    channel_id,
                    sequence: self.sequence,
                    log_time: time_ns,
                    publish_time: time_ns,
                },
                &data,
            )
            .map_err(|source| McapError::Mcap {
                op: "write message",
                path: self.path.clone(),
                source,
            })?;
        *self.counts.entry(topic.to_string()).or_insert(0) += 1;
        self.end_ns = self.end_ns.max(time_ns);
        Ok(())
    }
}

/// Writes `rec` as `path` (see the module docs for the channels). Checks the recording
/// first ([`validate`]); reads each frame's image file as it goes.
pub fn write_recording_mcap(path: &Path, rec: &Recording) -> Result<McapSummary, McapError> {
    validate(rec)?;
    let mut partial = path.as_os_str().to_owned();
    partial.push(".partial");
    let partial = PathBuf::from(partial);
    let file = File::create(&partial).map_err(|source| McapError::Io {
        op: "create",
        path: partial.clone(),
        source,
    })?;
    let result = write_all(file, &partial, path, rec);
    match result {
        Ok(summary) => {
            std::fs::rename(&partial, path).map_err(|source| McapError::Io {
                op: "rename the finished recording to",
                path: path.to_path_buf(),
                source,
            })?;
            Ok(summary)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&partial);
            Err(e)
        }
    }
}

fn write_all(
    file: File,
    partial: &Path,
    path: &Path,
    rec: &Recording,
) -> Result<McapSummary, McapError> {
    let options = ::mcap::WriteOptions::new()
        .compression(Some(::mcap::Compression::Zstd))
        // Large chunks let zstd see the repeated face indices of consecutive mesh frames.
        .chunk_size(Some(8 << 20))
        .library(format!("meshmimic {}", env!("CARGO_PKG_VERSION")));
    let writer = options
        .create(BufWriter::new(file))
        .map_err(mcap_err(partial, "start"))?;
    let mut out = Out {
        writer,
        path: partial.to_path_buf(),
        channels: BTreeMap::new(),
        topics: BTreeMap::new(),
        sequence: 0,
        counts: BTreeMap::new(),
        end_ns: 0,
    };
    write_once(&mut out, rec, partial)?;
    open_frame_channels(&mut out, rec)?;
    let bands = contact_bands(&rec.contacts);
    for t in 0..rec.frames {
        write_frame(&mut out, rec, t)?;
        write_contact_events(&mut out, rec, t, &bands)?;
    }
    finish(out, partial, path)
}

/// The MCAP writer's error for `op` on the file being written.
fn mcap_err<'a>(
    partial: &'a Path,
    op: &'static str,
) -> impl Fn(::mcap::McapError) -> McapError + 'a {
    move |source| McapError::Mcap {
        op,
        path: partial.to_path_buf(),
        source,
    }
}

/// The frame's log time, ns.
fn time_ns(rec: &Recording, t: usize) -> u64 {
    (t as f64 * 1e9 / rec.fps).round() as u64
}

/// The file's metadata, the terrain and the scene points (logged once, at time 0).
fn write_once(out: &mut Out, rec: &Recording, partial: &Path) -> Result<(), McapError> {
    let stamp = |t: usize| Time::from_ns(time_ns(rec, t));
    out.writer
        .write_metadata(&::mcap::records::Metadata {
            name: "meshmimic".into(),
            metadata: BTreeMap::from([
                ("clip".to_string(), rec.clip.clone()),
                ("fps".to_string(), rec.fps.to_string()),
                ("frames".to_string(), rec.frames.to_string()),
                (
                    "frame".to_string(),
                    "export frame: z up, metres".to_string(),
                ),
            ]),
        })
        .map_err(mcap_err(partial, "write metadata"))?;

    // Terrain, once.
    out.channel("/terrain", "foxglove.SceneUpdate")?;
    let mut terrain = SceneEntity::new(
        stamp(0),
        "terrain",
        vec![KeyValuePair {
            key: "clip".into(),
            value: rec.clip.clone(),
        }],
    );
    terrain.triangles.push(TriangleListPrimitive {
        pose: PoseJ::from(&Pose::IDENTITY),
        points: rec
            .terrain
            .vertices
            .iter()
            .map(|v| point_0_1mm([v.x, v.y, v.z]))
            .collect(),
        color: TERRAIN_COLOR,
        colors: [],
        indices: rec.terrain.faces.iter().flatten().copied().collect(),
    });
    out.write(
        "/terrain",
        0,
        &SceneUpdate {
            deletions: [],
            entities: vec![terrain],
        },
    )?;

    // Scene points, once.
    out.channel("/scene/points", "foxglove.PointCloud")?;
    let mut data = Vec::with_capacity(rec.scene_points.len() * 12);
    for p in &rec.scene_points {
        for c in p {
            data.extend_from_slice(&c.to_le_bytes());
        }
    }
    out.write(
        "/scene/points",
        0,
        &PointCloud {
            timestamp: stamp(0),
            frame_id: WORLD,
            pose: PoseJ::from(&Pose::IDENTITY),
            point_stride: 12,
            fields: ["x", "y", "z"]
                .iter()
                .zip([0, 4, 8])
                .map(|(name, offset)| PackedElementField {
                    name,
                    offset,
                    kind: FLOAT32,
                })
                .collect(),
            data: base64(&data),
        },
    )?;

    Ok(())
}

/// The channels of the per-frame topics the recording has.
fn open_frame_channels(out: &mut Out, rec: &Recording) -> Result<(), McapError> {
    if rec.human.is_some() {
        out.channel("/human", "foxglove.SceneUpdate")?;
    }
    if rec.robot.is_some() {
        out.channel("/robot", "foxglove.SceneUpdate")?;
        out.channel("/tf", "foxglove.FrameTransform")?;
    }
    if !rec.cameras.is_empty() {
        out.channel("/camera/tf", "foxglove.FrameTransform")?;
        if rec.cameras.iter().any(|c| c.image.is_some()) {
            out.channel("/camera/image", "foxglove.CompressedImage")?;
        }
    }
    if !rec.contacts.is_empty() {
        out.channel("/contacts", "meshmimic.ContactEvent")?;
        out.channel("/contacts/log", "foxglove.Log")?;
        out.channel("/contacts/state", "meshmimic.ContactState")?;
    }
    Ok(())
}

/// Frame `t`: the camera and its image, the human, the robot and its body frames, the
/// contact state.
fn write_frame(out: &mut Out, rec: &Recording, t: usize) -> Result<(), McapError> {
    let ns = time_ns(rec, t);
    let ts = Time::from_ns(ns);
    if let Some(cam) = rec.cameras.get(t) {
        out.write("/camera/tf", ns, &transform(ts, WORLD, CAMERA, &cam.pose))?;
        if let Some(img) = &cam.image {
            let (bytes, format) = read_frame_image(t, img)?;
            out.write(
                "/camera/image",
                ns,
                &CompressedImage {
                    timestamp: ts,
                    frame_id: CAMERA,
                    data: base64(&bytes),
                    format,
                },
            )?;
        }
    }
    if let Some(h) = &rec.human
        && let Some(vs) = h.vertices.get(t)
    {
        let mut e = SceneEntity::new(ts, "human", frame_metadata(t));
        e.triangles.push(TriangleListPrimitive {
            pose: PoseJ::from(&Pose::IDENTITY),
            points: vs.iter().map(|p| point_0_1mm(p.map(f64::from))).collect(),
            color: HUMAN_COLOR,
            colors: [],
            indices: h.faces.iter().flatten().copied().collect(),
        });
        out.write(
            "/human",
            ns,
            &SceneUpdate {
                deletions: [],
                entities: vec![e],
            },
        )?;
    }
    if let Some(r) = &rec.robot
        && let Some(poses) = r.poses.get(t)
    {
        for (name, p) in r.body_names.iter().zip(poses) {
            out.write("/tf", ns, &transform(ts, WORLD, name, p))?;
        }
        out.write(
            "/robot",
            ns,
            &SceneUpdate {
                deletions: [],
                entities: vec![robot_entity(ts, t, r, poses)],
            },
        )?;
    }
    if let Some(s) = rec.contacts.get(t) {
        out.write(
            "/contacts/state",
            ns,
            &ContactState {
                timestamp: ts,
                frame: t,
                left_foot: s[0],
                right_foot: s[1],
                left_hand: s[2],
                right_hand: s[3],
            },
        )?;
    }
    Ok(())
}

/// The contact bands that start or end at frame `t`, as events and log lines.
fn write_contact_events(
    out: &mut Out,
    rec: &Recording,
    t: usize,
    bands: &[ContactBand],
) -> Result<(), McapError> {
    let ns = time_ns(rec, t);
    let ts = Time::from_ns(ns);
    let stamp = |t: usize| Time::from_ns(time_ns(rec, t));
    for b in bands.iter().filter(|b| b.start == t || b.end == t) {
        for event in ["start", "end"] {
            let at = if event == "start" { b.start } else { b.end };
            if at != t {
                continue;
            }
            let part = CONTACT_PARTS[b.part];
            out.write(
                "/contacts",
                ns,
                &ContactEvent {
                    timestamp: ts,
                    part,
                    event,
                    frame: t,
                    band_start_frame: b.start,
                    band_end_frame: b.end,
                    band_start_time: stamp(b.start),
                    band_end_time: stamp(b.end),
                },
            )?;
            out.write(
                "/contacts/log",
                ns,
                &Log {
                    timestamp: ts,
                    level: INFO,
                    message: format!(
                        "{part} contact {event} at frame {t} (band frames {}..={})",
                        b.start, b.end
                    ),
                    name: "contacts",
                    file: "",
                    line: 0,
                },
            )?;
        }
    }
    Ok(())
}

/// Finishes, flushes and syncs the file; what was written.
fn finish(mut out: Out, partial: &Path, path: &Path) -> Result<McapSummary, McapError> {
    out.writer.finish().map_err(mcap_err(partial, "finish"))?;
    let Out {
        writer,
        counts,
        topics,
        end_ns,
        ..
    } = out;
    let mut buf = writer.into_inner();
    buf.flush().map_err(|source| McapError::Io {
        op: "write",
        path: partial.to_path_buf(),
        source,
    })?;
    let file = buf.into_inner().map_err(|e| McapError::Io {
        op: "write",
        path: partial.to_path_buf(),
        source: e.into_error(),
    })?;
    file.sync_all().map_err(|source| McapError::Io {
        op: "sync",
        path: partial.to_path_buf(),
        source,
    })?;
    let bytes = file
        .metadata()
        .map_err(|source| McapError::Io {
            op: "stat",
            path: partial.to_path_buf(),
            source,
        })?
        .len();
    Ok(McapSummary {
        path: path.to_path_buf(),
        bytes,
        messages: counts.values().sum(),
        channels: counts,
        schemas: topics
            .into_iter()
            .map(|(t, s)| (t.to_string(), s.to_string()))
            .collect(),
        end_time_ns: end_ns,
    })
}

fn frame_metadata(t: usize) -> Vec<KeyValuePair> {
    vec![KeyValuePair {
        key: "frame".into(),
        value: t.to_string(),
    }]
}

fn transform<'a>(ts: Time, parent: &'a str, child: &'a str, p: &Pose) -> FrameTransform<'a> {
    let pj = PoseJ::from(p);
    FrameTransform {
        timestamp: ts,
        parent_frame_id: parent,
        child_frame_id: child,
        translation: pj.position,
        rotation: pj.orientation,
    }
}

fn robot_entity(ts: Time, t: usize, r: &RobotTrack, poses: &[Pose]) -> SceneEntity {
    let mut e = SceneEntity::new(ts, "robot", frame_metadata(t));
    let isos: Vec<Isometry3<f64>> = poses.iter().map(Pose::to_isometry).collect();
    for g in &r.geoms {
        let Some(body) = isos.get(g.body) else {
            continue;
        };
        let world = body * g.pose.to_isometry();
        let pose = PoseJ::from(&Pose::from_isometry(&world));
        let cube = |x: f64, y: f64, z: f64| Vector3J { x, y, z };
        match g.shape {
            LinkShape::Sphere { radius } => e.spheres.push(SizedPrimitive {
                pose,
                size: cube(2.0 * radius, 2.0 * radius, 2.0 * radius),
                color: ROBOT_COLOR,
            }),
            LinkShape::Capsule { radius, length } => {
                let d = 2.0 * radius;
                e.cylinders.push(CylinderPrimitive {
                    pose,
                    size: cube(d, d, length),
                    bottom_scale: 1.0,
                    top_scale: 1.0,
                    color: ROBOT_COLOR,
                });
                for s in [-0.5, 0.5] {
                    let cap = world * Translation3::new(0.0, 0.0, s * length);
                    e.spheres.push(SizedPrimitive {
                        pose: PoseJ::from(&Pose::from_isometry(&cap)),
                        size: cube(d, d, d),
                        color: ROBOT_COLOR,
                    });
                }
            }
            LinkShape::Box { size } => e.cubes.push(SizedPrimitive {
                pose,
                size: cube(size[0], size[1], size[2]),
                color: ROBOT_COLOR,
            }),
        }
    }
    let mut points = Vec::new();
    for (i, parent) in r.parents.iter().enumerate() {
        if let (Some(p), Some(c)) = (parent.and_then(|p| poses.get(p)), poses.get(i)) {
            points.push(point_0_1mm(p.position));
            points.push(point_0_1mm(c.position));
        }
    }
    if !points.is_empty() {
        e.lines.push(LinePrimitive {
            kind: LINE_LIST,
            pose: PoseJ::from(&Pose::IDENTITY),
            thickness: 3.0,
            scale_invariant: true,
            points,
            color: SKELETON_COLOR,
            colors: [],
            indices: [],
        });
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::Collider;
    use nalgebra::Vector3;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (raw, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(raw.as_bytes()), enc);
        }
        assert_eq!(base64(&[0xff, 0xfe, 0xfd]), "//79");
    }

    #[test]
    fn bands_split_runs_and_close_at_the_end() {
        let s = [
            [true, false, false, false],
            [true, true, false, false],
            [false, true, false, false],
            [true, true, false, false],
        ];
        let b = contact_bands(&s.map(crate::skeleton::ContactState));
        let lf: Vec<_> = b
            .iter()
            .filter(|b| b.part == 0)
            .map(|b| (b.start, b.end))
            .collect();
        let rf: Vec<_> = b
            .iter()
            .filter(|b| b.part == 1)
            .map(|b| (b.start, b.end))
            .collect();
        assert_eq!(lf, vec![(0, 1), (3, 3)]);
        assert_eq!(rf, vec![(1, 3)]);
        assert!(b.iter().all(|b| b.part < 2));
    }

    #[test]
    fn decimation_keeps_one_point_per_voxel() {
        let pts = [
            [0.01, 0.01, 0.0],
            [0.02, 0.03, 0.01],
            [0.11, 0.0, 0.0],
            [f32::NAN, 0.0, 0.0],
        ];
        assert_eq!(
            voxel_decimate(&pts, 0.1),
            vec![[0.01, 0.01, 0.0], [0.11, 0.0, 0.0]]
        );
        assert_eq!(voxel_decimate(&pts, 0.0).len(), 3);
    }

    #[test]
    fn capsule_collider_becomes_a_z_aligned_capsule_between_its_ends() {
        let c = Collider::Capsule {
            a: Vector3::new(0.0, 0.0, 0.0),
            b: Vector3::new(0.3, 0.0, 0.0),
            radius: 0.05,
        };
        let g = LinkGeom::from_collider(2, &c);
        assert_eq!(g.body, 2);
        let LinkShape::Capsule { radius, length } = g.shape else {
            panic!("not a capsule: {:?}", g.shape);
        };
        assert!((radius - 0.05).abs() < 1e-12 && (length - 0.3).abs() < 1e-12);
        let iso = g.pose.to_isometry();
        let top = iso.transform_point(&nalgebra::Point3::new(0.0, 0.0, length / 2.0));
        assert!(
            (top.coords - Vector3::new(0.3, 0.0, 0.0)).norm() < 1e-9,
            "{top}"
        );
    }
}
