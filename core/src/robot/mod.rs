//! Robot models: kinematic trees with 1-DoF joints, primitive colliders and masses.
//!
//! Loaders for MJCF ([`RobotModel::from_mjcf_str`]) and URDF ([`RobotModel::from_urdf_str`]), the
//! built-in Unitree G1 29-DoF ([`RobotModel::g1`]), forward kinematics matching MuJoCo's
//! `xpos`/`xquat`, point Jacobians, world colliders, and an MJCF `<body>` tree writer.
//!
//! Colliders are spheres and capsules only (cylinders become capsules); mesh, box, plane and
//! other geometry is not a retargeting collider and is skipped by [`RobotModel::load`].
//! [`RobotModel::load_with_meshes`] also reads the model's mesh files (STL, OBJ) and adds
//! colliders fitted to its collision meshes ([`fit`]).

mod export;
pub mod fit;
mod meshes;
mod mjcf;
mod profile;
mod urdf;

use std::path::Path;

use nalgebra::{Isometry3, Matrix3xX, Translation3, Unit, UnitQuaternion, Vector3};

pub use fit::{ColliderFit, fit_colliders};
pub use meshes::{BodyMesh, LoadedRobot, MeshRole};
pub use profile::RobotProfile;

/// The built-in G1 description (our own MJCF, see the header comment of the file).
pub const G1_MJCF: &str = include_str!("../../../assets/robots/g1_29dof.xml");
/// The built-in G1 profile (per-joint velocity limits).
pub const G1_PROFILE: &str = include_str!("../../../assets/robots/g1.toml");

/// Errors of the robot loaders. `file` is the file (or a caller-given label) being read.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: unknown robot file extension (expected .xml, .mjcf or .urdf)")]
    UnknownFormat { path: String },
    #[error("{file}: XML parse error: {message}")]
    Xml { file: String, message: String },
    #[error("{file}: <{element}> attribute `{attribute}`: expected {expected}, found {found:?}")]
    BadAttribute {
        file: String,
        element: String,
        attribute: String,
        expected: String,
        found: String,
    },
    #[error("{file}: <{element}> is missing attribute `{attribute}`")]
    MissingAttribute {
        file: String,
        element: String,
        attribute: String,
    },
    #[error("{file}: <{element}>: {what} not supported")]
    Unsupported {
        file: String,
        element: String,
        what: String,
    },
    #[error("{file}: {message}")]
    Structure { file: String, message: String },
    #[error("{file}: profile: {message}")]
    Profile { file: String, message: String },
    #[error("{file}: {geom}: {message}")]
    Mesh {
        file: String,
        geom: String,
        message: String,
    },
}

/// A robot: a tree of bodies moved by 1-DoF joints, optionally on a floating base.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotModel {
    pub name: String,
    /// Bodies in MJCF document order (depth-first), excluding MuJoCo's `world`; bodies[0] is the root (G1: pelvis).
    pub bodies: Vec<Body>,
    /// Actuated 1-DoF joints (hinge or slide) in model order (= MuJoCo qpos order after the free joint).
    pub joints: Vec<Joint>,
    /// True if the root has a free joint (floating base). The root pose is then given separately to fk().
    pub floating: bool,
}

/// One rigid body of a [`RobotModel`].
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    pub name: String,
    pub parent: Option<usize>,
    /// Pose relative to the parent body frame (for the root: relative to world, the model's default root pose).
    pub pos: Vector3<f64>,
    pub quat: UnitQuaternion<f64>,
    /// Index into RobotModel::joints of the joint moving this body relative to its parent (None = welded).
    pub joint: Option<usize>,
    pub colliders: Vec<Collider>,
    pub mass: f64,
}

/// The kind of a 1-DoF joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Hinge,
    Slide,
}

/// A 1-DoF joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: String,
    pub body: usize,
    pub kind: JointKind,
    /// Unit axis in the body frame; anchor position in the body frame.
    pub axis: Vector3<f64>,
    pub anchor: Vector3<f64>,
    /// Position limits (rad or m); (-inf, inf) if unlimited.
    pub range: (f64, f64),
    /// Velocity limit (rad/s or m/s), f64::INFINITY if unknown.
    pub velocity_limit: f64,
    /// Effort limit (N·m or N), f64::INFINITY if unknown.
    pub effort_limit: f64,
}

/// A primitive collider in a body frame (or in world coordinates, from [`RobotModel::world_colliders`]).
#[derive(Clone, Debug, PartialEq)]
pub enum Collider {
    Sphere {
        center: Vector3<f64>,
        radius: f64,
    },
    /// Segment a–b swept by a sphere of `radius` (MuJoCo capsule), in the body frame.
    Capsule {
        a: Vector3<f64>,
        b: Vector3<f64>,
        radius: f64,
    },
}

impl Collider {
    /// This collider moved by `iso`.
    pub fn transformed(&self, iso: &Isometry3<f64>) -> Collider {
        match self {
            Collider::Sphere { center, radius } => Collider::Sphere {
                center: iso.transform_point(&(*center).into()).coords,
                radius: *radius,
            },
            Collider::Capsule { a, b, radius } => Collider::Capsule {
                a: iso.transform_point(&(*a).into()).coords,
                b: iso.transform_point(&(*b).into()).coords,
                radius: *radius,
            },
        }
    }
}

impl Joint {
    /// The joint's motion by value `q`, in the body frame (applied after the body's parent-relative pose).
    pub fn motion(&self, q: f64) -> Isometry3<f64> {
        match self.kind {
            JointKind::Hinge => {
                let rot = UnitQuaternion::from_axis_angle(&Unit::new_unchecked(self.axis), q);
                // Translate(anchor) * Rot * Translate(-anchor)
                let t = self.anchor - rot * self.anchor;
                Isometry3::from_parts(Translation3::from(t), rot)
            }
            JointKind::Slide => Isometry3::from_parts(
                Translation3::from(self.axis * q),
                UnitQuaternion::identity(),
            ),
        }
    }
}

impl RobotModel {
    /// Parses an MJCF (MuJoCo XML) document. `source` names it in errors.
    pub fn from_mjcf_str(text: &str, source: &str) -> Result<Self, RobotError> {
        mjcf::parse(text, source)
    }

    /// Parses a URDF document. `source` names it in errors.
    pub fn from_urdf_str(text: &str, source: &str) -> Result<Self, RobotError> {
        urdf::parse(text, source)
    }

    /// By extension (.xml/.mjcf → MJCF, .urdf → URDF).
    pub fn load(path: &Path) -> Result<Self, RobotError> {
        let label = path.display().to_string();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let text = |p: &Path| {
            std::fs::read_to_string(p).map_err(|source| RobotError::Io {
                path: label.clone(),
                source,
            })
        };
        match ext.as_deref() {
            Some("xml") | Some("mjcf") => Self::from_mjcf_str(&text(path)?, &label),
            Some("urdf") => Self::from_urdf_str(&text(path)?, &label),
            _ => Err(RobotError::UnknownFormat { path: label }),
        }
    }

    /// The built-in Unitree G1 29-DoF (our own description in assets/robots/g1_29dof.xml, embedded with
    /// include_str!), with the velocity limits of assets/robots/g1.toml applied.
    pub fn g1() -> Self {
        match Self::g1_checked() {
            Ok(model) => model,
            // The embedded asset is checked by the tests; this cannot fail at run time.
            Err(e) => panic!("built-in G1 description is invalid: {e}"),
        }
    }

    /// [`RobotModel::g1`] returning the (impossible in practice) parse error instead of panicking.
    pub fn g1_checked() -> Result<Self, RobotError> {
        let mut model = Self::from_mjcf_str(G1_MJCF, "assets/robots/g1_29dof.xml")?;
        RobotProfile::from_toml_str(G1_PROFILE, "assets/robots/g1.toml")?.apply(&mut model)?;
        Ok(model)
    }

    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Number of actuated joints.
    pub fn nq(&self) -> usize {
        self.joints.len()
    }

    /// Total mass of all bodies.
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.mass).sum()
    }

    /// Body `i`'s pose relative to its parent (or to the root frame for the root) at joint values `q`.
    fn local_pose(&self, i: usize, q: &[f64]) -> Isometry3<f64> {
        let body = &self.bodies[i];
        let base = if i == 0 && self.floating {
            Isometry3::identity()
        } else {
            Isometry3::from_parts(Translation3::from(body.pos), body.quat)
        };
        match body.joint {
            Some(j) => base * self.joints[j].motion(q.get(j).copied().unwrap_or(0.0)),
            None => base,
        }
    }

    /// World pose of every body for root pose (root_pos, root_quat) and joint values q (len nq).
    /// For a fixed-base model root_pos/root_quat are applied on top of the root's own pose (identity = model default).
    /// Missing joint values (q shorter than nq) count as 0.
    pub fn fk(
        &self,
        root_pos: &Vector3<f64>,
        root_quat: &UnitQuaternion<f64>,
        q: &[f64],
    ) -> Vec<Isometry3<f64>> {
        let root = Isometry3::from_parts(Translation3::from(*root_pos), *root_quat);
        let mut poses: Vec<Isometry3<f64>> = Vec::with_capacity(self.bodies.len());
        for (i, body) in self.bodies.iter().enumerate() {
            let parent = match body.parent {
                Some(p) => poses[p],
                None => root,
            };
            poses.push(parent * self.local_pose(i, q));
        }
        poses
    }

    /// Jacobian (3 × (6 + nq)) of a point rigidly attached to `body`, given in WORLD coordinates at the current poses
    /// (from fk). Columns: 0..3 root translation (world axes), 3..6 root rotation as a world-frame rotation vector
    /// ω applied as R ← exp(ω)·R about the root origin, then one column per joint: hinge → axis_w × (p − anchor_w),
    /// slide → axis_w; only joints on the chain from the root to `body` are non-zero.
    ///
    /// The root origin is `root_pos` of the fk() call (for a floating base: the root body's position).
    pub fn point_jacobian(
        &self,
        poses: &[Isometry3<f64>],
        q: &[f64],
        body: usize,
        point_world: &Vector3<f64>,
    ) -> Matrix3xX<f64> {
        let mut jac = Matrix3xX::zeros(6 + self.nq());
        if self.bodies.is_empty() || poses.len() < self.bodies.len() {
            return jac;
        }
        for k in 0..3 {
            jac[(k, k)] = 1.0;
        }
        // Root frame of the fk() call: poses[root] = root_frame * local_pose(root).
        let root = self
            .bodies
            .iter()
            .position(|b| b.parent.is_none())
            .unwrap_or(0);
        let root_frame = poses[root] * self.local_pose(root, q).inverse();
        let r = point_world - root_frame.translation.vector;
        for k in 0..3 {
            let col = Vector3::ith(k, 1.0).cross(&r);
            jac.fixed_view_mut::<3, 1>(0, 3 + k).copy_from(&col);
        }
        let mut b = Some(body);
        while let Some(i) = b {
            let Some(bd) = self.bodies.get(i) else { break };
            if let Some(j) = bd.joint {
                let joint = &self.joints[j];
                let axis_w = poses[i].rotation * joint.axis;
                let col = match joint.kind {
                    JointKind::Hinge => {
                        let anchor_w = poses[i].transform_point(&joint.anchor.into()).coords;
                        axis_w.cross(&(point_world - anchor_w))
                    }
                    JointKind::Slide => axis_w,
                };
                jac.fixed_view_mut::<3, 1>(0, 6 + j).copy_from(&col);
            }
            b = bd.parent;
        }
        jac
    }

    /// Colliders of every body in world coordinates at `poses`: (body index, world collider).
    pub fn world_colliders(&self, poses: &[Isometry3<f64>]) -> Vec<(usize, Collider)> {
        self.bodies
            .iter()
            .enumerate()
            .zip(poses)
            .flat_map(|((i, b), pose)| b.colliders.iter().map(move |c| (i, c.transformed(pose))))
            .collect()
    }

    /// Writes this model as an MJCF <body> tree fragment (for embedding in a scene.xml worldbody), with a free joint
    /// named `floating_base_joint` on the root if floating, hinge/slide joints with their ranges (radian),
    /// capsule/sphere geoms for the colliders and inertials (mass + a small positive diaginertia) so MuJoCo
    /// accepts moving bodies. The whole string loads in MuJoCo inside
    /// `<mujoco><compiler angle="radian"/><worldbody>…</worldbody></mujoco>`.
    ///
    /// Geoms get `contype="2" conaffinity="1"`: they collide with a terrain of contype=1 conaffinity=1 but
    /// not with each other (no self-collision).
    pub fn mjcf_body_tree(&self) -> String {
        export::body_tree(self)
    }
}

/// 1 to `N` finite numbers separated by whitespace (an MJCF or URDF attribute), padded
/// with 0, and how many there were; `None` for anything else.
pub(crate) fn parse_upto<const N: usize>(text: &str) -> Option<([f64; N], usize)> {
    let mut out = [0.0; N];
    let mut n = 0;
    for tok in text.split_whitespace() {
        let v: f64 = tok.parse().ok()?;
        if n >= N || !v.is_finite() {
            return None;
        }
        out[n] = v;
        n += 1;
    }
    (n > 0).then_some((out, n))
}

/// Exactly `N` finite numbers (see [`parse_upto`]).
pub(crate) fn parse_numbers<const N: usize>(text: &str) -> Option<[f64; N]> {
    parse_upto::<N>(text).and_then(|(v, n)| (n == N).then_some(v))
}

/// How an attribute of `N` numbers is described in an error.
pub(crate) fn numbers_expected(n: usize) -> String {
    if n == 1 {
        "a number".to_owned()
    } else {
        format!("{n} numbers")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robot_g1_parses_with_profile() {
        let g1 = RobotModel::g1_checked().unwrap();
        assert_eq!(g1.bodies.len(), 30);
        assert_eq!(g1.nq(), 29);
        assert!(g1.floating);
        assert!(g1.joints.iter().all(|j| j.velocity_limit.is_finite()));
    }
}
