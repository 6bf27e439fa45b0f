//! `report.json`: one typed [`Report`], written by the export and read by everything that
//! reads it (`meshmimic run`'s summary, batches, the benchmark). DESIGN.md's required keys
//! (`fps`, `scale`, `timings_ms`, `losses`, `settings`, `quality.human`, `quality.robot`)
//! keep their names; `version` says which layout a file has.

use super::RunSettings;
use crate::metrics::Metrics;
use crate::quality::QualityFigures;
use crate::recon::bound::BoundReport;
use crate::recon::solver::{Losses, Snapshot};
use crate::retarget::RobotQuality;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The layout of [`Report`] this build writes. Version 1 is the first typed one; earlier
/// files have no `version` key and the same fields.
pub const REPORT_VERSION: u32 = 1;

/// Everything `report.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// [`REPORT_VERSION`] (0 when the file has none: written before it was typed).
    #[serde(default)]
    pub version: u32,
    pub clip: String,
    pub fps: f64,
    pub frames: usize,
    /// The frame range of the source clip the run used (`null`: every frame).
    pub trim: Option<[usize; 2]>,
    /// How many terrain edits the run applied.
    pub terrain_edits: usize,
    /// The recovered metric scale α.
    pub scale: f64,
    pub timings_ms: ReportTimings,
    pub losses: ReportLosses,
    pub contacts: ReportContacts,
    pub settings: RunSettings,
    pub recordings: ReportRecordings,
    pub quality: ReportQuality,
    pub robot: ReportRobot,
    /// Against the clip's ground truth, when it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub metrics: Option<Metrics>,
}

/// Wall times, ms (the stages' own compute times; `total` the whole run).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReportTimings {
    pub scene: f64,
    pub problem: f64,
    pub alignment: f64,
    pub contacts: f64,
    pub consistency: f64,
    pub consistency_iterations: usize,
    pub consistency_step_median: f64,
    pub retarget_setup: f64,
    pub retarget: f64,
    pub retarget_frames_per_s: f64,
    /// Writing `recording.mcap`.
    pub recording: f64,
    /// Writing `recording.rrd` (`null` in a build without it).
    pub recording_rrd: Option<f64>,
    pub total: f64,
}

/// The solvers' losses: the last iteration of each stage, and every iteration.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReportLosses {
    pub alignment: Option<Losses>,
    pub consistency: Option<Losses>,
    pub alignment_history: Vec<Snapshot>,
    pub consistency_history: Vec<Snapshot>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReportContacts {
    /// Contact pairs over all frames.
    pub pairs: usize,
    /// Frames in contact: left foot, right foot, left hand, right hand.
    pub frames_in_contact: Vec<usize>,
}

/// What the recordings hold (for a reader that wants to know without opening them).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReportRecordings {
    pub mcap: Option<McapSummary>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rrd: Option<RrdSummary>,
}

/// `recording.mcap`: its size, messages, and messages per topic.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct McapSummary {
    pub bytes: u64,
    pub messages: u64,
    pub channels: BTreeMap<String, u64>,
}

/// `recording.rrd`: its size, rows per entity path, and the timelines.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RrdSummary {
    pub bytes: u64,
    pub entities: BTreeMap<String, u64>,
    pub timelines: Vec<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReportQuality {
    pub human: QualityFigures,
    pub robot: RobotQuality,
    /// What the hard penetration bound after consistency did: the deepest vertex before and
    /// after, each frame's move, and the frames it could not clear with their reasons
    /// (absent in files written before the bound).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub human_bound: Option<BoundReport>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReportRobot {
    pub name: String,
    /// Where the model and its profile came from (`built-in …` or a file).
    #[serde(default)]
    pub model_source: String,
    #[serde(default)]
    pub profile_source: String,
    /// The human-to-robot size ratio the retarget used.
    pub scale: f64,
    /// Joint names in `motion.csv` column order.
    pub joint_names: Vec<String>,
    pub frames: usize,
    pub slack_total_m: f64,
    pub translation_corrections: usize,
    pub retarget_iterations: usize,
}

/// A `report.json` that could not be read: which file, and what was wrong.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a MeshMimic report.json: {message}")]
    Parse { path: String, message: String },
    #[error("{path}: report version {found}, this build reads up to {REPORT_VERSION}")]
    Version { path: String, found: u32 },
}

impl Report {
    /// Reads and checks a `report.json`.
    pub fn read(path: &Path) -> Result<Self, ReportError> {
        let label = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ReportError::Io {
            path: label.clone(),
            source,
        })?;
        Self::parse(&text, &label)
    }

    /// Parses a report's text; `label` names it in errors.
    pub fn parse(text: &str, label: &str) -> Result<Self, ReportError> {
        let r: Report = serde_json::from_str(text).map_err(|e| ReportError::Parse {
            path: label.to_string(),
            message: e.to_string(),
        })?;
        if r.version > REPORT_VERSION {
            return Err(ReportError::Version {
                path: label.to_string(),
                found: r.version,
            });
        }
        Ok(r)
    }

    /// The report as `report.json` holds it (pretty JSON).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }
}
