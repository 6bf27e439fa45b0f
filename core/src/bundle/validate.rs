//! Validation of an in-memory [`Clip`], shared by the reader (after parsing) and the writer
//! (before writing), so that a writer cannot produce a bundle the reader rejects.

use std::collections::HashSet;
use std::path::Path;

use super::{BundleError, Clip, ClipMeta, FORMAT_V1, SMPLX_PARAM_NAMES};
use crate::skeleton::{BODY_JOINT_NAMES, NUM_BODY_JOINTS};

pub(crate) const CLIP_TOML: &str = "clip.toml";
pub(crate) const SCENE: &str = "scene.npz";
pub(crate) const MASKS: &str = "masks.npz";
pub(crate) const HUMAN: &str = "human.npz";
pub(crate) const GROUND_TRUTH: &str = "ground_truth.npz";

/// Largest deviation from [0, 0, 0, 1] allowed in the bottom row of a rigid transform.
const BOTTOM_ROW_TOL: f64 = 1e-6;
/// Largest |RᵀR − I| entry allowed for a rotation.
const ORTHONORMAL_TOL: f64 = 1e-3;

/// The dimension notes used in shape messages.
pub(crate) struct Notes {
    pub t: String,
    pub thw: String,
    pub tv: String,
    pub tj: String,
    pub tk: String,
}

impl Notes {
    pub(crate) fn new(meta: &ClipMeta, v: Option<usize>) -> Notes {
        let t = format!("T from clip.toml frames = {}", meta.frames);
        let v = match v {
            Some(v) => format!(", V from vertices = {v}"),
            None => String::new(),
        };
        Notes {
            thw: format!(
                "{t}, H, W from clip.toml depth_size = [{}, {}]",
                meta.depth_w(),
                meta.depth_h()
            ),
            tv: format!("{t}{v}"),
            tj: format!(
                "{t}, J from clip.toml joint_names = {}",
                meta.joint_names.len()
            ),
            tk: format!(
                "{t}, K from clip.toml keypoint_joints = {}",
                meta.keypoint_joints.len()
            ),
            t,
        }
    }
}

fn invalid(
    dir: &Path,
    file: &str,
    key: &str,
    frame: Option<usize>,
    message: String,
) -> BundleError {
    BundleError::InvalidValue {
        file: file.to_string().into(),
        key: key.to_string().into(),
        frame,
        message: message.into(),
        path: dir.join(file).into(),
    }
}

/// Semantic checks of `clip.toml` (the types are checked while parsing).
pub(crate) fn validate_meta(meta: &ClipMeta, dir: &Path) -> Result<(), BundleError> {
    let inv = |key: &str, message: String| invalid(dir, CLIP_TOML, key, None, message);
    if meta.format != FORMAT_V1 {
        return Err(BundleError::UnknownFormat {
            found: meta.format.clone().into(),
            path: dir.join(CLIP_TOML).into(),
        });
    }
    if !(meta.fps.is_finite() && meta.fps > 0.0) {
        return Err(inv(
            "fps",
            format!("expected a finite number > 0, found {}", meta.fps),
        ));
    }
    if meta.frames == 0 {
        return Err(inv("frames", "expected at least 1 frame, found 0".into()));
    }
    for (key, size) in [
        ("depth_size", meta.depth_size),
        ("image_size", meta.image_size),
    ] {
        if size[0] == 0 || size[1] == 0 {
            return Err(inv(
                key,
                format!(
                    "expected [W, H] with W, H ≥ 1, found [{}, {}]",
                    size[0], size[1]
                ),
            ));
        }
    }
    for (i, expected) in BODY_JOINT_NAMES.iter().enumerate() {
        let found = meta.joint_names.get(i);
        if found.map(String::as_str) != Some(*expected) {
            return Err(BundleError::JointNames {
                index: i,
                expected: expected.to_string().into(),
                found: found.map(|f| f.as_str().into()),
                path: dir.join(CLIP_TOML).into(),
            });
        }
    }
    let mut seen = HashSet::new();
    for (i, name) in meta.joint_names.iter().enumerate().skip(NUM_BODY_JOINTS) {
        if name.is_empty() {
            return Err(inv(
                "joint_names",
                format!("index {i}: expected a joint name, found an empty string"),
            ));
        }
        if BODY_JOINT_NAMES.contains(&name.as_str()) || !seen.insert(name.as_str()) {
            return Err(inv(
                "joint_names",
                format!(
                    "index {i}: expected a joint name not used before, found \"{name}\" a second time"
                ),
            ));
        }
    }
    let j = meta.joint_names.len();
    for (k, &joint) in meta.keypoint_joints.iter().enumerate() {
        if joint >= j {
            return Err(inv(
                "keypoint_joints",
                format!(
                    "keypoint {k} maps to joint index {joint}, expected < J = {j} (joint_names)"
                ),
            ));
        }
    }
    for (key, value) in [("frames_dir", &meta.frames_dir), ("video", &meta.video)] {
        if value.as_deref() == Some("") {
            return Err(inv(
                key,
                "expected a relative path, found an empty string".into(),
            ));
        }
    }
    Ok(())
}

/// Multi-index of flat index `i` in a C-order array of `shape`.
pub(crate) fn unravel(mut i: usize, shape: &[usize]) -> Vec<usize> {
    let mut idx = vec![0; shape.len()];
    for k in (0..shape.len()).rev() {
        let d = shape[k].max(1);
        idx[k] = i % d;
        i /= d;
    }
    idx
}

/// Fails on the first non-finite value; `framed` = the first dimension is the frame.
pub(crate) fn check_finite<T: Copy + Into<f64>>(
    dir: &Path,
    file: &str,
    key: &str,
    data: &[T],
    shape: &[usize],
    framed: bool,
) -> Result<(), BundleError> {
    let Some(flat) = data.iter().position(|&v| !v.into().is_finite()) else {
        return Ok(());
    };
    let idx = unravel(flat, shape);
    let (frame, element) = if framed && !idx.is_empty() {
        (Some(idx[0]), idx[1..].to_vec())
    } else {
        (None, idx)
    };
    Err(BundleError::NonFinite {
        file: file.to_string().into(),
        key: key.to_string().into(),
        value: data[flat].into(),
        frame,
        element,
        flat_index: flat,
        path: dir.join(file).into(),
    })
}

fn check_len(
    dir: &Path,
    file: &str,
    key: &str,
    len: usize,
    expected: &[usize],
    note: &str,
) -> Result<(), BundleError> {
    let want = expected.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
    if want == Some(len) {
        return Ok(());
    }
    Err(BundleError::WrongShape {
        file: file.to_string().into(),
        key: key.to_string().into(),
        expected: expected.to_vec(),
        found: vec![len],
        note: format!("{note}; the in-memory array holds {len} elements").into(),
        path: dir.join(file).into(),
    })
}

/// Why `m` is not a rigid transform, if it is not (finiteness checked by the caller).
pub(crate) fn rigid_problem(m: &[[f64; 4]; 4]) -> Option<String> {
    let bottom = [0.0, 0.0, 0.0, 1.0];
    if m[3]
        .iter()
        .zip(bottom)
        .any(|(a, b)| (a - b).abs() > BOTTOM_ROW_TOL)
    {
        return Some(format!(
            "bottom row: expected [0, 0, 0, 1], found {:?}",
            m[3]
        ));
    }
    let r = [
        [m[0][0], m[0][1], m[0][2]],
        [m[1][0], m[1][1], m[1][2]],
        [m[2][0], m[2][1], m[2][2]],
    ];
    rotation_problem(&r).map(|p| format!("rotation part {p}"))
}

/// Why `r` is not a rotation (orthonormal, determinant +1), if it is not (finiteness
/// checked by the caller).
pub(crate) fn rotation_problem(r: &[[f64; 3]; 3]) -> Option<String> {
    let mut worst: f64 = 0.0;
    for a in 0..3 {
        for b in 0..3 {
            let dot: f64 = (0..3).map(|k| r[k][a] * r[k][b]).sum();
            let want = if a == b { 1.0 } else { 0.0 };
            worst = worst.max((dot - want).abs());
        }
    }
    if worst > ORTHONORMAL_TOL {
        return Some(format!(
            "is not orthonormal: expected max |RᵀR − I| ≤ {ORTHONORMAL_TOL:e}, found {worst:.3e}"
        ));
    }
    let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
    if det < 0.0 {
        return Some(format!(
            "is a reflection: expected determinant +1, found {det:.4}"
        ));
    }
    None
}

/// A depth pixel that measured something (DESIGN.md: ≤ 0 or non-finite = invalid).
pub(crate) fn valid_depth(d: f32) -> bool {
    d.is_finite() && d > 0.0
}

fn intrinsics_problem(k: &[[f64; 3]; 3]) -> Option<String> {
    if k[0][0] <= 0.0 || k[1][1] <= 0.0 {
        return Some(format!(
            "expected fx = K[0][0] > 0 and fy = K[1][1] > 0, found fx = {}, fy = {}",
            k[0][0], k[1][1]
        ));
    }
    if k[1][0].abs() > BOTTOM_ROW_TOL {
        return Some(format!("expected K[1][0] = 0, found {}", k[1][0]));
    }
    if k[2]
        .iter()
        .zip([0.0, 0.0, 1.0])
        .any(|(a, b)| (a - b).abs() > BOTTOM_ROW_TOL)
    {
        return Some(format!("bottom row: expected [0, 0, 1], found {:?}", k[2]));
    }
    None
}

/// The clip's sizes, as [`validate_clip`]'s checkers use them.
#[derive(Clone, Copy)]
struct Dims {
    /// Frames T.
    t: usize,
    /// Depth width and height.
    w: usize,
    h: usize,
    /// Joints J, keypoints K, vertices V.
    j: usize,
    k: usize,
    v: usize,
}

/// Checks everything DESIGN.md requires of a clip: shapes, frame counts, finiteness,
/// index ranges, labels, rigid cameras, a valid K. `dir` is the bundle folder the clip is
/// (or will be) stored in; it is only used to name files in errors.
pub fn validate_clip(clip: &Clip, dir: &Path) -> Result<(), BundleError> {
    let meta = &clip.meta;
    validate_meta(meta, dir)?;
    let d = Dims {
        t: meta.frames,
        w: meta.depth_w(),
        h: meta.depth_h(),
        j: meta.joint_names.len(),
        k: meta.keypoint_joints.len(),
        v: clip.human.num_vertices,
    };
    let notes = Notes::new(meta, Some(d.v));
    validate_scene(clip, dir, d, &notes)?;
    validate_masks(clip, dir, d, &notes)?;
    validate_human(clip, dir, d, &notes)?;
    validate_ground_truth(clip, dir, d, &notes)?;
    validate_frames(clip, dir, d, &notes)
}

/// scene.npz: depth, confidence, cameras, K.
fn validate_scene(clip: &Clip, dir: &Path, d: Dims, notes: &Notes) -> Result<(), BundleError> {
    let Dims { t, w, h, .. } = d;
    let s = &clip.scene;
    check_len(dir, SCENE, "depth", s.depth.len(), &[t, h, w], &notes.thw)?;
    // Non-finite or ≤ 0 depth is an invalid pixel (DESIGN.md), skipped by every consumer;
    // a clip without a single valid pixel has no scene at all.
    if !s.depth.iter().any(|&d| valid_depth(d)) {
        let nan = s.depth.iter().filter(|d| d.is_nan()).count();
        let inf = s.depth.iter().filter(|d| d.is_infinite()).count();
        return Err(invalid(
            dir,
            SCENE,
            "depth",
            None,
            format!(
                "expected at least one valid pixel (finite and > 0) in the clip, found none in \
                 any of the {t} frames ({} pixels: {nan} NaN, {inf} infinite, {} ≤ 0)",
                s.depth.len(),
                s.depth.len() - nan - inf
            ),
        ));
    }
    if let Some(conf) = &s.conf {
        check_len(dir, SCENE, "conf", conf.len(), &[t, h, w], &notes.thw)?;
        // Confidence is compared with a threshold: a NaN would silently pass as trusted.
        check_finite(dir, SCENE, "conf", conf, &[t, h, w], true)?;
    }
    check_len(
        dir,
        SCENE,
        "cam_to_world",
        s.world_from_camera.len() * 16,
        &[t, 4, 4],
        &notes.t,
    )?;
    check_finite(
        dir,
        SCENE,
        "cam_to_world",
        s.world_from_camera.as_flattened().as_flattened(),
        &[t, 4, 4],
        true,
    )?;
    for (f, m) in s.world_from_camera.iter().enumerate() {
        if let Some(msg) = rigid_problem(m) {
            return Err(invalid(dir, SCENE, "cam_to_world", Some(f), msg));
        }
    }
    check_finite(
        dir,
        SCENE,
        "intrinsics",
        s.intrinsics.as_flattened(),
        &[3, 3],
        false,
    )?;
    if let Some(msg) = intrinsics_problem(&s.intrinsics) {
        return Err(invalid(dir, SCENE, "intrinsics", None, msg));
    }
    Ok(())
}

/// masks.npz: the person mask.
fn validate_masks(clip: &Clip, dir: &Path, d: Dims, notes: &Notes) -> Result<(), BundleError> {
    let Dims { t, w, h, .. } = d;
    let person = &clip.masks.person;
    check_len(dir, MASKS, "person", person.len(), &[t, h, w], &notes.thw)?;
    if let Some(i) = person.iter().position(|&m| m > 1) {
        let px = i % (w * h).max(1);
        return Err(invalid(
            dir,
            MASKS,
            "person",
            Some(i / (w * h).max(1)),
            format!(
                "pixel (x = {}, y = {}) has value {}, expected 0 or 1",
                px % w.max(1),
                px / w.max(1),
                person[i]
            ),
        ));
    }
    // Frames without the person only warn ([`frame_warnings`]); a clip without the person
    // in any frame is a failed track.
    if !person.contains(&1) {
        return Err(invalid(
            dir,
            MASKS,
            "person",
            None,
            format!(
                "expected the tracked person (value 1) in at least one frame, found an empty \
                 mask (no pixel = 1) in all {t} frames"
            ),
        ));
    }
    Ok(())
}

/// human.npz: vertices, faces, joints, keypoints, parts, SMPL-X parameters.
fn validate_human(clip: &Clip, dir: &Path, d: Dims, notes: &Notes) -> Result<(), BundleError> {
    let Dims { t, j, k, v, .. } = d;
    let hu = &clip.human;
    if v == 0 {
        return Err(invalid(
            dir,
            HUMAN,
            "vertices",
            None,
            "expected at least 1 vertex, found V = 0".into(),
        ));
    }
    check_len(
        dir,
        HUMAN,
        "vertices",
        hu.vertices.len(),
        &[t, v, 3],
        &notes.tv,
    )?;
    check_finite(dir, HUMAN, "vertices", &hu.vertices, &[t, v, 3], true)?;
    for (f, face) in hu.faces.iter().enumerate() {
        if let Some(c) = face.iter().position(|&i| i as usize >= v) {
            return Err(invalid(
                dir,
                HUMAN,
                "faces",
                None,
                format!(
                    "face {f} corner {c} has vertex index {}, expected < V = {v}",
                    face[c]
                ),
            ));
        }
    }
    check_len(dir, HUMAN, "joints", hu.joints.len(), &[t, j, 3], &notes.tj)?;
    check_finite(dir, HUMAN, "joints", &hu.joints, &[t, j, 3], true)?;
    check_len(
        dir,
        HUMAN,
        "keypoints_2d",
        hu.keypoints_2d.len(),
        &[t, k, 3],
        &notes.tk,
    )?;
    check_finite(
        dir,
        HUMAN,
        "keypoints_2d",
        &hu.keypoints_2d,
        &[t, k, 3],
        true,
    )?;
    check_len(dir, HUMAN, "transl", hu.transl.len() * 3, &[t, 3], &notes.t)?;
    check_finite(
        dir,
        HUMAN,
        "transl",
        hu.transl.as_flattened(),
        &[t, 3],
        true,
    )?;
    if let Some(parts) = &hu.vertex_part {
        check_len(dir, HUMAN, "vertex_part", parts.len(), &[v], &notes.tv)?;
        if let Some(i) = parts.iter().position(|&p| p > 5) {
            return Err(invalid(
                dir,
                HUMAN,
                "vertex_part",
                None,
                format!(
                    "vertex {i} has part {}, expected 0..=5 (0 none, 1 left foot, 2 right foot, 3 left hand, 4 right hand, 5 other contact)",
                    parts[i]
                ),
            ));
        }
    }
    let mut seen = HashSet::new();
    for p in &hu.smplx_params {
        if !SMPLX_PARAM_NAMES.contains(&p.name.as_str()) {
            return Err(invalid(
                dir,
                HUMAN,
                &p.name,
                None,
                format!(
                    "not a SMPL-X parameter name, expected one of {}",
                    SMPLX_PARAM_NAMES.join(" ")
                ),
            ));
        }
        if !seen.insert(p.name.as_str()) {
            return Err(invalid(
                dir,
                HUMAN,
                &p.name,
                None,
                "parameter given twice".into(),
            ));
        }
        check_len(dir, HUMAN, &p.name, p.data.len(), &p.shape, "its own shape")?;
        let per_frame = p.shape.len() >= 2 && p.shape[0] == t;
        check_finite(dir, HUMAN, &p.name, &p.data, &p.shape, per_frame)?;
        if p.name == "betas" {
            continue; // any shape: [10], [1, 10] or [T, 10]
        }
        // Poses and expressions are per frame (the trim and the export cut them by frame).
        if !per_frame {
            return Err(invalid(
                dir,
                HUMAN,
                &p.name,
                None,
                format!(
                    "expected a per-frame array of shape [{t}, …] ({}), found shape {:?}",
                    notes.t, p.shape
                ),
            ));
        }
        // Poses stored as rotation matrices [T, …, 3, 3] must be rotations.
        let rank = p.shape.len();
        if p.name != "expression" && rank >= 3 && p.shape[rank - 2..] == [3, 3] {
            for (i, m) in p.data.chunks_exact(9).enumerate() {
                let r = [0, 1, 2].map(|a| [0, 1, 2].map(|b| f64::from(m[3 * a + b])));
                if let Some(problem) = rotation_problem(&r) {
                    let idx = unravel(i, &p.shape[..rank - 2]);
                    let which = if idx.len() > 1 {
                        format!("rotation matrix {:?}", &idx[1..])
                    } else {
                        "the rotation matrix".into()
                    };
                    return Err(invalid(
                        dir,
                        HUMAN,
                        &p.name,
                        Some(idx[0]),
                        format!("{which} {problem}"),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// ground_truth.npz (when the clip has one).
fn validate_ground_truth(
    clip: &Clip,
    dir: &Path,
    d: Dims,
    notes: &Notes,
) -> Result<(), BundleError> {
    let Dims { t, j, .. } = d;
    if let Some(gt) = &clip.ground_truth {
        let g = GROUND_TRUTH;
        check_len(
            dir,
            g,
            "joints_world",
            gt.joints_world.len(),
            &[t, j, 3],
            &notes.tj,
        )?;
        check_finite(dir, g, "joints_world", &gt.joints_world, &[t, j, 3], true)?;
        let n = gt.scene_points.len();
        check_finite(
            dir,
            g,
            "scene_points",
            gt.scene_points.as_flattened(),
            &[n, 3],
            false,
        )?;
        check_finite(dir, g, "scale", &[gt.scale], &[], false)?;
        if gt.scale <= 0.0 {
            return Err(invalid(
                dir,
                g,
                "scale",
                None,
                format!("expected a scale > 0, found {}", gt.scale),
            ));
        }
        check_finite(
            dir,
            g,
            "world_from_pi3",
            gt.world_from_pi3.as_flattened(),
            &[4, 4],
            false,
        )?;
        if let Some(msg) = rigid_problem(&gt.world_from_pi3) {
            return Err(invalid(dir, g, "world_from_pi3", None, msg));
        }
    }
    Ok(())
}

/// the frame files.
fn validate_frames(clip: &Clip, dir: &Path, d: Dims, notes: &Notes) -> Result<(), BundleError> {
    let meta = &clip.meta;
    let Dims { t, .. } = d;
    if let Some(frames) = &clip.frames {
        let Some(fd) = &meta.frames_dir else {
            return Err(invalid(
                dir,
                CLIP_TOML,
                "frames_dir",
                None,
                "the clip has frame files but frames_dir is not set".into(),
            ));
        };
        if frames.paths.len() != t {
            return Err(BundleError::WrongShape {
                file: format!("{fd}/").into(),
                key: "frames".into(),
                expected: vec![t],
                found: vec![frames.paths.len()],
                note: notes.t.clone().into(),
                path: dir.join(fd).into(),
            });
        }
    }
    Ok(())
}

/// Frame numbers as ranges: `1, 3–5, 9` (the frames sorted, each once).
pub fn frame_ranges(frames: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < frames.len() {
        let mut j = i;
        while j + 1 < frames.len() && frames[j + 1] == frames[j] + 1 {
            j += 1;
        }
        out.push(if j == i {
            frames[i].to_string()
        } else {
            format!("{}–{}", frames[i], frames[j])
        });
        i = j + 1;
    }
    out.join(", ")
}

/// Warnings about single frames of a valid clip ([`validate_clip`] rejects a clip where
/// every frame has the problem): frames whose mask has no person pixel, frames without a
/// valid depth pixel.
pub(crate) fn frame_warnings(clip: &Clip) -> Vec<String> {
    let t = clip.meta.frames;
    let n = clip.meta.depth_pixels();
    let mut out = Vec::new();
    if n == 0 {
        return out;
    }
    let empty: Vec<usize> = clip
        .masks
        .person
        .chunks_exact(n)
        .enumerate()
        .filter(|(_, m)| !m.contains(&1))
        .map(|(f, _)| f)
        .collect();
    if !empty.is_empty() {
        out.push(format!(
            "{MASKS}: key \"person\": no person pixel in frame(s) {} ({} of {t}): the \
             person's depth is not used there, and any of the person seen there stays in the \
             scene",
            frame_ranges(&empty),
            empty.len()
        ));
    }
    let no_depth: Vec<usize> = clip
        .scene
        .depth
        .chunks_exact(n)
        .enumerate()
        .filter(|(_, d)| !d.iter().any(|&x| valid_depth(x)))
        .map(|(f, _)| f)
        .collect();
    if !no_depth.is_empty() {
        out.push(format!(
            "{SCENE}: key \"depth\": no valid pixel (finite and > 0) in frame(s) {} ({} of \
             {t}): those frames add nothing to the scene",
            frame_ranges(&no_depth),
            no_depth.len()
        ));
    }
    out
}
