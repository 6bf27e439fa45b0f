//! SAM 3D Body outputs: the per-person dicts that `SAM3DBodyEstimator.process_one_image`
//! returns, saved one npz per frame and person (`sam3d/{frame:06}_{person:02}.npz`, the
//! values under their own keys), the mesh faces beside them (`faces.npy`, or MHR's LOD1
//! topology PLY), and what the bundle's human is made of: the 22 body joints derived from the
//! MHR70 keypoints, the contact vertex parts, the focal length, and (optionally) SMPL-X
//! topology through MHR's barycentric mapping.
//!
//! # Frames and units
//! `pred_vertices`, `pred_keypoints_3d` are metres in OpenCV camera axes relative to the MHR
//! root; the camera-frame point is `p + pred_cam_t`. `pred_keypoints_2d` are original-image
//! pixels, the projection of the 3D keypoints with `focal_length` and the principal point at
//! the image centre (`W/2, H/2`, SAM 3D Body's default and its MoGe-2 path).
//!
//! # The 22 body joints from MHR70 ([`derive_joints`])
//! MHR70 keypoints (`sam_3d_body/metadata/mhr70.py`) are joint centres inside the mesh (on
//! the four real outputs every keypoint but the ears lies inside the closed MHR mesh); the
//! bundle's SMPL-X-named joints are taken from them:
//!
//! | bundle joint | from MHR70 |
//! |---|---|
//! | left/right hip, knee, ankle, shoulder, elbow | 9/10, 11/12, 13/14, 5/6, 7/8 |
//! | left/right wrist | 62 / 41 |
//! | neck | 69 |
//! | pelvis, spine1, spine2, spine3 | 15 %, 33 %, 56 %, 65 % of the way from the hips' midpoint to the neck |
//! | left/right collar | 45 % of the way from the neck to the shoulder, 10.5 % of the hips–neck distance lower |
//! | head | midpoint of the ears 3, 4 (inside the skull) |
//! | left/right foot | 60 % of the way from the ankle to the midpoint of the big and small toe tips |
//! | extra: left/right big toe, small toe, heel, nose | 15/18, 16/19, 17/20, 0 |
//!
//! The fractions are where SMPL's joint regressor puts these joints on its template body
//! (pelvis 9 cm above the hips' midpoint, spine1 20 cm, spine2 34 cm, spine3 39 cm, neck
//! 60 cm; the collars 6 cm under the neck–shoulder line), so an SMPL-proportioned body gives
//! its own joints back (the import test's synthetic body: within 1 cm).
//!
//! # Contact parts ([`vertex_parts`])
//! Every vertex takes the label of its nearest bone segment between keypoints. Foot vertices
//! (nearest a segment among ankle, heel and toe tips) are kept as foot contact vertices when
//! they are the sole: within 1.5 cm of the lowest foot vertex above the plane through the
//! heel and toe keypoints, with a normal facing away from the ankle. Hand vertices (nearest a
//! segment from the wrist to a finger keypoint) are hand contact vertices.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};

use super::ImportError;
use crate::npz::{Dim, NpzReader};
use crate::skeleton::{BODY_JOINT_NAMES, NUM_BODY_JOINTS, VertexPart, joint};

/// Number of MHR70 keypoints.
pub const MHR70: usize = 70;
/// Vertices of the MHR LOD1 mesh that SAM 3D Body outputs.
pub const MHR_VERTICES: usize = 18_439;

/// Joints after the 22 body joints, with their MHR70 keypoint.
pub const EXTRA_JOINTS: [(&str, usize); 7] = [
    ("left_big_toe", 15),
    ("left_small_toe", 16),
    ("left_heel", 17),
    ("right_big_toe", 18),
    ("right_small_toe", 19),
    ("right_heel", 20),
    ("nose", 0),
];

/// Body joints taken straight from one MHR70 keypoint: (joint, keypoint).
const DIRECT: [(usize, usize); 13] = [
    (joint::L_HIP, 9),
    (joint::R_HIP, 10),
    (joint::L_KNEE, 11),
    (joint::R_KNEE, 12),
    (joint::L_ANKLE, 13),
    (joint::R_ANKLE, 14),
    (joint::L_SHOULDER, 5),
    (joint::R_SHOULDER, 6),
    (joint::L_ELBOW, 7),
    (joint::R_ELBOW, 8),
    (joint::L_WRIST, 62),
    (joint::R_WRIST, 41),
    (joint::NECK, 69),
];

/// The bundle's joint names for an imported clip: the 22 body joints, then [`EXTRA_JOINTS`].
pub fn joint_names() -> Vec<String> {
    BODY_JOINT_NAMES
        .iter()
        .map(|s| s.to_string())
        .chain(EXTRA_JOINTS.iter().map(|(n, _)| n.to_string()))
        .collect()
}

/// The detected 2D keypoints the bundle keeps: (MHR70 keypoint, bundle joint), those whose
/// joint is a keypoint itself (not derived).
pub fn keypoint_map() -> Vec<(usize, usize)> {
    DIRECT
        .iter()
        .map(|&(j, k)| (k, j))
        .chain(
            EXTRA_JOINTS
                .iter()
                .enumerate()
                .map(|(i, &(_, k))| (k, NUM_BODY_JOINTS + i)),
        )
        .collect()
}

/// The joints of [`joint_names`] from one frame's MHR70 keypoints (see the module doc).
pub fn derive_joints(kp: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let p = |i: usize| Vector3::from(kp[i]);
    let lerp = |a: Vector3<f64>, b: Vector3<f64>, t: f64| a + (b - a) * t;
    let mut j = vec![Vector3::zeros(); NUM_BODY_JOINTS + EXTRA_JOINTS.len()];
    for &(joint, k) in &DIRECT {
        j[joint] = p(k);
    }
    let hips = lerp(p(9), p(10), 0.5);
    let neck = p(69);
    j[joint::PELVIS] = lerp(hips, neck, 0.151);
    j[joint::SPINE1] = lerp(hips, neck, 0.332);
    j[joint::SPINE2] = lerp(hips, neck, 0.557);
    j[joint::SPINE3] = lerp(hips, neck, 0.645);
    let below = (neck - hips) * 0.105;
    j[joint::L_COLLAR] = lerp(neck, p(5), 0.45) - below;
    j[joint::R_COLLAR] = lerp(neck, p(6), 0.45) - below;
    j[joint::HEAD] = lerp(p(3), p(4), 0.5);
    j[joint::L_FOOT] = lerp(p(13), lerp(p(15), p(16), 0.5), 0.6);
    j[joint::R_FOOT] = lerp(p(14), lerp(p(18), p(19), 0.5), 0.6);
    for (i, &(_, k)) in EXTRA_JOINTS.iter().enumerate() {
        j[NUM_BODY_JOINTS + i] = p(k);
    }
    j.into_iter().map(|v| [v.x, v.y, v.z]).collect()
}

/// One person in one frame, as SAM 3D Body returned them.
#[derive(Clone, Debug, PartialEq)]
pub struct Sam3dPerson {
    pub path: PathBuf,
    /// Person box, xyxy, original-image pixels.
    pub bbox: [f64; 4],
    /// `pred_vertices` (MHR root-relative, camera axes, metres).
    pub vertices: Vec<[f32; 3]>,
    /// `pred_keypoints_3d`, same frame as the vertices.
    pub keypoints_3d: Vec<[f64; 3]>,
    /// `pred_keypoints_2d`, original-image pixels.
    pub keypoints_2d: Vec<[f64; 2]>,
    /// `pred_cam_t`.
    pub cam_t: [f64; 3],
    /// `focal_length` when the file has it.
    pub focal: Option<f64>,
}

impl Sam3dPerson {
    /// A 3D point of the person's frame moved into the camera frame.
    pub fn to_camera(&self, p: [f64; 3]) -> [f64; 3] {
        [
            p[0] + self.cam_t[0],
            p[1] + self.cam_t[1],
            p[2] + self.cam_t[2],
        ]
    }
}

fn triples_f64(data: &[f64]) -> Vec<[f64; 3]> {
    data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

/// Reads one person's npz.
pub fn read_person(path: &Path) -> Result<Sam3dPerson, ImportError> {
    let mut r = NpzReader::open(path)?;
    let bbox = r.read_f64("bbox", &[Dim::Is(4)])?.data;
    let vertices = r.read_f64("pred_vertices", &[Dim::Any("V"), Dim::Is(3)])?;
    let kp3 = r.read_f64("pred_keypoints_3d", &[Dim::Any("K"), Dim::Is(3)])?;
    let kp2 = r.read_f64("pred_keypoints_2d", &[Dim::Any("K"), Dim::Is(2)])?;
    let cam_t = r.read_f64("pred_cam_t", &[Dim::Is(3)])?.data;
    for (key, k) in [
        ("pred_keypoints_3d", kp3.shape[0]),
        ("pred_keypoints_2d", kp2.shape[0]),
    ] {
        if k < MHR70 {
            return Err(ImportError::Invalid {
                path: path.to_path_buf(),
                message: format!(
                    "key \"{key}\": expected at least the {MHR70} MHR70 keypoints, found {k}"
                ),
            });
        }
    }
    // A scalar, or one value per person as the estimator's batch gives it.
    let focal = if r.contains("focal_length") {
        let f = r.read("focal_length")?;
        let v = match &f.data {
            crate::npz::ArrayData::F32(v) if v.len() == 1 => f64::from(v[0]),
            crate::npz::ArrayData::F64(v) if v.len() == 1 => v[0],
            _ => {
                return Err(ImportError::Invalid {
                    path: path.to_path_buf(),
                    message: format!(
                        "key \"focal_length\": expected one float (pixels), found shape {:?}",
                        f.shape
                    ),
                });
            }
        };
        Some(v)
    } else {
        None
    };
    let person = Sam3dPerson {
        path: path.to_path_buf(),
        bbox: [bbox[0], bbox[1], bbox[2], bbox[3]],
        vertices: vertices
            .data
            .chunks_exact(3)
            .map(|c| [c[0] as f32, c[1] as f32, c[2] as f32])
            .collect(),
        keypoints_3d: triples_f64(&kp3.data).into_iter().take(MHR70).collect(),
        keypoints_2d: kp2
            .data
            .chunks_exact(2)
            .take(MHR70)
            .map(|c| [c[0], c[1]])
            .collect(),
        cam_t: [cam_t[0], cam_t[1], cam_t[2]],
        focal,
    };
    let finite = person.bbox.iter().all(|x| x.is_finite())
        && person.cam_t.iter().all(|x| x.is_finite())
        && person.vertices.iter().flatten().all(|x| x.is_finite())
        && person.keypoints_3d.iter().flatten().all(|x| x.is_finite())
        && person.keypoints_2d.iter().flatten().all(|x| x.is_finite())
        && person.focal.is_none_or(|f| f.is_finite() && f > 0.0);
    if !finite {
        return Err(ImportError::Invalid {
            path: path.to_path_buf(),
            message: "a NaN, an infinity or a non-positive focal length in the person's arrays"
                .into(),
        });
    }
    if person.cam_t[2] <= 0.0 {
        return Err(ImportError::Invalid {
            path: path.to_path_buf(),
            message: format!(
                "key \"pred_cam_t\": the person is behind the camera (z = {})",
                person.cam_t[2]
            ),
        });
    }
    Ok(person)
}

/// The files of a SAM 3D Body output folder: per frame, the person files in person order;
/// and the faces file when there is one.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sam3dDir {
    pub frames: BTreeMap<usize, Vec<PathBuf>>,
    pub faces: Option<PathBuf>,
}

/// Lists `dir`: `{frame}_{person}.npz` files (any zero padding) and `faces.npy`.
pub fn list_dir(dir: &Path) -> Result<Sam3dDir, ImportError> {
    let mut out = Sam3dDir::default();
    let mut found: BTreeMap<usize, BTreeMap<usize, PathBuf>> = BTreeMap::new();
    for path in super::list_dir(dir)? {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        if name == "faces.npy" {
            out.faces = Some(path);
            continue;
        }
        let Some(stem) = name.strip_suffix(".npz") else {
            continue;
        };
        let parsed = stem
            .split_once('_')
            .and_then(|(f, p)| Some((f.parse::<usize>().ok()?, p.parse::<usize>().ok()?)));
        let Some((frame, person)) = parsed else {
            return Err(ImportError::Invalid {
                path,
                message: "expected a name FRAME_PERSON.npz (e.g. 000012_00.npz): one file per \
                          frame and detected person"
                    .into(),
            });
        };
        found.entry(frame).or_default().insert(person, path);
    }
    out.frames = found
        .into_iter()
        .map(|(f, people)| (f, people.into_values().collect()))
        .collect();
    if out.frames.is_empty() {
        return Err(ImportError::Invalid {
            path: dir.to_path_buf(),
            message: "no SAM 3D Body output: expected files FRAME_PERSON.npz (e.g. 000000_00.npz)"
                .into(),
        });
    }
    Ok(out)
}

/// Reads mesh faces from a `.npy` (F,3) integer array or a `.ply` mesh.
pub fn read_faces(path: &Path) -> Result<Vec<[u32; 3]>, ImportError> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    let faces = match ext.as_deref() {
        Some("ply") => super::ply::read_ply(path)?.faces,
        Some("npy") => {
            let mut r = NpzReader::open_npy(path, "faces")?;
            let a = r.read_indices("faces", &[Dim::Any("F"), Dim::Is(3)])?;
            to_faces(path, &a.data)?
        }
        Some("npz") => {
            let mut r = NpzReader::open(path)?;
            let key = ["faces", "f"]
                .into_iter()
                .find(|k| r.contains(k))
                .unwrap_or("faces");
            let a = r.read_indices(key, &[Dim::Any("F"), Dim::Is(3)])?;
            to_faces(path, &a.data)?
        }
        _ => {
            return Err(ImportError::Invalid {
                path: path.to_path_buf(),
                message: "faces: expected a .npy (F,3) integer array, an .npz with \"faces\" or \
                          \"f\", or a .ply mesh"
                    .into(),
            });
        }
    };
    Ok(faces)
}

fn to_faces(path: &Path, data: &[i64]) -> Result<Vec<[u32; 3]>, ImportError> {
    data.chunks_exact(3)
        .enumerate()
        .map(|(i, c)| {
            let mut f = [0u32; 3];
            for k in 0..3 {
                f[k] = u32::try_from(c[k]).map_err(|_| ImportError::Invalid {
                    path: path.to_path_buf(),
                    message: format!("face {i}: index {} is not a vertex index", c[k]),
                })?;
            }
            Ok(f)
        })
        .collect()
}

/// The focal length (pixels) that projects the person's 3D keypoints onto its 2D keypoints
/// with the principal point `centre`, by least squares over both axes; and the RMS residual
/// in pixels. SAM 3D Body's files from MHR's repository carry no `focal_length`.
pub fn fit_focal(person: &Sam3dPerson, centre: [f64; 2]) -> (f64, f64) {
    let (mut num, mut den) = (0.0, 0.0);
    let rays: Vec<([f64; 2], [f64; 2])> = person
        .keypoints_3d
        .iter()
        .zip(&person.keypoints_2d)
        .filter_map(|(k, uv)| {
            let c = person.to_camera(*k);
            (c[2] > 1e-6).then(|| ([c[0] / c[2], c[1] / c[2]], *uv))
        })
        .collect();
    for (x, uv) in &rays {
        num += x[0] * (uv[0] - centre[0]) + x[1] * (uv[1] - centre[1]);
        den += x[0] * x[0] + x[1] * x[1];
    }
    let f = if den > 0.0 { num / den } else { f64::NAN };
    (f, reprojection_rms(person, f, centre))
}

/// RMS distance (pixels) between the projected 3D keypoints and the 2D keypoints.
pub fn reprojection_rms(person: &Sam3dPerson, f: f64, centre: [f64; 2]) -> f64 {
    let mut sum = 0.0;
    let mut n = 0usize;
    for (k, uv) in person.keypoints_3d.iter().zip(&person.keypoints_2d) {
        let c = person.to_camera(*k);
        if c[2] > 1e-6 {
            let u = f * c[0] / c[2] + centre[0];
            let v = f * c[1] / c[2] + centre[1];
            sum += (u - uv[0]).powi(2) + (v - uv[1]).powi(2);
            n += 1;
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        (sum / n as f64).sqrt()
    }
}

/// Intersection over union of two xyxy boxes.
pub fn box_iou(a: [f64; 4], b: [f64; 4]) -> f64 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let area = |r: [f64; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    let union = area(a) + area(b) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// One detection as tracking sees it: its box and 2D keypoints (original-image pixels).
#[derive(Clone, Copy, Debug)]
pub struct Seen<'a> {
    pub bbox: [f64; 4],
    pub keypoints: &'a [[f64; 2]],
}

/// Which detection is the person in each frame: `targets[t]` is the box the person should
/// have there (the tracked mask's box), when known. Without a target the detection that
/// overlaps the previous choice most is taken; in the first frame without a target, the
/// detection `first` (an index) or else the largest. Among detections that overlap alike,
/// the one whose 2D keypoints stay nearest the previous choice's wins (the score is the
/// IoU less half the mean keypoint displacement over the box diagonal), so two people who
/// cross are not swapped. `None`: no detection is the person (IoU under 0.1 with the
/// target or the previous box).
pub fn track(
    frames: &[Vec<Seen<'_>>],
    targets: &[Option<[f64; 4]>],
    first: Option<usize>,
) -> Vec<Option<usize>> {
    const MIN_IOU: f64 = 0.1;
    let mut out = Vec::with_capacity(frames.len());
    let mut previous: Option<Seen<'_>> = None;
    for (t, cands) in frames.iter().enumerate() {
        let reference = targets
            .get(t)
            .copied()
            .flatten()
            .or(previous.map(|p| p.bbox));
        let drift = |s: &Seen<'_>| -> f64 {
            let Some(p) = previous else { return 0.0 };
            if p.keypoints.len() != s.keypoints.len() || s.keypoints.is_empty() {
                return 0.0;
            }
            let diag = ((p.bbox[2] - p.bbox[0]).powi(2) + (p.bbox[3] - p.bbox[1]).powi(2))
                .sqrt()
                .max(1.0);
            let mean = p
                .keypoints
                .iter()
                .zip(s.keypoints)
                .map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt())
                .sum::<f64>()
                / s.keypoints.len() as f64;
            mean / diag
        };
        let pick = match reference {
            Some(r) => cands
                .iter()
                .enumerate()
                .map(|(i, s)| (i, box_iou(s.bbox, r), s))
                .filter(|&(_, iou, _)| iou >= MIN_IOU)
                .map(|(i, iou, s)| (i, iou - 0.5 * drift(s)))
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(i, _)| i),
            None => match first {
                Some(i) if i < cands.len() => Some(i),
                Some(_) => None,
                None => cands
                    .iter()
                    .enumerate()
                    .max_by(|a, b| {
                        let area = |r: &[f64; 4]| (r[2] - r[0]) * (r[3] - r[1]);
                        area(&a.1.bbox).total_cmp(&area(&b.1.bbox))
                    })
                    .map(|(i, _)| i),
            },
        };
        if let Some(i) = pick {
            previous = Some(cands[i]);
        }
        out.push(pick);
    }
    out
}

/// MHR's barycentric mapping to SMPL-X topology (`mhr2smplx_mapping.npz`): for each SMPL-X
/// vertex, an MHR triangle and barycentric coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct SmplxMapping {
    pub triangles: Vec<u32>,
    pub barycentric: Vec<[f64; 3]>,
}

/// SMPL-X's vertex count.
pub const SMPLX_VERTICES: usize = 10_475;

/// Reads `triangle_ids` and `baryc_coords`; every triangle must index `mhr_faces`.
pub fn read_mapping(path: &Path, mhr_faces: usize) -> Result<SmplxMapping, ImportError> {
    let mut r = NpzReader::open(path)?;
    let ids = r.read_indices("triangle_ids", &[Dim::Any("N")])?;
    let n = ids.shape[0];
    let bary = r.read_f64("baryc_coords", &[Dim::Is(n), Dim::Is(3)])?;
    let triangles = ids
        .data
        .iter()
        .enumerate()
        .map(|(i, &t)| {
            u32::try_from(t)
                .ok()
                .filter(|&t| (t as usize) < mhr_faces)
                .ok_or_else(|| ImportError::Invalid {
                    path: path.to_path_buf(),
                    message: format!(
                        "key \"triangle_ids\": entry {i} is {t}, expected a triangle of the \
                         {mhr_faces} MHR faces"
                    ),
                })
        })
        .collect::<Result<_, _>>()?;
    Ok(SmplxMapping {
        triangles,
        barycentric: triples_f64(&bary.data),
    })
}

impl SmplxMapping {
    /// SMPL-X-topology vertices from an MHR mesh.
    pub fn apply(&self, mhr: &[[f32; 3]], mhr_faces: &[[u32; 3]]) -> Vec<[f32; 3]> {
        self.triangles
            .iter()
            .zip(&self.barycentric)
            .map(|(&t, b)| {
                let f = mhr_faces[t as usize];
                let mut p = [0.0f64; 3];
                for k in 0..3 {
                    let v = mhr[f[k] as usize];
                    for (a, x) in p.iter_mut().zip(v) {
                        *a += b[k] * f64::from(x);
                    }
                }
                p.map(|x| x as f32)
            })
            .collect()
    }
}

impl SmplxMapping {
    /// Triangles over the SMPL-X-topology vertices without SMPL-X's own faces (its model file
    /// is licence-gated): MHR's triangles with each MHR vertex replaced by its nearest
    /// SMPL-X vertex (on the mesh `mhr`), those that keep three distinct corners, once each
    /// (vertex clustering). The winding of MHR's triangles is kept, so normals face out, and
    /// the surface stays closed. On SAM 3D Body's real output: 15 869 triangles over 7 822 of
    /// the 10 475 vertices; the rest lie where SMPL-X is denser than MHR (face, hands) and
    /// join no triangle.
    pub fn derived_faces(&self, mhr: &[[f32; 3]], mhr_faces: &[[u32; 3]]) -> Vec<[u32; 3]> {
        let smplx: Vec<nalgebra::Vector3<f64>> = self
            .apply(mhr, mhr_faces)
            .iter()
            .map(|p| nalgebra::Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
            .collect();
        let index = crate::geometry::PointIndex::new(&smplx);
        let nearest: Vec<u32> = mhr
            .iter()
            .map(|p| {
                let q = nalgebra::Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                index.nearest(&q).map_or(0, |n| n.index as u32)
            })
            .collect();
        let mut seen = std::collections::HashSet::new();
        let mut out = Vec::new();
        for f in mhr_faces {
            let t = f.map(|v| nearest[v as usize]);
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                continue;
            }
            let mut key = t;
            key.sort_unstable();
            if seen.insert(key) {
                out.push(t);
            }
        }
        out
    }
}

/// Per-vertex contact parts of a mesh posed with these MHR70 keypoints (see the module doc).
pub fn vertex_parts(vertices: &[[f32; 3]], faces: &[[u32; 3]], kp: &[[f64; 3]]) -> Vec<u8> {
    let p = |i: usize| Point3::from(kp[i]);
    let mid_hips = Point3::from((p(9).coords + p(10).coords) / 2.0);
    let mut segments: Vec<(Point3<f64>, Point3<f64>, VertexPart)> =
        vec![(mid_hips, p(69), VertexPart::None)];
    let mut bone = |a: usize, b: usize, part: VertexPart| segments.push((p(a), p(b), part));
    // The body without contact parts: trunk, head, limbs.
    for (a, b) in [
        (9, 11),
        (11, 13),
        (10, 12),
        (12, 14),
        (5, 7),
        (7, 62),
        (6, 8),
        (8, 41),
        (69, 5),
        (69, 6),
        (69, 0),
        (3, 4),
        (9, 10),
        (5, 6),
    ] {
        bone(a, b, VertexPart::None);
    }
    for (ankle, toes, heel, part) in [
        (13, [15, 16], 17, VertexPart::LeftFoot),
        (14, [18, 19], 20, VertexPart::RightFoot),
    ] {
        for t in toes {
            bone(ankle, t, part);
            bone(heel, t, part);
        }
        bone(ankle, heel, part);
    }
    for (wrist, fingers, part) in [
        (62, 42..62, VertexPart::LeftHand),
        (41, 21..41, VertexPart::RightHand),
    ] {
        for f in fingers {
            bone(wrist, f, part);
        }
    }
    let nearest = |v: &Point3<f64>| {
        segments
            .iter()
            .map(|(a, b, part)| (segment_distance(v, a, b), *part))
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .map_or(VertexPart::None, |(_, part)| part)
    };
    let points: Vec<Point3<f64>> = vertices
        .iter()
        .map(|v| Point3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2])))
        .collect();
    let mut labels: Vec<u8> = points.iter().map(|v| nearest(v) as u8).collect();
    let normals = crate::mesh::vertex_normals(&points, faces, 0);
    // Feet: keep the sole.
    for (ankle, big, small, heel, part) in [
        (13, 15, 16, 17, VertexPart::LeftFoot),
        (14, 18, 19, 20, VertexPart::RightFoot),
    ] {
        let mut up = (p(big) - p(heel)).cross(&(p(small) - p(heel)));
        if up.dot(&(p(ankle) - p(heel))) < 0.0 {
            up = -up;
        }
        let Some(up) = up.try_normalize(1e-12) else {
            continue;
        };
        let height = |v: &Point3<f64>| (v - p(heel)).dot(&up);
        let own: Vec<usize> = (0..points.len())
            .filter(|&i| labels[i] == part as u8)
            .collect();
        let lowest = own
            .iter()
            .map(|&i| height(&points[i]))
            .fold(f64::INFINITY, f64::min);
        for &i in &own {
            let sole = height(&points[i]) <= lowest + 0.015 && normals[i].dot(&up) < -0.3;
            if !sole {
                labels[i] = VertexPart::None as u8;
            }
        }
    }
    labels
}

fn segment_distance(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    crate::geometry::point_segment_distance(&p.coords, &a.coords, &b.coords)
}
