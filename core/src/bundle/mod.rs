//! Clip bundle, version 1 (DESIGN.md "◆ Clip bundle, version 1"): typed data, reader, writer.
//!
//! A bundle is a folder with `clip.toml`, `scene.npz`, `masks.npz`, `human.npz`, optionally
//! `ground_truth.npz` and a `frames/` folder of images. Arrays are kept flat, row-major
//! (C order), exactly as they are stored; the shape is given by [`ClipMeta`].
//!
//! Reading validates every key, dtype, shape, frame count and finiteness and returns a
//! [`BundleError`] that names the file, the key, what was expected and what was found.
//! NaN or infinity is an error everywhere except in `depth`, where (with ≤ 0) it marks an
//! invalid pixel (DESIGN.md) that every consumer skips. A frame whose mask has no person
//! pixel (the tracker lost the person) or whose depth has no valid pixel loads with a
//! warning naming the frames; a clip where every frame is so is rejected.

mod error;
mod read;
#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests;
mod trim;
mod validate;
mod write;

pub use error::BundleError;
pub use read::{
    BundleFiles, ScoringInputs, read_bundle, read_bundle_from_files, read_bundle_with_warnings,
    read_clip_meta, read_scoring_inputs, slash_path,
};
pub use trim::{TrimError, check_trim, ping_pong_order};
pub use validate::{frame_ranges, validate_clip};
pub use write::write_bundle;

use serde::{Deserialize, Serialize};

/// The only `format` value this reader accepts.
pub const FORMAT_V1: &str = "meshmimic-clip/1";

/// `human.npz` keys passed through as SMPL-X parameters ([`HumanArrays::smplx_params`]):
/// the three DESIGN.md names, then the other standard SMPL-X parameters.
pub const SMPLX_PARAM_NAMES: [&str; 9] = [
    "betas",
    "global_orient",
    "body_pose",
    "left_hand_pose",
    "right_hand_pose",
    "jaw_pose",
    "leye_pose",
    "reye_pose",
    "expression",
];

/// Accepted frame file extensions in `frames_dir`, in lookup order.
pub const FRAME_EXTENSIONS: [&str; 3] = ["png", "jpg", "jpeg"];

/// `clip.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClipMeta {
    /// Always [`FORMAT_V1`].
    pub format: String,
    /// Free text.
    pub name: String,
    /// Frames per second of the clip.
    pub fps: f64,
    /// Number of frames `T`.
    pub frames: usize,
    /// `[W, H]` of depth and masks.
    pub depth_size: [usize; 2],
    /// `[W, H]` of `frames/` and `keypoints_2d`.
    pub image_size: [usize; 2],
    /// `J` joint names; the 22 SMPL-X body joints first.
    pub joint_names: Vec<String>,
    /// For each 2D keypoint, its joint index.
    pub keypoint_joints: Vec<usize>,
    /// Optional folder of frames `000000.png` / `.jpg`, relative to the bundle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames_dir: Option<String>,
    /// Optional video file, relative to the bundle (alternative to `frames_dir`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub video: Option<String>,
}

impl ClipMeta {
    /// Depth width `W`.
    pub fn depth_w(&self) -> usize {
        self.depth_size[0]
    }
    /// Depth height `H`.
    pub fn depth_h(&self) -> usize {
        self.depth_size[1]
    }
    /// Pixels per depth frame, `H·W`.
    pub fn depth_pixels(&self) -> usize {
        self.depth_size[0] * self.depth_size[1]
    }
}

/// `scene.npz`: the π³ output.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneArrays {
    /// `depth` f32 [T,H,W], depth along camera z in π³ units; ≤ 0 or non-finite = invalid.
    pub depth: Vec<f32>,
    /// `conf` f32 [T,H,W], optional, higher = better.
    pub conf: Option<Vec<f32>>,
    /// `cam_to_world` [T,4,4] (stored f32 or f64, held as f64), OpenCV camera, π³ units.
    pub world_from_camera: Vec<[[f64; 4]; 4]>,
    /// `intrinsics` [3,3] (stored f32 or f64), K at depth resolution.
    pub intrinsics: [[f64; 3]; 3],
}

/// `masks.npz`.
#[derive(Clone, Debug, PartialEq)]
pub struct MaskArrays {
    /// `person` u8 [T,H,W], 1 = the tracked person.
    pub person: Vec<u8>,
}

/// `human.npz`: SAM-3D-Body converted to SMPL-X, posed, in each frame's camera, metres.
#[derive(Clone, Debug, PartialEq)]
pub struct HumanArrays {
    /// Number of vertices `V`.
    pub num_vertices: usize,
    /// `vertices` f32 [T,V,3], camera frame.
    pub vertices: Vec<f32>,
    /// `faces` [F,3] (stored i32 or u32), indices into V.
    pub faces: Vec<[u32; 3]>,
    /// `joints` f32 [T,J,3], camera frame.
    pub joints: Vec<f32>,
    /// `keypoints_2d` f32 [T,K,3]: u, v (image pixels), confidence.
    pub keypoints_2d: Vec<f32>,
    /// `transl` f32 [T,3]: pelvis position in the camera frame.
    pub transl: Vec<[f32; 3]>,
    /// `vertex_part` u8 [V], optional (see [`crate::skeleton::VertexPart`]).
    pub vertex_part: Option<Vec<u8>>,
    /// Optional SMPL-X parameters, passed through untouched: (key, shape, data).
    pub smplx_params: Vec<NamedArray>,
}

/// An f32 array carried through without interpretation.
#[derive(Clone, Debug, PartialEq)]
pub struct NamedArray {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// `ground_truth.npz`: optional, for benchmarks.
#[derive(Clone, Debug, PartialEq)]
pub struct GroundTruth {
    /// `joints_world` f32 [T,J,3], metric, export frame (z-up).
    pub joints_world: Vec<f32>,
    /// `scene_points` f32 [N,3], same frame.
    pub scene_points: Vec<[f32; 3]>,
    /// `scale` f64 []: true metric scale α* of the π³ units.
    pub scale: f64,
    /// `world_from_pi3` f64 [4,4]: rigid transform from α*-scaled π³ world to the export frame.
    pub world_from_pi3: [[f64; 4]; 4],
}

/// The frames of a clip, as found on disk (loaded lazily, one at a time).
#[derive(Clone, Debug, PartialEq)]
pub struct FrameFiles {
    /// Absolute or bundle-relative paths, one per frame, in order.
    pub paths: Vec<std::path::PathBuf>,
}

/// A whole clip bundle in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct Clip {
    pub meta: ClipMeta,
    pub scene: SceneArrays,
    pub masks: MaskArrays,
    pub human: HumanArrays,
    pub ground_truth: Option<GroundTruth>,
    /// Present when `frames_dir` is set and every frame file exists.
    pub frames: Option<FrameFiles>,
}
