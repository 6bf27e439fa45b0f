//! `meshmimic project`: create a project from clip folders, write the demo project.

use crate::demo::{default_demo_dir, ensure_demo_project_with};
use anyhow::Context;
use clap::{Args, Subcommand};
use meshmimic_core::bundle::read_clip_meta;
use meshmimic_core::project::Project;
use meshmimic_core::synth::SynthOptions;
use std::collections::HashSet;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ProjectArgs {
    #[command(subcommand)]
    command: ProjectCommand,
}

#[derive(Subcommand, Debug)]
enum ProjectCommand {
    /// Create a project file listing clip bundle folders (status `new`, default settings).
    New {
        /// The project file to write (by convention NAME.mmproj.json).
        project: PathBuf,
        /// Clip bundle folders; each clip is named after its folder.
        #[arg(required = true)]
        clips: Vec<PathBuf>,
        /// Overwrite an existing project file (the old one is kept as NAME.bak).
        #[arg(long)]
        force: bool,
    },
    /// Write the built-in demo project (the eight synthetic scenes) if it is not there,
    /// and print its path.
    Demo {
        /// Folder (default $MESHMIMIC_DEMO_DIR, $XDG_CACHE_HOME/meshmimic/demo or
        /// ~/.cache/meshmimic/demo).
        #[arg(long)]
        dir: Option<PathBuf>,
        /// Depth and mask resolution of newly written clips, WxH.
        #[arg(long, default_value = "320x240", value_parser = super::synth::parse_size)]
        depth_size: [usize; 2],
        /// RGB frame and keypoint resolution of newly written clips, WxH.
        #[arg(long, default_value = "640x480", value_parser = super::synth::parse_size)]
        image_size: [usize; 2],
        /// Skip the RGB frames of newly written clips.
        #[arg(long)]
        no_frames: bool,
    },
}

pub fn run(a: &ProjectArgs) -> anyhow::Result<()> {
    match &a.command {
        ProjectCommand::New {
            project,
            clips,
            force,
        } => {
            if project.exists() && !force {
                anyhow::bail!(
                    "{} already exists: pass --force to replace it",
                    project.display()
                );
            }
            let mut p = Project::new();
            let mut names = HashSet::new();
            for dir in clips {
                // A clip bundle, or a clear reason why not. Named as its clip.toml names
                // it (the export folder's name, so a plain folder name), else after its
                // folder.
                let meta = read_clip_meta(dir)?;
                let folder = || {
                    dir.canonicalize()
                        .ok()
                        .and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()))
                        .unwrap_or_else(|| "clip".into())
                };
                let plain = |n: &str| {
                    !n.is_empty()
                        && n != "."
                        && n != ".."
                        && !n.contains(['/', '\\', '\0'])
                        && n.trim() == n
                };
                let base = if plain(&meta.name) {
                    meta.name.clone()
                } else {
                    folder()
                };
                let mut name = base.clone();
                let mut k = 2;
                while !names.insert(name.clone()) {
                    name = format!("{base}-{k}");
                    k += 1;
                }
                p.add_clip(project, &name, dir);
            }
            if let Some(parent) = project.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent)
                    .with_context(|| format!("creating {}", parent.display()))?;
            }
            p.save(project)?;
            println!("{}: {} clips", project.display(), p.clips.len());
            Ok(())
        }
        ProjectCommand::Demo {
            dir,
            depth_size,
            image_size,
            no_frames,
        } => {
            let dir = match dir {
                Some(d) => d.clone(),
                None => default_demo_dir()?,
            };
            let options = SynthOptions {
                seed: 0,
                depth_size: *depth_size,
                image_size: *image_size,
                frames: !no_frames,
            };
            let path = ensure_demo_project_with(&dir, &options, &mut |m| eprintln!("{m}"))?;
            println!("{}", path.display());
            Ok(())
        }
    }
}
