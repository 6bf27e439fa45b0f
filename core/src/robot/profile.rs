//! Robot profiles: per-robot data that the kinematic description does not carry (TOML).
//!
//! ```toml
//! [velocity_limits]   # rad/s (hinge) or m/s (slide), by joint name
//! left_hip_pitch_joint = 32.0
//! ```
//! Unknown tables are ignored (other modules add their own).

use std::collections::BTreeMap;

use serde::Deserialize;

use super::{RobotError, RobotModel};

/// Per-robot data in a TOML file next to the robot description.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct RobotProfile {
    /// Joint velocity limits by joint name.
    #[serde(default)]
    pub velocity_limits: BTreeMap<String, f64>,
    /// Where this profile came from (for errors).
    #[serde(skip)]
    pub source: String,
}

impl RobotProfile {
    pub fn from_toml_str(text: &str, source: &str) -> Result<Self, RobotError> {
        let mut profile: RobotProfile = toml::from_str(text).map_err(|e| RobotError::Profile {
            file: source.to_owned(),
            message: e.to_string(),
        })?;
        profile.source = source.to_owned();
        for (name, v) in &profile.velocity_limits {
            if v.is_nan() || *v <= 0.0 {
                return Err(RobotError::Profile {
                    file: source.to_owned(),
                    message: format!("velocity limit of `{name}` must be positive, found {v}"),
                });
            }
        }
        Ok(profile)
    }

    /// Applies the profile to `model`; every joint named in the profile must exist.
    pub fn apply(&self, model: &mut RobotModel) -> Result<(), RobotError> {
        for (name, &v) in &self.velocity_limits {
            let j = model.joint_index(name).ok_or_else(|| RobotError::Profile {
                file: self.source.clone(),
                message: format!(
                    "velocity_limits: joint `{name}` is not in model `{}`",
                    model.name
                ),
            })?;
            model.joints[j].velocity_limit = v;
        }
        Ok(())
    }
}
