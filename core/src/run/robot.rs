//! The robot a run retargets to: its model and its retarget profile, an input of the run
//! like the clip and the settings. The built-in Unitree G1 is the default.

use crate::retarget::profile::G1_PROFILE_TOML;
use crate::retarget::{ProfileError, RetargetProfile};
use crate::robot::RobotModel;

/// A robot and its retarget profile (the TOML text: keypoint correspondence, feet and
/// hands points; see `assets/robots/g1_retarget.toml`). The profile is resolved against a
/// clip's joint names when the retarget stage starts.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotSpec {
    pub model: RobotModel,
    /// Where the model came from (`built-in`, or the file given).
    pub model_source: String,
    pub profile_toml: String,
    /// Where the profile came from (names it in errors).
    pub profile_source: String,
}

impl RobotSpec {
    /// The built-in G1 29-DoF with its built-in profile.
    pub fn g1() -> Self {
        Self {
            model: RobotModel::g1(),
            model_source: "built-in g1_29dof.xml".into(),
            profile_toml: G1_PROFILE_TOML.to_string(),
            profile_source: "built-in g1_retarget.toml".into(),
        }
    }

    /// The profile resolved against a clip's joints (an error names the entry that does
    /// not fit: a robot body the model lacks, a human joint the clip lacks).
    pub fn profile(&self, joint_names: &[String]) -> Result<RetargetProfile, ProfileError> {
        RetargetProfile::from_toml_str(
            &self.profile_toml,
            &self.profile_source,
            &self.model,
            joint_names,
        )
    }
}

impl Default for RobotSpec {
    fn default() -> Self {
        Self::g1()
    }
}

/// Why a robot could not be loaded: its model, or its profile (which file, what was wrong).
#[derive(Debug, thiserror::Error)]
pub enum RobotSpecError {
    #[error(transparent)]
    Model(#[from] crate::robot::RobotError),
    #[error("retarget profile {path}: {source}")]
    ReadProfile {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Profile(#[from] ProfileError),
    #[error("robot {model}: no profile was given and none could be proposed: {source}")]
    Propose {
        model: String,
        #[source]
        source: ProfileError,
    },
}

/// A robot loaded from its files: the spec, its meshes (what the studio draws), and what
/// the user should know (meshes skipped, a profile proposed rather than read).
pub struct LoadedSpec {
    pub spec: RobotSpec,
    pub meshes: Vec<crate::robot::BodyMesh>,
    pub notes: Vec<String>,
}

/// The profile file looked for beside a model when none is given: `MODEL.retarget.toml`
/// (`g1.xml` → `g1.retarget.toml`).
pub fn profile_beside(model: &std::path::Path) -> std::path::PathBuf {
    model.with_extension("retarget.toml")
}

impl RobotSpec {
    /// A robot from its MJCF or URDF file, colliders fitted to its collision meshes where
    /// it has them ([`RobotModel::load_with_meshes`]), and its retarget profile: `profile`
    /// when given, else [`profile_beside`] the model when it exists, else one proposed from
    /// the robot's names and geometry (`meshmimic robot profile` writes it for editing).
    /// The profile's velocity limits are applied to the model.
    pub fn load(
        model: &std::path::Path,
        profile: Option<&std::path::Path>,
    ) -> Result<LoadedSpec, RobotSpecError> {
        let loaded = RobotModel::load_with_meshes(model)?;
        let mut notes = loaded.warnings.clone();
        let beside = profile_beside(model);
        let path = profile
            .map(std::path::Path::to_path_buf)
            .or_else(|| beside.is_file().then_some(beside));
        let (profile_toml, profile_source) = match path {
            Some(p) => {
                let text =
                    std::fs::read_to_string(&p).map_err(|source| RobotSpecError::ReadProfile {
                        path: p.display().to_string(),
                        source,
                    })?;
                (text, p.display().to_string())
            }
            None => {
                let proposed =
                    crate::retarget::propose::propose_profile(&loaded.model, &loaded.meshes)
                        .map_err(|source| RobotSpecError::Propose {
                            model: model.display().to_string(),
                            source,
                        })?;
                notes.push(format!(
                    "{}: no retarget profile given: proposed from its names and geometry (`meshmimic robot profile {}` writes it to edit){}",
                    model.display(),
                    model.display(),
                    if proposed.unmatched.is_empty() {
                        String::new()
                    } else {
                        format!("; check: {}", proposed.unmatched.join("; "))
                    }
                ));
                (proposed.toml, format!("proposed for {}", model.display()))
            }
        };
        let mut model_out = loaded.model;
        crate::robot::RobotProfile::from_toml_str(&profile_toml, &profile_source)?
            .apply(&mut model_out)?;
        Ok(LoadedSpec {
            spec: RobotSpec {
                model: model_out,
                model_source: model.display().to_string(),
                profile_toml,
                profile_source,
            },
            meshes: loaded.meshes,
            notes,
        })
    }
}
