//! A robot's MeshRetarget profile: the keypoint correspondence table (human joint → robot
//! point) and the robot's foot and hand contact points. Data, not code: TOML files like
//! `assets/robots/g1_retarget.toml`. The same file may also hold the robot's
//! `[velocity_limits]` (read by [`crate::robot::RobotProfile`], ignored here), so one file can
//! be a robot's whole profile (as [`super::propose::propose_profile`] writes it).

use crate::robot::RobotModel;
use nalgebra::Vector3;
use serde::Deserialize;
use std::collections::BTreeMap;

/// The built-in G1 profile.
pub const G1_PROFILE_TOML: &str = include_str!("../../../assets/robots/g1_retarget.toml");

/// Errors of a profile: which file, which entry, what was expected.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    #[error("retarget profile {source_name}: {message}")]
    Toml {
        source_name: String,
        message: String,
    },
    #[error(
        "retarget profile {source_name}: keypoint {index} names robot body `{body}`, which the robot `{robot}` does not have"
    )]
    UnknownBody {
        source_name: String,
        index: usize,
        body: String,
        robot: String,
    },
    #[error(
        "retarget profile {source_name}: keypoint {index} names human joint `{joint}`, which the clip does not have (its joints: {available})"
    )]
    UnknownJoint {
        source_name: String,
        index: usize,
        joint: String,
        available: String,
    },
    #[error("retarget profile {source_name}: `{what}` is missing or empty")]
    Missing { source_name: String, what: String },
    /// [`super::propose::propose_profile`] found no robot point for a human joint.
    #[error(
        "cannot propose a robot point for human joint `{joint}` of robot `{robot}`: searched for {searched}"
    )]
    Unmatched {
        robot: String,
        joint: String,
        searched: String,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawKeypoint {
    human: String,
    body: String,
    #[serde(default)]
    offset: [f64; 3],
    #[serde(default = "one")]
    weight: f64,
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPoints {
    body: String,
    points: Vec<[f64; 3]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawProfile {
    #[serde(default)]
    robot: String,
    keypoints: Vec<RawKeypoint>,
    #[serde(default)]
    feet: BTreeMap<String, RawPoints>,
    #[serde(default)]
    hands: BTreeMap<String, RawPoints>,
    /// The robot profile's table ([`crate::robot::RobotProfile`] reads and checks it).
    #[serde(default, rename = "velocity_limits")]
    _velocity_limits: BTreeMap<String, f64>,
}

/// A robot point: a body and an offset in its frame.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotPoint {
    pub body: usize,
    pub offset: Vector3<f64>,
}

/// One keypoint of the interaction mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct Keypoint {
    /// Index into the clip's `joint_names`.
    pub human_joint: usize,
    pub human_name: String,
    pub robot: RobotPoint,
    /// Weight of its Laplacian row.
    pub weight: f64,
}

/// A resolved profile for one robot and one clip's joint names.
#[derive(Clone, Debug, PartialEq)]
pub struct RetargetProfile {
    pub robot_name: String,
    pub keypoints: Vec<Keypoint>,
    /// Sole points of the left and right foot.
    pub feet: [Vec<RobotPoint>; 2],
    /// Palm points of the left and right hand.
    pub hands: [Vec<RobotPoint>; 2],
}

impl RetargetProfile {
    /// The built-in G1 profile resolved against `robot` and the clip's joints.
    pub fn g1(robot: &RobotModel, joint_names: &[String]) -> Result<Self, ProfileError> {
        Self::from_toml_str(
            G1_PROFILE_TOML,
            "built-in g1_retarget.toml",
            robot,
            joint_names,
        )
    }

    /// Parses and resolves a profile.
    pub fn from_toml_str(
        text: &str,
        source_name: &str,
        robot: &RobotModel,
        joint_names: &[String],
    ) -> Result<Self, ProfileError> {
        let raw: RawProfile = toml::from_str(text).map_err(|e| ProfileError::Toml {
            source_name: source_name.to_string(),
            message: e.to_string(),
        })?;
        if raw.keypoints.is_empty() {
            return Err(ProfileError::Missing {
                source_name: source_name.into(),
                what: "keypoints".into(),
            });
        }
        let body = |index: usize, name: &str| {
            robot
                .body_index(name)
                .ok_or_else(|| ProfileError::UnknownBody {
                    source_name: source_name.into(),
                    index,
                    body: name.into(),
                    robot: robot.name.clone(),
                })
        };
        let mut keypoints = Vec::new();
        for (i, k) in raw.keypoints.iter().enumerate() {
            let human_joint = joint_names
                .iter()
                .position(|n| *n == k.human)
                .ok_or_else(|| ProfileError::UnknownJoint {
                    source_name: source_name.into(),
                    index: i,
                    joint: k.human.clone(),
                    available: joint_names.join(", "),
                })?;
            keypoints.push(Keypoint {
                human_joint,
                human_name: k.human.clone(),
                robot: RobotPoint {
                    body: body(i, &k.body)?,
                    offset: Vector3::from(k.offset),
                },
                weight: k.weight,
            });
        }
        let side = |map: &BTreeMap<String, RawPoints>,
                    group: &str,
                    key: &str|
         -> Result<Vec<RobotPoint>, ProfileError> {
            let p = map.get(key).ok_or_else(|| ProfileError::Missing {
                source_name: source_name.into(),
                what: format!("{group}.{key}"),
            })?;
            let b = body(0, &p.body)?;
            Ok(p.points
                .iter()
                .map(|o| RobotPoint {
                    body: b,
                    offset: Vector3::from(*o),
                })
                .collect())
        };
        Ok(Self {
            robot_name: raw.robot,
            keypoints,
            feet: [
                side(&raw.feet, "feet", "left")?,
                side(&raw.feet, "feet", "right")?,
            ],
            hands: [
                side(&raw.hands, "hands", "left")?,
                side(&raw.hands, "hands", "right")?,
            ],
        })
    }
}
