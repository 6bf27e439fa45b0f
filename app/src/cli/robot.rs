//! The robot as an input: `--robot FILE.xml|FILE.urdf [--profile FILE.toml]` on `run`,
//! `export` and `studio` (else the project's robot, else the built-in G1), and
//! `meshmimic robot profile FILE` (a proposed retarget profile to edit).

use anyhow::Context;
use clap::{Args, Subcommand};
use meshmimic_core::project::Project;
use meshmimic_core::run::RobotSpec;
use meshmimic_core::run::robot::profile_beside;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Which robot to retarget to.
#[derive(Args, Debug, Clone, Default)]
pub struct RobotArgs {
    /// The robot's MJCF (.xml) or URDF (.urdf) file; its meshes are found relative to it
    /// (absent ones are skipped). Default: the project's robot, else the built-in G1.
    #[arg(long, value_name = "FILE")]
    pub robot: Option<PathBuf>,
    /// The robot's retarget profile (TOML: keypoints, feet, hands, velocity limits).
    /// Default: MODEL.retarget.toml beside the model, else one proposed from its names and
    /// geometry (`meshmimic robot profile MODEL` writes it to edit).
    #[arg(long, value_name = "FILE", requires = "robot")]
    pub profile: Option<PathBuf>,
}

impl RobotArgs {
    /// The robot these arguments name, else the project's, else the built-in G1. What
    /// the user should know about it (meshes skipped, a proposed profile) goes to stderr.
    pub fn spec(&self, project: Option<(&Project, &Path)>) -> anyhow::Result<Arc<RobotSpec>> {
        let (model, profile) = match (
            &self.robot,
            project.and_then(|(p, f)| Some((p.robot.as_ref()?, f))),
        ) {
            (Some(m), _) => (m.clone(), self.profile.clone()),
            (None, Some((r, file))) => r.paths(file),
            (None, None) => return Ok(Arc::new(RobotSpec::g1())),
        };
        load(&model, profile.as_deref())
    }
}

/// Loads a robot and says what the user should know.
pub fn load(model: &Path, profile: Option<&Path>) -> anyhow::Result<Arc<RobotSpec>> {
    let loaded =
        RobotSpec::load(model, profile).with_context(|| format!("robot {}", model.display()))?;
    for n in &loaded.notes {
        eprintln!("note: {n}");
    }
    Ok(Arc::new(loaded.spec))
}

#[derive(Args, Debug)]
pub struct RobotCommand {
    #[command(subcommand)]
    what: RobotWhat,
}

#[derive(Subcommand, Debug)]
enum RobotWhat {
    /// Propose a retarget profile for a robot from its names and geometry (keypoint
    /// correspondence, sole and palm points, velocity limits), commented, for editing.
    Profile {
        /// The robot's MJCF (.xml) or URDF (.urdf) file.
        model: PathBuf,
        /// Where to write it (default: MODEL.retarget.toml beside the model, which `run
        /// --robot MODEL` then reads); `-` for standard output.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace an existing file.
        #[arg(long)]
        force: bool,
    },
}

pub fn run(a: &RobotCommand) -> anyhow::Result<()> {
    match &a.what {
        RobotWhat::Profile { model, out, force } => {
            let loaded = meshmimic_core::robot::RobotModel::load_with_meshes(model)
                .with_context(|| format!("robot {}", model.display()))?;
            for w in &loaded.warnings {
                eprintln!("note: {w}");
            }
            let proposed =
                meshmimic_core::retarget::propose::propose_profile(&loaded.model, &loaded.meshes)
                    .with_context(|| format!("robot {}", model.display()))?;
            for u in &proposed.unmatched {
                eprintln!("check: {u}");
            }
            let out = out.clone().unwrap_or_else(|| profile_beside(model));
            if out == Path::new("-") {
                print!("{}", proposed.toml);
                return Ok(());
            }
            if out.exists() && !force {
                anyhow::bail!(
                    "{} exists: edit it, or pass --force to replace it with a new proposal",
                    out.display()
                );
            }
            std::fs::write(&out, &proposed.toml)
                .with_context(|| format!("writing {}", out.display()))?;
            println!(
                "wrote {} ({} keypoints; {} to check)",
                out.display(),
                proposed.toml.matches("[[keypoints]]").count(),
                proposed.unmatched.len()
            );
            Ok(())
        }
    }
}
