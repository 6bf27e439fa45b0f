//! Scoring a result folder (or the naive input) against a clip's ground truth
//! (DESIGN.md "Evaluation protocol").

use crate::bundle::{Clip, GroundTruth, ScoringInputs};
use crate::geometry::{IcpOptions, Similarity};
use crate::mesh::{ObjError, TriangleMesh};
use crate::metrics::{
    ChamferAlignment, JointTrack, Metrics, MetricsError, chamfer, w_mpjpe_mm, wa_mpjpe_mm,
};
use crate::npz::{Compression, Dim, NpzError, NpzReader, NpzWriter};
use nalgebra::{Matrix3, Matrix4, Point3, Vector3};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Spacing of the samples taken on a predicted terrain mesh, metres (finer than the 2 cm voxel).
pub const TERRAIN_SAMPLE_SPACING_M: f64 = 0.015;

/// Depth range of the region scored by Chamfer, metres: the reach of the ground-truth
/// scan (the synthetic clips' LiDAR-like `scene_points` stop at this range too).
pub const SCAN_RANGE_M: f64 = 10.0;

/// Cell size of the crop's camera cull (m).
const CULL_CELL_M: f64 = 0.5;

/// The crop looks through every this-many-th camera of a clip.
pub const CROP_STRIDE: usize = 5;

/// One camera of the crop: `cam_to_world` (π³ units), its depth map and its person mask.
pub type CropView<'a> = ([[f64; 4]; 4], &'a [f32], &'a [u8]);

/// What the Chamfer's crop needs of a clip: the intrinsics, the depth size, and every
/// [`CROP_STRIDE`]-th frame's camera, depth map and person mask.
pub struct CropViews<'a> {
    pub intrinsics: [[f64; 3]; 3],
    /// Depth width and height.
    pub size: [usize; 2],
    /// Per kept frame, its view.
    pub views: Vec<CropView<'a>>,
}

impl<'a> CropViews<'a> {
    /// A whole clip's views.
    pub fn of_clip(clip: &'a Clip) -> Self {
        let (w, h) = (clip.meta.depth_w(), clip.meta.depth_h());
        let n = w * h;
        Self {
            intrinsics: clip.scene.intrinsics,
            size: [w, h],
            views: (0..clip.meta.frames)
                .step_by(CROP_STRIDE)
                .map(|t| {
                    (
                        clip.scene.world_from_camera[t],
                        &clip.scene.depth[t * n..(t + 1) * n],
                        &clip.masks.person[t * n..(t + 1) * n],
                    )
                })
                .collect(),
        }
    }

    /// The views of [`crate::bundle::read_scoring_inputs`] read with [`CROP_STRIDE`].
    pub fn of_inputs(s: &'a ScoringInputs) -> Self {
        let (w, h) = (s.meta.depth_w(), s.meta.depth_h());
        let n = w * h;
        Self {
            intrinsics: s.intrinsics,
            size: [w, h],
            views: s
                .frames
                .iter()
                .enumerate()
                .map(|(k, &t)| {
                    (
                        s.world_from_camera[t],
                        &s.depth[k * n..(k + 1) * n],
                        &s.person[k * n..(k + 1) * n],
                    )
                })
                .collect(),
        }
    }
}

/// Errors of evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("the clip has no ground_truth.npz, so there is nothing to score against: {}", .0.display())]
    NoGroundTruth(PathBuf),
    #[error(transparent)]
    Npz(#[from] NpzError),
    #[error(transparent)]
    Obj(#[from] ObjError),
    #[error("{0}")]
    Metrics(#[from] MetricsError),
    #[error("{what}: {}", .path.display())]
    Result { path: PathBuf, what: String },
}

/// A prediction to score: joints (frame-major) and optionally scene points.
#[derive(Clone, Debug)]
pub struct Prediction {
    pub joints: Vec<Vector3<f64>>,
    pub joints_per_frame: usize,
    pub scene_points: Option<Vec<Vector3<f64>>>,
    /// A rigid transform that brings the prediction's scene roughly into the truth's
    /// frame before ICP refines it (identity for results already in the export frame).
    pub scene_initial_alignment: Similarity,
}

/// The optimised human of an export folder (`human.npz`, DESIGN.md "◆ Export folder").
#[derive(Clone, Debug, PartialEq)]
pub struct ExportHuman {
    pub joint_names: Vec<String>,
    /// (T·J) joints, export frame, metres.
    pub joints: Vec<[f32; 3]>,
    /// V: the vertices of a frame (they are not held here: [`ExportHuman::write`] takes
    /// them a frame at a time).
    pub num_vertices: usize,
    pub faces: Vec<[u32; 3]>,
    pub scale: f64,
    /// (T) global translation of the body (pelvis), export frame.
    pub translations: Vec<[f32; 3]>,
}

/// One frame's vertices for [`ExportHuman::write`]: `vertices(t)` (V points, export frame,
/// metres).
pub type ExportVertices<'a> = dyn Fn(usize) -> Vec<[f32; 3]> + Sync + 'a;

/// Frames of vertices made at once (in parallel) while `human.npz` is written.
const VERTEX_BATCH_FRAMES: usize = 64;

/// Joints and vertices of every frame, frame-major.
pub type JointsAndVertices = (Vec<Vector3<f64>>, Vec<Vector3<f64>>);

/// The first non-finite coordinate of frame-major points (`per_frame` a frame): (frame,
/// point within the frame, coordinate, value).
fn non_finite_point(points: &[[f32; 3]], per_frame: usize) -> Option<(usize, usize, usize, f32)> {
    let i = points
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite()))?;
    let c = points[i].iter().position(|c| !c.is_finite()).unwrap_or(0);
    let per_frame = per_frame.max(1);
    Some((i / per_frame, i % per_frame, c, points[i][c]))
}

impl ExportHuman {
    /// Checks what [`ExportHuman::write`] would write, the vertices aside (they are checked
    /// as they are made): counts (T·J joints, T translations), face indices below V, every
    /// coordinate finite, scale finite and > 0. The error names `path`, the key, the frame
    /// and the joint.
    pub fn check(&self, path: &Path) -> Result<(), NpzError> {
        let j = self.joint_names.len();
        let t = self.translations.len();
        let v = self.num_vertices;
        let bad = |key: &str, message: String| NpzError::InvalidArray {
            path: path.to_path_buf(),
            key: key.to_string(),
            message,
        };
        let len = self.joints.len();
        if len != t * j {
            return Err(bad(
                "joints",
                format!(
                    "expected {} points (T·J, T = {t} translations), found {len}",
                    t * j
                ),
            ));
        }
        for (key, points, per) in [
            ("joints", &self.joints, j),
            ("translations", &self.translations, 1),
        ] {
            if let Some((frame, k, c, value)) = non_finite_point(points, per) {
                let point = match key {
                    "joints" => match self.joint_names.get(k) {
                        Some(name) => format!(", joint {k} \"{name}\""),
                        None => format!(", joint {k}"),
                    },
                    _ => String::new(),
                };
                let coord = ["x", "y", "z"][c];
                return Err(bad(
                    key,
                    format!(
                        "expected finite coordinates, found {value} at frame {frame}{point}, {coord}"
                    ),
                ));
            }
        }
        if let Some((f, face)) = self
            .faces
            .iter()
            .enumerate()
            .find(|(_, f)| f.iter().any(|&i| i as usize >= v))
        {
            return Err(bad(
                "faces",
                format!("expected vertex indices < V = {v}, found face {f} = {face:?}"),
            ));
        }
        if !(self.scale.is_finite() && self.scale > 0.0) {
            return Err(bad(
                "scale",
                format!("expected a finite scale > 0, found {}", self.scale),
            ));
        }
        Ok(())
    }

    /// Writes `human.npz`, after [`ExportHuman::check`]; `vertices(t)` gives frame `t`'s
    /// vertices, made a batch of frames at a time (in parallel) and written as they come,
    /// so a long clip's vertices are never all in memory. A frame with the wrong count or a
    /// non-finite coordinate stops the write (the error names the frame and the vertex);
    /// nothing is created when anything fails.
    pub fn write(&self, path: &Path, vertices: &ExportVertices<'_>) -> Result<(), NpzError> {
        self.check(path)?;
        let j = self.joint_names.len();
        let t = self.translations.len();
        let v = self.num_vertices;
        let mut w = NpzWriter::create(path)?;
        let flat = |v: &[[f32; 3]]| v.iter().flatten().copied().collect::<Vec<f32>>();
        w.write(
            "joints",
            &[t, j, 3],
            &flat(&self.joints),
            Compression::Deflate(1),
        )?;
        w.write_strings("joint_names", &[j], &self.joint_names, Compression::Stored)?;
        let batch = |b: usize| -> Result<Vec<f32>, NpzError> {
            let frames = b * VERTEX_BATCH_FRAMES..((b + 1) * VERTEX_BATCH_FRAMES).min(t);
            let made: Vec<Vec<[f32; 3]>> = frames.clone().into_par_iter().map(vertices).collect();
            let mut out = Vec::with_capacity(made.len() * v * 3);
            for (f, points) in frames.zip(made) {
                let bad = |message: String| NpzError::InvalidArray {
                    path: path.to_path_buf(),
                    key: "vertices".into(),
                    message,
                };
                if points.len() != v {
                    return Err(bad(format!(
                        "expected {v} vertices (V) at frame {f}, found {}",
                        points.len()
                    )));
                }
                if let Some((_, k, c, value)) = non_finite_point(&points, v) {
                    let coord = ["x", "y", "z"][c];
                    return Err(bad(format!(
                        "expected finite coordinates, found {value} at frame {f}, vertex {k}, {coord}"
                    )));
                }
                out.extend(points.iter().flatten());
            }
            Ok(out)
        };
        w.write_pieces(
            "vertices",
            &[t, v, 3],
            (0..t.div_ceil(VERTEX_BATCH_FRAMES)).map(batch),
            Compression::Deflate(1),
        )?;
        let faces: Vec<i32> = self.faces.iter().flatten().map(|&i| i as i32).collect();
        w.write(
            "faces",
            &[self.faces.len(), 3],
            &faces,
            Compression::Deflate(1),
        )?;
        w.write_scalar("scale", self.scale)?;
        w.write(
            "translations",
            &[t, 3],
            &flat(&self.translations),
            Compression::Stored,
        )?;
        w.finish()
    }

    /// Reads the joints and the vertices of an export `human.npz` (frame-major, export
    /// frame).
    pub fn read_points(path: &Path) -> Result<JointsAndVertices, NpzError> {
        let mut r = NpzReader::open(path)?;
        let to_points = |a: &[f32]| -> Vec<Vector3<f64>> {
            a.chunks_exact(3)
                .map(|c| Vector3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2])))
                .collect()
        };
        let joints = r.read_f32("joints", &[Dim::Any("T"), Dim::Any("J"), Dim::Is(3)])?;
        let vertices = r.read_f32(
            "vertices",
            &[Dim::Is(joints.shape[0]), Dim::Any("V"), Dim::Is(3)],
        )?;
        Ok((to_points(&joints.data), to_points(&vertices.data)))
    }

    /// Reads the joints (and names) of an export `human.npz`; other keys are not needed
    /// for scoring.
    pub fn read_joints(path: &Path) -> Result<(Vec<String>, Vec<Vector3<f64>>), NpzError> {
        let mut r = NpzReader::open(path)?;
        let joints = r.read_f32("joints", &[Dim::Any("T"), Dim::Any("J"), Dim::Is(3)])?;
        let names = r.read_strings("joint_names", &[Dim::Is(joints.shape[1])])?;
        let pts = joints
            .data
            .chunks_exact(3)
            .map(|c| Vector3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2])))
            .collect();
        Ok((names.data, pts))
    }
}

fn mat4(m: &[[f64; 4]; 4]) -> Matrix4<f64> {
    Matrix4::from_fn(|r, c| m[r][c])
}

fn similarity_of(m: &Matrix4<f64>) -> Similarity {
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    Similarity::rigid(r, m.fixed_view::<3, 1>(0, 3).into_owned())
}

/// The unoptimised input: SAM-3D-Body humans placed with the π³ cameras at π³ scale
/// (`v_w = R_t v_c + p_t`, i.e. α = 1, δ = 0), and the raw back-projected scene (valid,
/// non-person pixels, every `stride`-th pixel).
pub fn naive_prediction(clip: &Clip, stride: usize) -> Prediction {
    let meta = &clip.meta;
    let j = meta.joint_names.len();
    let mut joints = Vec::with_capacity(meta.frames * j);
    for t in 0..meta.frames {
        let m = mat4(&clip.scene.world_from_camera[t]);
        for k in 0..j {
            let i = (t * j + k) * 3;
            let c = &clip.human.joints[i..i + 3];
            let p = m.transform_point(&Point3::new(
                f64::from(c[0]),
                f64::from(c[1]),
                f64::from(c[2]),
            ));
            joints.push(p.coords);
        }
    }
    let k = clip.scene.intrinsics;
    let (w, h) = (meta.depth_w(), meta.depth_h());
    let mut points = Vec::new();
    for t in 0..meta.frames {
        let m = mat4(&clip.scene.world_from_camera[t]);
        for v in (0..h).step_by(stride.max(1)) {
            for u in (0..w).step_by(stride.max(1)) {
                let i = t * w * h + v * w + u;
                let d = f64::from(clip.scene.depth[i]);
                if !(d.is_finite() && d > 0.0) || clip.masks.person[i] != 0 {
                    continue;
                }
                let x = (u as f64 - k[0][2]) / k[0][0] * d;
                let y = (v as f64 - k[1][2]) / k[1][1] * d;
                points.push(m.transform_point(&Point3::new(x, y, d)).coords);
            }
        }
    }
    let initial = clip
        .ground_truth
        .as_ref()
        .map(|gt| similarity_of(&mat4(&gt.world_from_pi3)))
        .unwrap_or_else(Similarity::identity);
    Prediction {
        joints,
        joints_per_frame: j,
        scene_points: Some(points),
        scene_initial_alignment: initial,
    }
}

/// Reads an export folder's `human.npz` and (if present) `terrain.obj`, sampled.
pub fn read_result(dir: &Path) -> Result<Prediction, EvalError> {
    let (names, joints) = ExportHuman::read_joints(&dir.join("human.npz"))?;
    let obj = dir.join("terrain.obj");
    let scene_points = if obj.exists() {
        Some(TriangleMesh::read_obj(&obj)?.sample_surface(TERRAIN_SAMPLE_SPACING_M))
    } else {
        None
    };
    Ok(Prediction {
        joints,
        joints_per_frame: names.len(),
        scene_points,
        scene_initial_alignment: Similarity::identity(),
    })
}

/// Scores a prediction against the clip's ground truth.
pub fn evaluate(clip_dir: &Path, clip: &Clip, pred: &Prediction) -> Result<Metrics, EvalError> {
    evaluate_with(
        clip_dir,
        clip.meta.joint_names.len(),
        clip.ground_truth.as_ref(),
        &CropViews::of_clip(clip),
        pred,
    )
}

/// [`evaluate`] from [`crate::bundle::read_scoring_inputs`] (`meshmimic eval`: the clip's
/// every 5th depth map and mask, not the whole bundle). The same figures.
pub fn evaluate_inputs(
    clip_dir: &Path,
    inputs: &ScoringInputs,
    pred: &Prediction,
) -> Result<Metrics, EvalError> {
    evaluate_with(
        clip_dir,
        inputs.meta.joint_names.len(),
        inputs.ground_truth.as_ref(),
        &CropViews::of_inputs(inputs),
        pred,
    )
}

fn evaluate_with(
    clip_dir: &Path,
    joints_per_frame: usize,
    gt: Option<&GroundTruth>,
    views: &CropViews<'_>,
    pred: &Prediction,
) -> Result<Metrics, EvalError> {
    let gt = gt.ok_or_else(|| EvalError::NoGroundTruth(clip_dir.to_path_buf()))?;
    let truth_joints: Vec<Vector3<f64>> = gt
        .joints_world
        .chunks_exact(3)
        .map(|c| Vector3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2])))
        .collect();
    let truth = JointTrack::new(&truth_joints, joints_per_frame)?;
    let p = JointTrack::new(&pred.joints, pred.joints_per_frame)?;
    let w = w_mpjpe_mm(p, truth)?;
    let wa = wa_mpjpe_mm(p, truth)?;
    let chamfer_m = match &pred.scene_points {
        Some(points) if !points.is_empty() => {
            let truth_pts: Vec<Vector3<f64>> = gt
                .scene_points
                .iter()
                .map(|p| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
                .collect();
            let moved = pred.scene_initial_alignment.apply_all(points);
            let cropped = seen_by_views(views, gt, moved);
            if cropped.is_empty() {
                None
            } else {
                Some(
                    chamfer(
                        &cropped,
                        &truth_pts,
                        0.02,
                        &ChamferAlignment::Icp(IcpOptions::default()),
                    )?
                    .chamfer_m,
                )
            }
        }
        _ => None,
    };
    Ok(Metrics {
        w_mpjpe_mm: w,
        wa_mpjpe_mm: wa,
        chamfer_m,
    })
}

/// The points (export frame, metres) that the clip's cameras saw: DESIGN.md's "within the
/// region the cameras saw", used to crop a predicted terrain before Chamfer.
pub fn seen_by_cameras(
    clip: &Clip,
    gt: &GroundTruth,
    points: Vec<Vector3<f64>>,
) -> Vec<Vector3<f64>> {
    seen_by_views(&CropViews::of_clip(clip), gt, points)
}

/// [`seen_by_cameras`] through the given views.
pub fn seen_by_views(
    views: &CropViews<'_>,
    gt: &GroundTruth,
    points: Vec<Vector3<f64>>,
) -> Vec<Vector3<f64>> {
    // "Within the region the cameras saw": keep the predicted samples that project
    // into at least one of the clip's cameras (every 5th frame), placed in the
    // export frame with the true scale and rigid transform, no further than the
    // ground-truth scan reaches ([`SCAN_RANGE_M`]).
    let world_from_pi3 = mat4(&gt.world_from_pi3);
    let cams: Vec<(Matrix4<f64>, &[f32], &[u8])> = views
        .views
        .iter()
        .filter_map(|(cam, depth, person)| {
            let mut m = mat4(cam);
            for r in 0..3 {
                m[(r, 3)] *= gt.scale;
            }
            (world_from_pi3 * m)
                .try_inverse()
                .map(|c| (c, *depth, *person))
        })
        .collect();
    let k = views.intrinsics;
    let [w, h] = views.size;
    // Seen = in front of a camera, inside its image, within the scan range, and not
    // behind the surface that camera's depth map shows there (3 % + 5 cm slack for
    // depth noise). A person pixel shows the person, not the terrain: that camera did not
    // see the point (another frame, with the person elsewhere, may have). Counting it as
    // seen let terrain hidden behind a box, seen only "through" the person in front of
    // it, into the crop, where the truth's scan (cast without the person) has nothing.
    let sees = |(cam_from_world, depth, person): &(Matrix4<f64>, &[f32], &[u8]),
                p: &Vector3<f64>| {
        let q = cam_from_world.transform_point(&Point3::from(*p));
        if q.z <= 0.05 || q.z > SCAN_RANGE_M {
            return false;
        }
        let u = (k[0][0] * q.x / q.z + k[0][2]).round();
        let v = (k[1][1] * q.y / q.z + k[1][2]).round();
        if u < 0.0 || v < 0.0 || u >= w as f64 || v >= h as f64 {
            return false;
        }
        let i = v as usize * w + u as usize;
        if person[i] != 0 {
            return false;
        }
        let d = f64::from(depth[i]) * gt.scale;
        d.is_finite() && d > 0.0 && q.z <= d * 1.03 + 0.05
    };
    // The test above, point by camera, was 45 % of `meshmimic eval` (a profile): most
    // samples are outside most cameras. Each cell of a coarse grid keeps the cameras that
    // may see some point of it (its box's corners not all behind, beyond the scan range
    // or off one side of the image; a box in front of a camera projects inside its
    // corners' projections), and a point asks only those, in the same order: the same
    // answer as asking every camera.
    let cell_of = |p: &Vector3<f64>| {
        [
            (p.x / CULL_CELL_M).floor() as i64,
            (p.y / CULL_CELL_M).floor() as i64,
            (p.z / CULL_CELL_M).floor() as i64,
        ]
    };
    // The distinct cells, chunk by chunk (a cell per sample would be 24 bytes each).
    let mut cells: Vec<[i64; 3]> = points
        .par_chunks(1 << 16)
        .flat_map_iter(|chunk| {
            let mut c: Vec<[i64; 3]> = chunk.iter().map(cell_of).collect();
            c.sort_unstable();
            c.dedup();
            c
        })
        .collect();
    cells.par_sort_unstable();
    cells.dedup();
    let may_see = |(cam_from_world, _, _): &(Matrix4<f64>, &[f32], &[u8]), c: &[i64; 3]| {
        let (mut z, mut u, mut v) = (
            [f64::INFINITY, f64::NEG_INFINITY],
            [f64::INFINITY, f64::NEG_INFINITY],
            [f64::INFINITY, f64::NEG_INFINITY],
        );
        for corner in 0..8 {
            let p = Point3::new(
                (c[0] + (corner & 1) as i64) as f64 * CULL_CELL_M,
                (c[1] + ((corner >> 1) & 1) as i64) as f64 * CULL_CELL_M,
                (c[2] + ((corner >> 2) & 1) as i64) as f64 * CULL_CELL_M,
            );
            let q = cam_from_world.transform_point(&p);
            z = [z[0].min(q.z), z[1].max(q.z)];
            if q.z > 0.0 {
                let (a, b) = (k[0][0] * q.x / q.z + k[0][2], k[1][1] * q.y / q.z + k[1][2]);
                u = [u[0].min(a), u[1].max(a)];
                v = [v[0].min(b), v[1].max(b)];
            }
        }
        let eps = 1e-6;
        if z[1] <= 0.05 - eps || z[0] > SCAN_RANGE_M + eps {
            return false;
        }
        // The image test only when the whole box is in front of the camera.
        if z[0] > eps {
            let (lo, hi) = (-0.5 - 1e-3, (w as f64, h as f64));
            if u[1] < lo || v[1] < lo || u[0] >= hi.0 - 0.5 + 1e-3 || v[0] >= hi.1 - 0.5 + 1e-3 {
                return false;
            }
        }
        true
    };
    let candidates: Vec<Vec<usize>> = cells
        .par_iter()
        .map(|c| (0..cams.len()).filter(|&i| may_see(&cams[i], c)).collect())
        .collect();
    let slot: rustc_hash::FxHashMap<[i64; 3], usize> =
        cells.iter().enumerate().map(|(i, c)| (*c, i)).collect();
    points
        .into_par_iter()
        .filter(|p| {
            slot.get(&cell_of(p))
                .is_some_and(|&i| candidates[i].iter().any(|&c| sees(&cams[c], p)))
        })
        .collect()
}

/// Chamfer of a terrain mesh given in π³ units against the truth scan: placed with the
/// truth's rigid transform at scale `alpha`, sampled every 2 cm, cropped to what the
/// cameras saw, then the protocol's rigid ICP (for evaluating the scene stage alone).
pub fn terrain_chamfer_vs_truth(
    clip: &Clip,
    gt: &GroundTruth,
    mesh_pi3: &TriangleMesh,
    alpha: f64,
) -> Result<crate::metrics::Chamfer, MetricsError> {
    let w = mat4(&gt.world_from_pi3);
    let samples: Vec<Vector3<f64>> = mesh_pi3
        .sample_surface(0.02 / alpha)
        .iter()
        .map(|p| (w * (p * alpha).push(1.0)).xyz())
        .collect();
    let samples = seen_by_cameras(clip, gt, samples);
    let truth: Vec<Vector3<f64>> = gt
        .scene_points
        .iter()
        .map(|p| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
        .collect();
    chamfer(
        &samples,
        &truth,
        0.02,
        &ChamferAlignment::Icp(IcpOptions::default()),
    )
}

/// Checks that a result folder exists and has a `human.npz`.
pub fn check_result_dir(dir: &Path) -> Result<(), EvalError> {
    if !dir.join("human.npz").exists() {
        return Err(EvalError::Result {
            path: dir.to_path_buf(),
            what: "result folder has no human.npz (expected an export folder written by `meshmimic run`)".into(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The crop keeps the truth's own scan points where the cameras saw the terrain, and
    /// none where every pixel shows the person: a person pixel does not show the terrain
    /// behind it (it used to count as seen, which let terrain hidden behind a box into the
    /// crop).
    #[test]
    fn a_person_pixel_does_not_show_the_terrain_behind_it() {
        let s = crate::synth::generate(
            crate::synth::SceneKind::Cb1,
            &crate::synth::SynthOptions {
                frames: false,
                ..crate::synth::SynthOptions::small(2)
            },
        );
        let mut clip = s.clip;
        let gt = clip.ground_truth.clone().unwrap();
        let truth: Vec<Vector3<f64>> = gt
            .scene_points
            .iter()
            .map(|p| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
            .collect();
        let seen = seen_by_cameras(&clip, &gt, truth.clone());
        assert!(
            seen.len() * 10 >= truth.len() * 9,
            "{} of {} scan points seen",
            seen.len(),
            truth.len()
        );
        clip.masks.person.iter_mut().for_each(|m| *m = 1);
        assert!(seen_by_cameras(&clip, &gt, truth).is_empty());
    }

    fn human() -> ExportHuman {
        let (t, j, v) = (3, 2, 4);
        ExportHuman {
            joint_names: vec!["pelvis".into(), "left_hip".into()],
            joints: (0..t * j).map(|i| [i as f32, 0.0, 1.0]).collect(),
            num_vertices: v,
            faces: vec![[0, 1, 2], [1, 2, 3]],
            scale: 1.5,
            translations: (0..t).map(|i| [i as f32, 0.0, 1.0]).collect(),
        }
    }

    /// Frame `t`'s 4 vertices (12 in all over the 3 frames).
    fn vertex(t: usize) -> Vec<[f32; 3]> {
        (0..4).map(|i| [0.0, (t * 4 + i) as f32, 1.0]).collect()
    }

    /// `human.npz` is refused (and not created) when a vertex or a joint is not finite or a
    /// frame has the wrong vertex count; the error names the file, the key, the frame, the
    /// vertex or joint and the value.
    #[test]
    fn human_export_refuses_non_finite_points() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("human.npz");
        let nan = |t: usize| {
            let mut v = vertex(t);
            if t == 1 {
                v[3][1] = f32::NAN; // frame 1, vertex 3, y
            }
            v
        };
        let e = human().write(&path, &nan).unwrap_err().to_string();
        for n in [
            "key \"vertices\"",
            "expected finite coordinates, found NaN at frame 1, vertex 3, y",
            &*path.display().to_string(),
        ] {
            assert!(e.contains(n), "message lacks {n:?}: {e}");
        }
        let short = |t: usize| vertex(t)[..if t == 2 { 3 } else { 4 }].to_vec();
        let e = human().write(&path, &short).unwrap_err().to_string();
        assert!(
            e.contains("key \"vertices\"")
                && e.contains("expected 4 vertices (V) at frame 2, found 3"),
            "{e}"
        );
        let mut h = human();
        h.joints[2 * 2 + 1][2] = f32::NEG_INFINITY; // frame 2, joint 1 "left_hip", z
        let e = h.write(&path, &vertex).unwrap_err().to_string();
        assert!(
            e.contains("key \"joints\"")
                && e.contains("found -inf at frame 2, joint 1 \"left_hip\", z"),
            "{e}"
        );
        let mut h = human();
        h.translations[0][0] = f32::INFINITY;
        let e = h.write(&path, &vertex).unwrap_err().to_string();
        assert!(
            e.contains("key \"translations\"") && e.contains("found inf at frame 0, x"),
            "{e}"
        );
        let mut h = human();
        h.scale = f64::NAN;
        let e = h.write(&path, &vertex).unwrap_err().to_string();
        assert!(
            e.contains("key \"scale\"") && e.contains("expected a finite scale > 0, found NaN"),
            "{e}"
        );
        let mut h = human();
        h.faces[1][2] = 4;
        let e = h.write(&path, &vertex).unwrap_err().to_string();
        assert!(
            e.contains("key \"faces\"") && e.contains("found face 1 = [1, 2, 4]"),
            "{e}"
        );
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert!(left.is_empty(), "files left behind: {left:?}");
        // The valid human is written and reads back.
        human().write(&path, &vertex).unwrap();
        let (joints, vertices) = ExportHuman::read_points(&path).unwrap();
        assert_eq!((joints.len(), vertices.len()), (6, 12));
        assert_eq!(vertices[11], Vector3::new(0.0, 11.0, 1.0));
    }
}
