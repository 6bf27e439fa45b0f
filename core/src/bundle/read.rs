//! Reading a clip bundle: parse `clip.toml` and the npz files, check every key, dtype and
//! shape against DESIGN.md, then run [`validate_clip`] on the result.

use std::collections::{BTreeMap, HashSet};
use std::ffi::OsString;
use std::path::{Path, PathBuf};

use super::validate::{
    CLIP_TOML, GROUND_TRUTH, HUMAN, MASKS, Notes, SCENE, frame_warnings, validate_meta,
};
use super::{
    BundleError, Clip, ClipMeta, FRAME_EXTENSIONS, FrameFiles, GroundTruth, HumanArrays,
    MaskArrays, NamedArray, SMPLX_PARAM_NAMES, SceneArrays, validate_clip,
};
use crate::npz::{Dim, NpzReader};

/// A clip bundle's files held in memory (the web studio fetches them over HTTP): the
/// contents of the files read whole (`clip.toml`, the npz files, the first frame), keyed by
/// their bundle-relative path with `/` separators, and the names of every other file known
/// to exist (the frames, which are loaded one at a time later).
#[derive(Clone, Debug, Default)]
pub struct BundleFiles {
    /// Bundle-relative path → contents.
    pub contents: BTreeMap<String, Vec<u8>>,
    /// Bundle-relative paths that exist but were not fetched.
    pub listed: HashSet<String>,
}

impl BundleFiles {
    fn has(&self, name: &str) -> bool {
        self.contents.contains_key(name) || self.listed.contains(name)
    }
}

/// A relative path in the `/`-separated form that keys [`BundleFiles`] and names files in
/// `meshmimic serve`'s URLs and manifest (`.`, `..` and roots dropped).
pub fn slash_path(p: &Path) -> String {
    p.components()
        .filter_map(|c| match c {
            std::path::Component::Normal(s) => Some(s.to_string_lossy().into_owned()),
            _ => None,
        })
        .collect::<Vec<_>>()
        .join("/")
}

/// Where the reader takes the bundle's files from: a folder, or [`BundleFiles`].
#[derive(Clone, Copy)]
enum Source<'a> {
    Dir,
    /// Each file's contents are taken out as they are read (a scene.npz can be 100s of MB).
    Memory(&'a std::cell::RefCell<BundleFiles>),
}

impl Source<'_> {
    fn is_file(&self, dir: &Path, name: &str) -> bool {
        match self {
            Source::Dir => dir.join(name).is_file(),
            Source::Memory(m) => m.borrow().has(name),
        }
    }

    fn read(&self, dir: &Path, name: &str) -> std::io::Result<Vec<u8>> {
        match self {
            Source::Dir => std::fs::read(dir.join(name)),
            Source::Memory(m) => {
                let taken = m.borrow_mut().contents.remove(name);
                taken.ok_or_else(|| {
                    let kind = if m.borrow().listed.contains(name) {
                        std::io::ErrorKind::Other
                    } else {
                        std::io::ErrorKind::NotFound
                    };
                    std::io::Error::new(kind, format!("{name} was not fetched"))
                })
            }
        }
    }
}

/// Reads and validates the bundle in `dir`.
pub fn read_bundle(dir: &Path) -> Result<Clip, BundleError> {
    read_bundle_with_warnings(dir).map(|(clip, _)| clip)
}

/// Reads and validates a bundle held in memory; `dir` names it in errors and prefixes the
/// frame paths (`dir/frames/000000.png`). The same checks and messages as [`read_bundle`].
pub fn read_bundle_from_files(
    dir: &Path,
    files: BundleFiles,
) -> Result<(Clip, Vec<String>), BundleError> {
    let files = std::cell::RefCell::new(files);
    read_from(dir, Source::Memory(&files))
}

/// Reads and validates the bundle in `dir`; also returns warnings about optional parts that
/// are absent (that feature is then off) and unknown keys that were ignored.
pub fn read_bundle_with_warnings(dir: &Path) -> Result<(Clip, Vec<String>), BundleError> {
    if !dir.is_dir() {
        return Err(BundleError::MissingFile {
            file: "clip bundle folder".into(),
            path: dir.to_path_buf().into(),
        });
    }
    read_from(dir, Source::Dir)
}

fn read_from(dir: &Path, src: Source) -> Result<(Clip, Vec<String>), BundleError> {
    let mut warnings = Vec::new();
    let meta = read_meta_from(dir, src, &mut warnings)?;
    // The rest of the bundle: the masks, the human and the ground truth.
    let rest = |src: Source<'_>| {
        let mut w = Vec::new();
        let masks = read_masks(dir, src, &meta, &mut w)?;
        let human = read_human(dir, src, &meta, &mut w)?;
        let ground_truth = read_ground_truth(dir, src, &meta, &mut w)?;
        Ok::<_, BundleError>((masks, human, ground_truth, w))
    };
    let (scene, rest) = match src {
        // From a folder, scene.npz (most of the bytes) beside the rest; the same
        // warnings in the same order, and scene.npz's error first.
        Source::Dir => rayon::join(
            || {
                let mut w = Vec::new();
                read_scene(dir, Source::Dir, &meta, &mut w).map(|s| (s, w))
            },
            || rest(Source::Dir),
        ),
        Source::Memory(_) => {
            let mut w = Vec::new();
            let scene = read_scene(dir, src, &meta, &mut w).map(|s| (s, w));
            (scene, rest(src))
        }
    };
    let (scene, w) = scene?;
    warnings.extend(w);
    let (masks, human, ground_truth, w) = rest?;
    warnings.extend(w);
    let frames = find_frames_from(dir, src, &meta)?;
    if let Some(video) = &meta.video {
        let path = dir.join(video);
        if !src.is_file(dir, video) {
            return Err(BundleError::MissingFile {
                file: video.clone().into(),
                path: path.into(),
            });
        }
    }
    if meta.frames_dir.is_none() && meta.video.is_none() {
        warnings
            .push("clip.toml: neither frames_dir nor video is set: no images for this clip".into());
    }
    let clip = Clip {
        meta,
        scene,
        masks,
        human,
        ground_truth,
        frames,
    };
    validate_clip(&clip, dir)?;
    warnings.extend(frame_warnings(&clip));
    Ok((clip, warnings))
}

/// What scoring a result against a clip's ground truth needs (`meshmimic eval`), read
/// without the rest of the bundle: the metadata, the cameras, every `stride`-th frame's
/// depth map and person mask (streamed: the other frames, the confidences and the human
/// are never held), and the ground truth.
#[derive(Clone, Debug, PartialEq)]
pub struct ScoringInputs {
    pub meta: ClipMeta,
    /// `cam_to_world` of every frame.
    pub world_from_camera: Vec<[[f64; 4]; 4]>,
    pub intrinsics: [[f64; 3]; 3],
    /// The frames kept (0, stride, 2·stride, …) and their depth maps and person masks,
    /// frame-major, `H·W` each.
    pub frames: Vec<usize>,
    pub depth: Vec<f32>,
    pub person: Vec<u8>,
    pub ground_truth: Option<GroundTruth>,
}

/// Reads [`ScoringInputs`] from the bundle in `dir`, with the same errors (file, key,
/// expected and found shape) as [`read_bundle`] for what it reads.
pub fn read_scoring_inputs(dir: &Path, stride: usize) -> Result<ScoringInputs, BundleError> {
    if !dir.is_dir() {
        return Err(BundleError::MissingFile {
            file: "clip bundle folder".into(),
            path: dir.to_path_buf().into(),
        });
    }
    let mut warnings = Vec::new();
    let meta = read_meta(dir, &mut warnings)?;
    let (t, h, w) = (meta.frames, meta.depth_h(), meta.depth_w());
    let keep: Vec<usize> = (0..t).step_by(stride.max(1)).collect();
    let thw = [Dim::Is(t), Dim::Is(h), Dim::Is(w)];
    let notes = Notes::new(&meta, None);
    let (scene, person) = rayon::join(
        || -> Result<_, BundleError> {
            let mut npz = open_npz(dir, Source::Dir, SCENE)?;
            let err = |note: &str| {
                let note = note.to_string();
                move |e| BundleError::from_npz(e, SCENE, &note)
            };
            let depth = npz
                .read_frames::<f32>("depth", &thw, &keep)
                .map_err(err(&notes.thw))?
                .data;
            let (cams, intrinsics) = read_cameras(&mut npz, &meta)?;
            Ok((depth, cams, intrinsics))
        },
        || -> Result<_, BundleError> {
            let mut npz = open_npz(dir, Source::Dir, MASKS)?;
            Ok(npz
                .read_frames::<u8>("person", &thw, &keep)
                .map_err(|e| BundleError::from_npz(e, MASKS, &notes.thw))?
                .data)
        },
    );
    let (depth, world_from_camera, intrinsics) = scene?;
    let person = person?;
    let ground_truth = read_ground_truth(dir, Source::Dir, &meta, &mut warnings)?;
    Ok(ScoringInputs {
        meta,
        world_from_camera,
        intrinsics,
        frames: keep,
        depth,
        person,
        ground_truth,
    })
}

/// Reads and validates `dir/clip.toml` only (cheap: for listing clips).
pub fn read_clip_meta(dir: &Path) -> Result<ClipMeta, BundleError> {
    read_meta(dir, &mut Vec::new())
}

const META_KEYS: [&str; 10] = [
    "format",
    "name",
    "fps",
    "frames",
    "depth_size",
    "image_size",
    "joint_names",
    "keypoint_joints",
    "frames_dir",
    "video",
];

fn describe(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => {
            let mut s = format!("{s:?}");
            if s.len() > 60 {
                let cut = (0..=57).rev().find(|&i| s.is_char_boundary(i)).unwrap_or(0);
                s.truncate(cut);
                s.push_str("...");
            }
            format!("string {s}")
        }
        toml::Value::Integer(i) => format!("integer {i}"),
        toml::Value::Float(f) => format!("float {f}"),
        toml::Value::Boolean(b) => format!("boolean {b}"),
        toml::Value::Datetime(d) => format!("datetime {d}"),
        toml::Value::Array(a) => format!("an array of {} items", a.len()),
        toml::Value::Table(_) => "a table".into(),
    }
}

struct Toml<'a> {
    table: &'a toml::Table,
    path: PathBuf,
}

impl Toml<'_> {
    fn bad(&self, key: &str, expected: &str, found: String) -> BundleError {
        BundleError::BadTomlValue {
            key: key.into(),
            expected: expected.into(),
            found: found.into(),
            path: self.path.clone().into(),
        }
    }

    fn req(&self, key: &str, expected: &str) -> Result<&toml::Value, BundleError> {
        self.table
            .get(key)
            .ok_or_else(|| BundleError::MissingTomlKey {
                key: key.into(),
                expected: expected.into(),
                path: self.path.clone().into(),
            })
    }

    fn string(&self, key: &str) -> Result<Option<String>, BundleError> {
        match self.table.get(key) {
            None => Ok(None),
            Some(toml::Value::String(s)) => Ok(Some(s.clone())),
            Some(v) => Err(self.bad(key, "a string", describe(v))),
        }
    }

    fn req_string(&self, key: &str) -> Result<String, BundleError> {
        let v = self.req(key, "a string")?;
        match v {
            toml::Value::String(s) => Ok(s.clone()),
            v => Err(self.bad(key, "a string", describe(v))),
        }
    }

    fn number(&self, key: &str) -> Result<f64, BundleError> {
        match self.req(key, "a number")? {
            toml::Value::Float(f) => Ok(*f),
            toml::Value::Integer(i) => Ok(*i as f64),
            v => Err(self.bad(key, "a number", describe(v))),
        }
    }

    fn to_usize(&self, key: &str, expected: &str, v: &toml::Value) -> Result<usize, BundleError> {
        match v {
            toml::Value::Integer(i) => {
                usize::try_from(*i).map_err(|_| self.bad(key, expected, describe(v)))
            }
            v => Err(self.bad(key, expected, describe(v))),
        }
    }

    fn count(&self, key: &str) -> Result<usize, BundleError> {
        let expected = "a non-negative integer";
        let v = self.req(key, expected)?;
        self.to_usize(key, expected, v)
    }

    fn array(&self, key: &str, expected: &str) -> Result<&[toml::Value], BundleError> {
        match self.req(key, expected)? {
            toml::Value::Array(a) => Ok(a),
            v => Err(self.bad(key, expected, describe(v))),
        }
    }

    fn size2(&self, key: &str) -> Result<[usize; 2], BundleError> {
        let expected = "an array of 2 non-negative integers [W, H]";
        let a = self.array(key, expected)?;
        if a.len() != 2 {
            return Err(self.bad(key, expected, format!("an array of {} items", a.len())));
        }
        Ok([
            self.to_usize(key, expected, &a[0])?,
            self.to_usize(key, expected, &a[1])?,
        ])
    }

    fn indices(&self, key: &str) -> Result<Vec<usize>, BundleError> {
        let expected = "an array of non-negative integers";
        let a = self.array(key, expected)?;
        a.iter()
            .enumerate()
            .map(|(i, v)| {
                self.to_usize(key, expected, v)
                    .map_err(|_| self.bad(key, expected, format!("{} at index {i}", describe(v))))
            })
            .collect()
    }

    fn strings(&self, key: &str) -> Result<Vec<String>, BundleError> {
        let expected = "an array of strings";
        let a = self.array(key, expected)?;
        a.iter()
            .enumerate()
            .map(|(i, v)| match v {
                toml::Value::String(s) => Ok(s.clone()),
                v => Err(self.bad(key, expected, format!("{} at index {i}", describe(v)))),
            })
            .collect()
    }
}

/// 1-based line and column of byte offset `at` in `text`.
fn line_col(text: &str, at: usize) -> (usize, usize) {
    let at = (0..=at.min(text.len()))
        .rev()
        .find(|&i| text.is_char_boundary(i))
        .unwrap_or(0);
    let before = &text[..at];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

pub(crate) fn read_meta(dir: &Path, warnings: &mut Vec<String>) -> Result<ClipMeta, BundleError> {
    read_meta_from(dir, Source::Dir, warnings)
}

fn read_meta_from(
    dir: &Path,
    src: Source,
    warnings: &mut Vec<String>,
) -> Result<ClipMeta, BundleError> {
    let path = dir.join(CLIP_TOML);
    let text = match src.read(dir, CLIP_TOML).and_then(|b| {
        String::from_utf8(b)
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e.to_string()))
    }) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(BundleError::MissingFile {
                file: CLIP_TOML.into(),
                path: path.into(),
            });
        }
        Err(source) => {
            return Err(BundleError::Io {
                file: CLIP_TOML.into(),
                op: "read",
                source,
                path: path.into(),
            });
        }
    };
    let table: toml::Table = toml::from_str(&text).map_err(|e| {
        let (line, column) = e.span().map_or((0, 0), |s| line_col(&text, s.start));
        // The text the error points at (e.g. the key given twice), when short.
        let at = e
            .span()
            .and_then(|s| text.get(s))
            .map(str::trim)
            .filter(|s| !s.is_empty() && s.len() <= 60 && !s.contains('\n'));
        let message = match at {
            Some(at) => format!("{}, at `{at}`", e.message().trim()),
            None => e.message().trim().to_string(),
        };
        BundleError::Toml {
            line,
            column,
            message: message.into(),
            path: path.clone().into(),
        }
    })?;
    let t = Toml {
        table: &table,
        path: path.clone(),
    };
    // The format first: a future version may change everything else.
    let format = t.req_string("format")?;
    if format != super::FORMAT_V1 {
        return Err(BundleError::UnknownFormat {
            found: format.into(),
            path: path.into(),
        });
    }
    let meta = ClipMeta {
        format,
        name: t.req_string("name")?,
        fps: t.number("fps")?,
        frames: t.count("frames")?,
        depth_size: t.size2("depth_size")?,
        image_size: t.size2("image_size")?,
        joint_names: t.strings("joint_names")?,
        keypoint_joints: t.indices("keypoint_joints")?,
        frames_dir: t.string("frames_dir")?,
        video: t.string("video")?,
    };
    for key in table.keys() {
        if !META_KEYS.contains(&key.as_str()) {
            warnings.push(format!("clip.toml: unknown key \"{key}\" ignored"));
        }
    }
    validate_meta(&meta, dir)?;
    Ok(meta)
}

fn open_npz(dir: &Path, src: Source, file: &str) -> Result<NpzReader, BundleError> {
    let path = dir.join(file);
    if !src.is_file(dir, file) {
        return Err(BundleError::MissingFile {
            file: file.into(),
            path: path.into(),
        });
    }
    match src {
        Source::Dir => NpzReader::open(&path),
        Source::Memory(_) => match src.read(dir, file) {
            Ok(bytes) => NpzReader::from_bytes(&path, bytes),
            Err(e) => Err(crate::npz::NpzError::Io {
                op: "read",
                path: path.clone(),
                source: e,
            }),
        },
    }
    .map_err(|e| BundleError::from_npz(e, file, ""))
}

fn warn_unknown(npz: &NpzReader, file: &str, known: &[&str], warnings: &mut Vec<String>) {
    for k in npz.keys() {
        if !known.contains(&k.as_str()) {
            warnings.push(format!("{file}: unknown key \"{k}\" ignored"));
        }
    }
}

fn to_mat4s(data: &[f64]) -> Vec<[[f64; 4]; 4]> {
    data.chunks_exact(16)
        .map(|c| {
            let mut m = [[0.0; 4]; 4];
            for (r, row) in m.iter_mut().enumerate() {
                row.copy_from_slice(&c[4 * r..4 * r + 4]);
            }
            m
        })
        .collect()
}

fn to_vec3s(data: &[f32]) -> Vec<[f32; 3]> {
    data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

fn read_scene(
    dir: &Path,
    src: Source,
    meta: &ClipMeta,
    warnings: &mut Vec<String>,
) -> Result<SceneArrays, BundleError> {
    let mut npz = open_npz(dir, src, SCENE)?;
    let notes = Notes::new(meta, None);
    let (t, h, w) = (meta.frames, meta.depth_h(), meta.depth_w());
    let err = |note: &str| {
        let note = note.to_string();
        move |e| BundleError::from_npz(e, SCENE, &note)
    };
    let thw = [Dim::Is(t), Dim::Is(h), Dim::Is(w)];
    let (depth, conf) = if npz.contains("conf") && matches!(src, Source::Dir) {
        // From a file, depth and conf (nearly all of the clip's bytes, half each) are
        // read at once by two readers of the archive: the time is the kernel's copy
        // and page faults, one core's worth per read. depth's error comes first.
        let mut second = open_npz(dir, src, SCENE)?;
        let (depth, conf) = rayon::join(
            || npz.read_f32("depth", &thw),
            || second.read_f32("conf", &thw),
        );
        let depth = depth.map_err(err(&notes.thw))?.data;
        (depth, Some(conf.map_err(err(&notes.thw))?.data))
    } else {
        let depth = npz.read_f32("depth", &thw).map_err(err(&notes.thw))?.data;
        let conf = if npz.contains("conf") {
            Some(npz.read_f32("conf", &thw).map_err(err(&notes.thw))?.data)
        } else {
            warnings
                .push("scene.npz: no \"conf\": every valid depth pixel is trusted equally".into());
            None
        };
        (depth, conf)
    };
    let (world_from_camera, intrinsics) = read_cameras(&mut npz, meta)?;
    warn_unknown(
        &npz,
        SCENE,
        &["depth", "conf", "cam_to_world", "intrinsics"],
        warnings,
    );
    Ok(SceneArrays {
        depth,
        conf,
        world_from_camera,
        intrinsics,
    })
}

/// Every frame's `cam_to_world` and the `intrinsics`.
type Cameras = (Vec<[[f64; 4]; 4]>, [[f64; 3]; 3]);

/// scene.npz's `cam_to_world` [T,4,4] and `intrinsics` [3,3].
fn read_cameras(npz: &mut NpzReader, meta: &ClipMeta) -> Result<Cameras, BundleError> {
    let notes = Notes::new(meta, None);
    let t = meta.frames;
    let cam = npz
        .read_f64("cam_to_world", &[Dim::Is(t), Dim::Is(4), Dim::Is(4)])
        .map_err(|e| BundleError::from_npz(e, SCENE, &notes.t))?;
    let k = npz
        .read_f64("intrinsics", &[Dim::Is(3), Dim::Is(3)])
        .map_err(|e| BundleError::from_npz(e, SCENE, ""))?;
    let mut intrinsics = [[0.0; 3]; 3];
    for (r, row) in intrinsics.iter_mut().enumerate() {
        row.copy_from_slice(&k.data[3 * r..3 * r + 3]);
    }
    Ok((to_mat4s(&cam.data), intrinsics))
}

fn read_masks(
    dir: &Path,
    src: Source,
    meta: &ClipMeta,
    warnings: &mut Vec<String>,
) -> Result<MaskArrays, BundleError> {
    let mut npz = open_npz(dir, src, MASKS)?;
    let notes = Notes::new(meta, None);
    let dims = [
        Dim::Is(meta.frames),
        Dim::Is(meta.depth_h()),
        Dim::Is(meta.depth_w()),
    ];
    let person = npz
        .read_u8("person", &dims)
        .map_err(|e| BundleError::from_npz(e, MASKS, &notes.thw))?
        .data;
    warn_unknown(&npz, MASKS, &["person"], warnings);
    Ok(MaskArrays { person })
}

fn read_human(
    dir: &Path,
    src: Source,
    meta: &ClipMeta,
    warnings: &mut Vec<String>,
) -> Result<HumanArrays, BundleError> {
    let mut npz = open_npz(dir, src, HUMAN)?;
    let t = meta.frames;
    let notes0 = Notes::new(meta, None);
    let err = |note: &str| {
        let note = note.to_string();
        move |e| BundleError::from_npz(e, HUMAN, &note)
    };
    let vertices = npz
        .read_f32("vertices", &[Dim::Is(t), Dim::Any("V"), Dim::Is(3)])
        .map_err(err(&notes0.t))?;
    let v = vertices.shape[1];
    let notes = Notes::new(meta, Some(v));
    let faces_raw = npz
        .read_index("faces", &[Dim::Any("F"), Dim::Is(3)])
        .map_err(err(""))?;
    let mut faces = Vec::with_capacity(faces_raw.data.len() / 3);
    for (f, c) in faces_raw.data.chunks_exact(3).enumerate() {
        let mut face = [0u32; 3];
        for (corner, (&i, out)) in c.iter().zip(face.iter_mut()).enumerate() {
            *out = u32::try_from(i).map_err(|_| BundleError::InvalidValue {
                file: HUMAN.into(),
                key: "faces".into(),
                frame: None,
                message: format!(
                    "face {f} corner {corner} has vertex index {i}, expected 0..V = {v}"
                )
                .into(),
                path: dir.join(HUMAN).into(),
            })?;
        }
        faces.push(face);
    }
    let j = meta.joint_names.len();
    let joints = npz
        .read_f32("joints", &[Dim::Is(t), Dim::Is(j), Dim::Is(3)])
        .map_err(err(&notes.tj))?
        .data;
    let k = meta.keypoint_joints.len();
    let keypoints_2d = npz
        .read_f32("keypoints_2d", &[Dim::Is(t), Dim::Is(k), Dim::Is(3)])
        .map_err(err(&notes.tk))?
        .data;
    let transl = npz
        .read_f32("transl", &[Dim::Is(t), Dim::Is(3)])
        .map_err(err(&notes.t))?;
    let vertex_part = if npz.contains("vertex_part") {
        Some(
            npz.read_u8("vertex_part", &[Dim::Is(v)])
                .map_err(err(&format!("V from vertices = {v}")))?
                .data,
        )
    } else {
        warnings.push("human.npz: no \"vertex_part\": contacts consider every vertex".into());
        None
    };
    let mut smplx_params = Vec::new();
    let keys: Vec<String> = npz.keys().to_vec();
    for key in keys
        .iter()
        .filter(|k| SMPLX_PARAM_NAMES.contains(&k.as_str()))
    {
        let a = npz.read_as_any::<f32>(key).map_err(err(""))?;
        smplx_params.push(NamedArray {
            name: key.clone(),
            shape: a.shape,
            data: a.data,
        });
    }
    let mut known = vec![
        "vertices",
        "faces",
        "joints",
        "keypoints_2d",
        "transl",
        "vertex_part",
    ];
    known.extend(SMPLX_PARAM_NAMES);
    warn_unknown(&npz, HUMAN, &known, warnings);
    Ok(HumanArrays {
        num_vertices: v,
        vertices: vertices.data,
        faces,
        joints,
        keypoints_2d,
        transl: to_vec3s(&transl.data),
        vertex_part,
        smplx_params,
    })
}

fn read_ground_truth(
    dir: &Path,
    src: Source,
    meta: &ClipMeta,
    warnings: &mut Vec<String>,
) -> Result<Option<GroundTruth>, BundleError> {
    let present = match src {
        Source::Dir => dir.join(GROUND_TRUTH).exists(),
        Source::Memory(m) => m.borrow().has(GROUND_TRUTH),
    };
    if !present {
        warnings.push("no ground_truth.npz: metrics against ground truth are off".into());
        return Ok(None);
    }
    let mut npz = open_npz(dir, src, GROUND_TRUTH)?;
    let notes = Notes::new(meta, None);
    let err = |note: &str| {
        let note = note.to_string();
        move |e| BundleError::from_npz(e, GROUND_TRUTH, &note)
    };
    let j = meta.joint_names.len();
    let joints_world = npz
        .read_f32(
            "joints_world",
            &[Dim::Is(meta.frames), Dim::Is(j), Dim::Is(3)],
        )
        .map_err(err(&notes.tj))?
        .data;
    let scene_points = npz
        .read_f32("scene_points", &[Dim::Any("N"), Dim::Is(3)])
        .map_err(err(""))?;
    let scale = npz.read_f64("scale", &[]).map_err(err("a 0-d scalar"))?;
    let m = npz
        .read_f64("world_from_pi3", &[Dim::Is(4), Dim::Is(4)])
        .map_err(err(""))?;
    warn_unknown(
        &npz,
        GROUND_TRUTH,
        &["joints_world", "scene_points", "scale", "world_from_pi3"],
        warnings,
    );
    let world_from_pi3 = to_mat4s(&m.data).first().copied().unwrap_or([[0.0; 4]; 4]);
    Ok(Some(GroundTruth {
        joints_world,
        scene_points: to_vec3s(&scene_points.data),
        scale: scale.data.first().copied().unwrap_or(f64::NAN),
        world_from_pi3,
    }))
}

/// The frame files of `frames_dir` (`None` when it is not set); every frame must have one.
/// The first frame, when a PNG, must have the size `image_size`.
pub(crate) fn find_frames(dir: &Path, meta: &ClipMeta) -> Result<Option<FrameFiles>, BundleError> {
    find_frames_from(dir, Source::Dir, meta)
}

fn find_frames_from(
    dir: &Path,
    src: Source,
    meta: &ClipMeta,
) -> Result<Option<FrameFiles>, BundleError> {
    let Some(fd) = &meta.frames_dir else {
        return Ok(None);
    };
    let folder = dir.join(fd);
    let label = format!("{fd}/");
    let mut names: HashSet<OsString> = HashSet::new();
    match src {
        Source::Dir => {
            if !folder.is_dir() {
                return Err(BundleError::MissingFile {
                    file: label.into(),
                    path: folder.into(),
                });
            }
            let io = |source| BundleError::Io {
                file: label.clone().into(),
                op: "list",
                source,
                path: folder.clone().into(),
            };
            for entry in std::fs::read_dir(&folder).map_err(io)? {
                names.insert(entry.map_err(io)?.file_name());
            }
        }
        Source::Memory(m) => {
            let prefix = format!("{}/", fd.trim_end_matches('/'));
            let m = m.borrow();
            for n in m.contents.keys().chain(m.listed.iter()) {
                if let Some(rest) = n.strip_prefix(&prefix)
                    && !rest.contains('/')
                {
                    names.insert(OsString::from(rest));
                }
            }
            if names.is_empty() {
                return Err(BundleError::MissingFile {
                    file: label.into(),
                    path: folder.into(),
                });
            }
        }
    }
    let mut paths = Vec::with_capacity(meta.frames);
    for i in 0..meta.frames {
        let found = FRAME_EXTENSIONS
            .iter()
            .map(|ext| format!("{i:06}.{ext}"))
            .find(|n| names.contains(&OsString::from(n)));
        match found {
            Some(n) => paths.push(folder.join(n)),
            None => {
                return Err(BundleError::MissingFrame {
                    dir: fd.clone().into(),
                    frame: i,
                    expected: format!("{i:06}.png or {i:06}.jpg").into(),
                    path: folder.into(),
                });
            }
        }
    }
    if let Some(first) = paths.first()
        && first.extension().is_some_and(|e| e == "png")
    {
        let dims = match src {
            Source::Dir => image::ImageReader::open(first)
                .map_err(|e| e.to_string())
                .and_then(|r| r.into_dimensions().map_err(|e| e.to_string())),
            Source::Memory(_) => {
                let rel = format!("{}/{}", fd.trim_end_matches('/'), frame_name(first));
                src.read(dir, &rel)
                    .map_err(|e| e.to_string())
                    .and_then(|b| {
                        image::ImageReader::new(std::io::Cursor::new(b))
                            .with_guessed_format()
                            .map_err(|e| e.to_string())
                    })
                    .and_then(|r| r.into_dimensions().map_err(|e| e.to_string()))
            }
        };
        let bad = |message: String| BundleError::BadFrame {
            file: format!("{fd}/000000.png").into(),
            frame: 0,
            message: Box::<str>::from(message),
            path: first.clone().into(),
        };
        match dims {
            Err(m) => return Err(bad(format!("cannot read the PNG header: {m}"))),
            Ok((w, h)) => {
                let [iw, ih] = meta.image_size;
                if (w as usize, h as usize) != (iw, ih) {
                    return Err(bad(format!(
                        "expected {iw}×{ih} (clip.toml image_size = [{iw}, {ih}]), found an image of {w}×{h}"
                    )));
                }
            }
        }
    }
    Ok(Some(FrameFiles { paths }))
}

fn frame_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}
