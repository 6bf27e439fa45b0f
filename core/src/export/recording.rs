//! The run as both recordings hold it ([`Recording`]): the terrain, the scene points, the
//! cameras and their frames, the human mesh and the robot per frame, the contacts, the
//! solvers' iterations, the retarget's per-frame energy; export frame. `mcap` writes it
//! for Foxglove, `rrd` for the rerun viewer; [`validate`] is what both refuse.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::mesh::TriangleMesh;
use crate::recon::solver::Snapshot;
use crate::robot::{Collider, RobotModel};

/// The contact parts, in the order of [`Recording::contacts`].
pub use crate::skeleton::CONTACT_PARTS;
use crate::skeleton::ContactState;

/// A rigid pose: position (m) and unit quaternion **w x y z** (the project's order).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub position: [f64; 3],
    pub quat_wxyz: [f64; 4],
}

impl Pose {
    pub const IDENTITY: Pose = Pose {
        position: [0.0; 3],
        quat_wxyz: [1.0, 0.0, 0.0, 0.0],
    };

    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        let q = iso.rotation.quaternion();
        Pose {
            position: [t.x, t.y, t.z],
            quat_wxyz: [q.w, q.i, q.j, q.k],
        }
    }

    pub fn to_isometry(&self) -> Isometry3<f64> {
        let [w, x, y, z] = self.quat_wxyz;
        Isometry3::from_parts(
            Translation3::from(Vector3::from(self.position)),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)),
        )
    }

    fn is_finite(&self) -> bool {
        self.position
            .iter()
            .chain(&self.quat_wxyz)
            .all(|v| v.is_finite())
    }

    fn quat_norm(&self) -> f64 {
        self.quat_wxyz.iter().map(|v| v * v).sum::<f64>().sqrt()
    }
}

/// One frame's camera: `world_from_camera` in the export frame (OpenCV camera axes) and
/// optionally the frame's image file (`.png`, `.jpg` or `.jpeg`; its bytes are embedded).
#[derive(Clone, Debug, PartialEq)]
pub struct CameraFrame {
    pub pose: Pose,
    pub image: Option<PathBuf>,
}

/// The human: faces shared by all frames, vertices per frame (export frame, metres).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct HumanTrack {
    pub faces: Vec<[u32; 3]>,
    /// T × V vertices.
    pub vertices: Vec<Vec<[f32; 3]>>,
}

/// The shape of a link geometry, centred on its pose; capsules and cylinders along the
/// pose's local z axis (MuJoCo's and Foxglove's convention).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LinkShape {
    Sphere {
        radius: f64,
    },
    /// `length` is the segment between the two cap centres.
    Capsule {
        radius: f64,
        length: f64,
    },
    /// Full edge lengths x y z.
    Box {
        size: [f64; 3],
    },
}

/// A piece of simple link geometry: the body it belongs to (index into
/// [`RobotTrack::body_names`]), its pose in that body's frame and its shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkGeom {
    pub body: usize,
    pub pose: Pose,
    pub shape: LinkShape,
}

impl LinkGeom {
    /// A robot collider (sphere or capsule in its body frame) as link geometry.
    pub fn from_collider(body: usize, c: &Collider) -> Self {
        match c {
            Collider::Sphere { center, radius } => LinkGeom {
                body,
                pose: Pose {
                    position: [center.x, center.y, center.z],
                    quat_wxyz: [1.0, 0.0, 0.0, 0.0],
                },
                shape: LinkShape::Sphere { radius: *radius },
            },
            Collider::Capsule { a, b, radius } => {
                let d = b - a;
                let mid = (a + b) * 0.5;
                let rot =
                    UnitQuaternion::rotation_between(&Vector3::z(), &d).unwrap_or_else(|| {
                        // d is zero (a sphere) or anti-parallel to z.
                        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                    });
                LinkGeom {
                    body,
                    pose: Pose::from_isometry(&Isometry3::from_parts(Translation3::from(mid), rot)),
                    shape: LinkShape::Capsule {
                        radius: *radius,
                        length: d.norm(),
                    },
                }
            }
        }
    }
}

/// The robot per frame: body names, the body tree (parent of each body, for the skeleton
/// lines), world poses of every body per frame (from FK) and optional link geometry.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct RobotTrack {
    pub body_names: Vec<String>,
    /// Parent body index of each body (`None` for the root / a body on the world).
    pub parents: Vec<Option<usize>>,
    /// T × B world poses, `body_names` order.
    pub poses: Vec<Vec<Pose>>,
    pub geoms: Vec<LinkGeom>,
}

impl RobotTrack {
    /// Names, parents and the colliders of `robot` as link geometry; `poses` per frame
    /// (world pose of every body, `robot.bodies` order).
    pub fn from_model(robot: &RobotModel, poses: Vec<Vec<Pose>>) -> Self {
        RobotTrack {
            body_names: robot.bodies.iter().map(|b| b.name.clone()).collect(),
            parents: robot.bodies.iter().map(|b| b.parent).collect(),
            poses,
            geoms: robot
                .bodies
                .iter()
                .enumerate()
                .flat_map(|(i, b)| {
                    b.colliders
                        .iter()
                        .map(move |c| LinkGeom::from_collider(i, c))
                })
                .collect(),
        }
    }
}

/// A run to record, all in the export frame (z up, metres). `frames` is T; every per-frame
/// list has T entries or (for `cameras` and `contacts`) none.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Recording {
    pub clip: String,
    pub fps: f64,
    pub frames: usize,
    pub terrain: TriangleMesh,
    /// Decimated scene points (see [`voxel_decimate`]).
    pub scene_points: Vec<[f32; 3]>,
    pub cameras: Vec<CameraFrame>,
    pub human: Option<HumanTrack>,
    pub robot: Option<RobotTrack>,
    /// Per frame: in contact? [left foot, right foot, left hand, right hand].
    pub contacts: Vec<ContactState>,
    /// The camera's intrinsics at the frames' resolution (`recording.rrd`'s pinhole).
    pub intrinsics: Option<Intrinsics>,
    /// Every alignment solver iteration (loss terms, α), in order.
    pub alignment: Vec<Snapshot>,
    /// Every consistency solver iteration, in order.
    pub consistency: Vec<Snapshot>,
    /// Per frame: the retarget's energy (T entries or none).
    pub retarget: Vec<RetargetEnergy>,
}

/// A pinhole camera in pixels of `resolution` `[W, H]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    pub focal: [f64; 2],
    pub principal: [f64; 2],
    pub resolution: [u32; 2],
}

impl Intrinsics {
    /// From `K` given at `from` `[W, H]` pixels, scaled to `to` `[W, H]`.
    pub fn from_k(k: &[[f64; 3]; 3], from: [usize; 2], to: [usize; 2]) -> Self {
        let sx = to[0] as f64 / from[0].max(1) as f64;
        let sy = to[1] as f64 / from[1].max(1) as f64;
        Intrinsics {
            focal: [k[0][0] * sx, k[1][1] * sy],
            principal: [k[0][2] * sx, k[1][2] * sy],
            resolution: [to[0] as u32, to[1] as u32],
        }
    }
}

/// One frame of the retarget: its final Laplacian energy (m²), the slack it needed (m)
/// and the solver iterations it took.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct RetargetEnergy {
    pub laplacian: f64,
    pub slack: f64,
    pub iterations: usize,
}

/// What is wrong with a recording (found before either writer writes anything).
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("fps must be finite and > 0, got {0}")]
    BadFps(f64),
    #[error("{what} has {found} frames, the recording has {expected}")]
    FrameCount {
        what: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("frame {frame}: the human has {found} vertices, frame 0 has {expected}")]
    VertexCount {
        frame: usize,
        expected: usize,
        found: usize,
    },
    #[error("{what}: face {face} has vertex index {index}, the mesh has {vertices} vertices")]
    FaceIndex {
        what: &'static str,
        face: usize,
        index: u32,
        vertices: usize,
    },
    #[error("robot: {what} has {found} entries, there are {expected} body names")]
    BodyCount {
        what: String,
        expected: usize,
        found: usize,
    },
    #[error("robot: {what} refers to body {index}, there are {bodies} bodies")]
    BodyIndex {
        what: String,
        index: usize,
        bodies: usize,
    },
    #[error("{what} is not finite")]
    NotFinite { what: String },
    #[error("{what} is not a unit quaternion (norm {norm})")]
    NotUnit { what: String, norm: f64 },
    #[error("frame {frame}: image {}: unsupported extension (expected .png, .jpg or .jpeg)", .path.display())]
    ImageFormat { frame: usize, path: PathBuf },
    #[error("frame {frame}: cannot read image: {source}: {}", .path.display())]
    Image {
        frame: usize,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Keeps one point per occupied `voxel_m` cube (the first one met), in input order.
/// Non-finite points are dropped; a `voxel_m` that is not finite and > 0 keeps every
/// finite point.
pub fn voxel_decimate(points: &[[f32; 3]], voxel_m: f64) -> Vec<[f32; 3]> {
    let finite = |p: &&[f32; 3]| p.iter().all(|v| v.is_finite());
    if !(voxel_m.is_finite() && voxel_m > 0.0) {
        return points.iter().filter(finite).copied().collect();
    }
    let mut seen = std::collections::HashSet::new();
    points
        .iter()
        .filter(finite)
        .filter(|p| seen.insert(p.map(|v| (f64::from(v) / voxel_m).floor() as i64)))
        .copied()
        .collect()
}

fn check_pose(p: &Pose, what: impl Fn() -> String) -> Result<(), RecordingError> {
    if !p.is_finite() {
        return Err(RecordingError::NotFinite { what: what() });
    }
    let norm = p.quat_norm();
    if (norm - 1.0).abs() > 1e-6 {
        return Err(RecordingError::NotUnit { what: what(), norm });
    }
    Ok(())
}

fn check_faces(
    what: &'static str,
    faces: &[[u32; 3]],
    vertices: usize,
) -> Result<(), RecordingError> {
    for (face, f) in faces.iter().enumerate() {
        if let Some(&index) = f.iter().find(|&&i| i as usize >= vertices) {
            return Err(RecordingError::FaceIndex {
                what,
                face,
                index,
                vertices,
            });
        }
    }
    Ok(())
}

/// Every inconsistency [`write_recording_mcap`] refuses, found before anything is written.
pub fn validate(rec: &Recording) -> Result<(), RecordingError> {
    if !(rec.fps.is_finite() && rec.fps > 0.0) {
        return Err(RecordingError::BadFps(rec.fps));
    }
    let t = rec.frames;
    let count = |what: &'static str, found: usize, optional: bool| {
        if found == t || (optional && found == 0) {
            Ok(())
        } else {
            Err(RecordingError::FrameCount {
                what,
                expected: t,
                found,
            })
        }
    };
    count("cameras", rec.cameras.len(), true)?;
    count("contacts", rec.contacts.len(), true)?;
    count("retarget energies", rec.retarget.len(), true)?;
    if let Some(k) = &rec.intrinsics
        && !k.focal.iter().chain(&k.principal).all(|v| v.is_finite())
    {
        return Err(RecordingError::NotFinite {
            what: "the camera intrinsics".into(),
        });
    }
    if let Some((i, v)) = rec
        .terrain
        .vertices
        .iter()
        .enumerate()
        .find(|(_, v)| !v.iter().all(|c| c.is_finite()))
    {
        return Err(RecordingError::NotFinite {
            what: format!("terrain vertex {i} ({}, {}, {})", v.x, v.y, v.z),
        });
    }
    check_faces("terrain", &rec.terrain.faces, rec.terrain.vertices.len())?;
    if let Some((i, p)) = rec
        .scene_points
        .iter()
        .enumerate()
        .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
    {
        return Err(RecordingError::NotFinite {
            what: format!("scene point {i} {p:?}"),
        });
    }
    for (frame, c) in rec.cameras.iter().enumerate() {
        check_pose(&c.pose, || format!("frame {frame}: the camera pose"))?;
        if let Some(path) = &c.image {
            image_format(path).ok_or_else(|| RecordingError::ImageFormat {
                frame,
                path: path.clone(),
            })?;
        }
    }
    if let Some(h) = &rec.human {
        count("human vertices", h.vertices.len(), false)?;
        let v = h.vertices.first().map_or(0, Vec::len);
        for (frame, vs) in h.vertices.iter().enumerate() {
            if vs.len() != v {
                return Err(RecordingError::VertexCount {
                    frame,
                    expected: v,
                    found: vs.len(),
                });
            }
            if let Some((i, p)) = vs
                .iter()
                .enumerate()
                .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
            {
                return Err(RecordingError::NotFinite {
                    what: format!("frame {frame}: human vertex {i} {p:?}"),
                });
            }
        }
        check_faces("human", &h.faces, v)?;
    }
    if let Some(r) = &rec.robot {
        let b = r.body_names.len();
        if r.parents.len() != b {
            return Err(RecordingError::BodyCount {
                what: "parents".into(),
                expected: b,
                found: r.parents.len(),
            });
        }
        for (i, p) in r.parents.iter().enumerate() {
            if let Some(p) = *p
                && p >= b
            {
                return Err(RecordingError::BodyIndex {
                    what: format!("the parent of body {i} ({})", r.body_names[i]),
                    index: p,
                    bodies: b,
                });
            }
        }
        count("robot poses", r.poses.len(), false)?;
        for (frame, ps) in r.poses.iter().enumerate() {
            if ps.len() != b {
                return Err(RecordingError::BodyCount {
                    what: format!("frame {frame}: poses"),
                    expected: b,
                    found: ps.len(),
                });
            }
            for (i, p) in ps.iter().enumerate() {
                check_pose(p, || {
                    format!("frame {frame}: the pose of body {}", r.body_names[i])
                })?;
            }
        }
        for (k, g) in r.geoms.iter().enumerate() {
            if g.body >= b {
                return Err(RecordingError::BodyIndex {
                    what: format!("link geometry {k}"),
                    index: g.body,
                    bodies: b,
                });
            }
            check_pose(&g.pose, || format!("link geometry {k}: its pose"))?;
            let sizes: Vec<f64> = match g.shape {
                LinkShape::Sphere { radius } => vec![radius],
                LinkShape::Capsule { radius, length } => vec![radius, length],
                LinkShape::Box { size } => size.to_vec(),
            };
            if sizes.iter().any(|s| !(s.is_finite() && *s >= 0.0)) {
                return Err(RecordingError::NotFinite {
                    what: format!("link geometry {k}: a size (must be finite and >= 0)"),
                });
            }
        }
    }
    Ok(())
}

/// The image format of a frame file by its extension: `"png"` or `"jpeg"`.
fn image_format(path: &Path) -> Option<&'static str> {
    let ext = path.extension()?.to_str()?.to_ascii_lowercase();
    match ext.as_str() {
        "png" => Some("png"),
        "jpg" | "jpeg" => Some("jpeg"),
        _ => None,
    }
}

/// Frame `frame`'s image file, read whole, and its format ([`image_format`]): what both
/// recordings embed.
#[cfg(not(target_arch = "wasm32"))]
pub(crate) fn read_frame_image(
    frame: usize,
    path: &Path,
) -> Result<(Vec<u8>, &'static str), RecordingError> {
    let format = image_format(path).ok_or_else(|| RecordingError::ImageFormat {
        frame,
        path: path.to_path_buf(),
    })?;
    let bytes = std::fs::read(path).map_err(|source| RecordingError::Image {
        frame,
        path: path.to_path_buf(),
        source,
    })?;
    Ok((bytes, format))
}

/// A run of consecutive contact frames of one part, `start..=end`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ContactBand {
    /// Index into [`CONTACT_PARTS`].
    pub part: usize,
    pub start: usize,
    pub end: usize,
}

/// The contact bands of a per-frame contact state, by part then start frame.
pub fn contact_bands(state: &[ContactState]) -> Vec<ContactBand> {
    let mut bands = Vec::new();
    for part in 0..4 {
        let mut start = None;
        for (t, s) in state.iter().enumerate() {
            match (s[part], start) {
                (true, None) => start = Some(t),
                (false, Some(s0)) => {
                    bands.push(ContactBand {
                        part,
                        start: s0,
                        end: t - 1,
                    });
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(s0) = start {
            bands.push(ContactBand {
                part,
                start: s0,
                end: state.len() - 1,
            });
        }
    }
    bands
}
