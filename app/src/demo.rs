//! The built-in demo project: the eight synthetic scenes and a project listing them.

use crate::synth::write_synth_clip;
use anyhow::Context;
use meshmimic_core::project::Project;
use meshmimic_core::synth::{SceneKind, SynthOptions};
use std::path::{Path, PathBuf};

/// The demo project's file name inside the demo folder (projects end in `.mmproj.json`).
pub const DEMO_PROJECT: &str = "demo.mmproj.json";

/// Where the demo lives: `$MESHMIMIC_DEMO_DIR`, else `$XDG_CACHE_HOME/meshmimic/demo`,
/// else `~/.cache/meshmimic/demo`.
pub fn default_demo_dir() -> anyhow::Result<PathBuf> {
    let var = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    if let Some(d) = var("MESHMIMIC_DEMO_DIR") {
        return Ok(d);
    }
    if let Some(d) = var("XDG_CACHE_HOME") {
        return Ok(d.join("meshmimic").join("demo"));
    }
    var("HOME")
        .map(|h| h.join(".cache").join("meshmimic").join("demo"))
        .ok_or_else(|| {
            anyhow::anyhow!(
                "no folder for the demo project: set MESHMIMIC_DEMO_DIR (or XDG_CACHE_HOME or HOME)"
            )
        })
}

/// Whether the demo project in `dir` is complete (its file and every clip's bundle): the
/// studio opens it at once, else it shows the first start's progress while writing it.
pub fn demo_ready(dir: &Path) -> bool {
    dir.join(DEMO_PROJECT).is_file()
        && SceneKind::ALL
            .iter()
            .all(|k| dir.join(k.name()).join("clip.toml").is_file())
}

/// [`ensure_demo_project_with`] at `meshmimic synth`'s default sizes (seed 0, frames on).
pub fn ensure_demo_project(dir: &Path) -> anyhow::Result<PathBuf> {
    ensure_demo_project_with(dir, &SynthOptions::default(), &mut |_| {})
}

/// Writes the eight synthetic scenes (walk1 jb1 jb2 cb1 cb2 sv1 sv2 jcd1) into
/// `dir/<scene>/` with the same code as `meshmimic synth`, each only if its bundle is not
/// already there, and `dir/demo.mmproj.json` listing them (status `new`) if there is no
/// project file yet (an existing one keeps the user's review). Returns the project path.
/// `status` gets a line per step, for a splash screen.
pub fn ensure_demo_project_with(
    dir: &Path,
    options: &SynthOptions,
    status: &mut dyn FnMut(&str),
) -> anyhow::Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(DEMO_PROJECT);
    let mut project = Project::new();
    for kind in SceneKind::ALL {
        let clip_dir = dir.join(kind.name());
        if !clip_dir.join("clip.toml").is_file() {
            write_synth_clip(kind, &clip_dir, options, status)
                .with_context(|| format!("writing the demo clip {}", clip_dir.display()))?;
        }
        project.add_clip(&path, kind.name(), &clip_dir);
    }
    if !path.exists() {
        status(&format!("writing {}", path.display()));
        project.save(&path)?;
    }
    Ok(path)
}
