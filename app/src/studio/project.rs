//! Stand-in for `meshmimic_core::project` until it lands (same names and fields).

use meshmimic_core::recon::pipeline::{ReconEdits, RunSettings};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClipStatus {
    #[default]
    New,
    InReview,
    Approved,
    Rejected,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ProjectClip {
    pub name: String,
    pub source: PathBuf,
    pub status: ClipStatus,
    pub notes: String,
    pub edits: ReconEdits,
    pub settings: RunSettings,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Project {
    pub version: u32,
    pub clips: Vec<ProjectClip>,
}

impl Project {
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)?;
        Ok(serde_json::from_str(&text)?)
    }
    pub fn save(&self, path: &Path) -> anyhow::Result<()> {
        std::fs::write(path, serde_json::to_string_pretty(self)?)?;
        Ok(())
    }
    pub fn clip_dir(&self, project_path: &Path, i: usize) -> PathBuf {
        let base = project_path.parent().unwrap_or(Path::new("."));
        base.join(&self.clips[i].source)
    }
}

impl Project {
    pub fn autosave(&self, path: &Path) -> anyhow::Result<()> {
        let mut p = path.as_os_str().to_owned();
        p.push(".autosave");
        std::fs::write(PathBuf::from(p), serde_json::to_string_pretty(self)?)?;
        Ok(())
    }
}

pub fn export_clip(
    _dir: &Path,
    _clip: &meshmimic_core::bundle::Clip,
    _settings: &RunSettings,
    _edits: &ReconEdits,
    _out: &Path,
    _progress: &mut dyn FnMut(&str, f64),
) -> anyhow::Result<serde_json::Value> {
    anyhow::bail!("export is not wired yet")
}
