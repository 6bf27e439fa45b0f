//! The whole run of one clip, as one steppable object (DESIGN.md's pipeline):
//! scene → terrain edits → alignment → contacts → consistency → retarget.
//!
//! [`Run`] is the only place the stages are sequenced. `meshmimic run` steps it to the
//! end ([`Run::finish`]); the studio's worker thread steps it one bounded piece at a time
//! and streams its [`Update`]s; the web studio steps the same object within a frame budget.
//! Each stage keeps its result with the inputs it came from, and [`first_affected`] says
//! which stage an edit restarts. A restarted stage starts from the same state a fresh run
//! would (no warm starts), so the result is a function of (clip, settings, edits, robot)
//! alone: the CLI, the native studio and the web studio give the same bits, and undo gives
//! back the result that was on screen.
//!
//! What a module may import: `run` imports the stages (`scene`, `recon`, `retarget`);
//! the stages import only the layers below them (`bundle`, `geometry`, `tsdf`, …) and
//! each other in pipeline order (`recon` reads `scene`'s results, `retarget` reads
//! `scene::export`'s pieces), never `run` or `synth`.

pub mod report;
pub mod robot;
mod steps;

pub use crate::recon::result::TsdfSource;
pub use report::{REPORT_VERSION, Report, ReportError};
pub use robot::{LoadedSpec, RobotSpec, RobotSpecError};
pub use steps::{Run, RunResult, RunTimings, SceneView, Update, overall_fraction};

use crate::bundle::{Clip, TrimError};
use crate::recon::contacts::{BandEdits, ContactSettings, PartOverrides};
use crate::recon::settings::ReconSettings;
use crate::retarget::{ProfileError, RetargetSettings};
use crate::scene::primitives::PrimitiveEdit;
use crate::scene::stage::{SceneSettings, TerrainEditError};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// All settings of a run (the settings file's layout).
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct RunSettings {
    pub recon: ReconSettings,
    pub contacts: ContactSettings,
    pub scene: SceneSettings,
    /// Which TSDF drives L_p and L_fs.
    pub tsdf_source: TsdfSource,
    /// MeshRetarget (the robot stage).
    pub retarget: RetargetSettings,
}

/// The user's edits that the reconstruction takes as input. Every field has a default, so
/// an edits file from an older build (band and parts only) still loads.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct ReconEdits {
    /// Contact band strokes.
    pub band: BandEdits,
    /// Per-frame contact part overrides.
    pub parts: PartOverrides,
    /// Terrain edits, applied in order to the fitted primitives (π³ world units, the frame
    /// of `SceneStage::fit.primitives`; `ExportFrame::edit_to_world` converts an edit
    /// made in the metric export frame) after scene fitting and before the primitive
    /// TSDF, so they change alignment, consistency, retarget and the terrain export.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub terrain: Vec<PrimitiveEdit>,
    /// The clip's frame range `[start, end)` to use; `None` = every frame. Frame indices
    /// of the band and part edits count from `start` (the trimmed clip's frames).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trim: Option<[usize; 2]>,
}

/// Why a run could not go on (bad edits, a robot profile that does not fit the clip, a
/// stage that panicked); the input clip is already validated.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Trim(#[from] TrimError),
    #[error(
        "the edits trim the clip to [{}, {}) ({} frames) but the clip given has {frames} frames: trim it first (trim_clip)",
        .trim[0], .trim[1], .trim[1].saturating_sub(.trim[0])
    )]
    NotTrimmed { trim: [usize; 2], frames: usize },
    #[error(transparent)]
    Terrain(#[from] TerrainEditError),
    #[error("retarget: {0}")]
    Profile(#[from] ProfileError),
    #[error(
        "the trim changed from {from:?} to {to:?}: a run is of one trimmed clip, start a new one"
    )]
    TrimChanged {
        from: Option<[usize; 2]>,
        to: Option<[usize; 2]>,
    },
    #[error("the solver stopped: {0}")]
    Panicked(String),
}

/// The clip the edits ask for: `clip` itself without a trim, else its frames
/// `[start, end)` (an empty or out-of-range trim is an error).
pub fn trim_clip<'a>(clip: &'a Clip, edits: &ReconEdits) -> Result<Cow<'a, Clip>, RunError> {
    match edits.trim {
        None => Ok(Cow::Borrowed(clip)),
        Some(r) if r == [0, clip.meta.frames] => Ok(Cow::Borrowed(clip)),
        Some(r) => Ok(Cow::Owned(clip.trimmed(r)?)),
    }
}

/// The stages in pipeline order; an edit restarts from the first one it affects.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum StageId {
    Scene,
    /// The user's terrain edits over the fitted scene (and the primitive TSDF).
    Terrain,
    Alignment,
    /// Contact candidates (depth-edge band) and their pairing with the aligned human.
    Contacts,
    Consistency,
    Retarget,
    Done,
}

impl StageId {
    pub fn label(self) -> &'static str {
        match self {
            StageId::Scene => "scene",
            StageId::Terrain => "terrain",
            StageId::Alignment => "alignment",
            StageId::Contacts => "contacts",
            StageId::Consistency => "consistency",
            StageId::Retarget => "retarget",
            StageId::Done => "done",
        }
    }
}

/// The fields of [`ReconSettings`] that only the consistency stage reads (the contact,
/// penetration, smoothness and foot-snapping terms): a change of these alone keeps the
/// alignment. `alignment_ignores_the_consistency_fields` (a test) holds the alignment to
/// it bit for bit.
pub const CONSISTENCY_ONLY_FIELDS: &[&str] = &[
    "lambda_contact",
    "contact_tangential_weight",
    "lambda_penetration",
    "lambda_smooth",
    "lambda_foot_snap",
    "penetration_slack_m",
    "penetration_huber_m",
    "foot_snap_band_m",
    "penetration_vertices",
    "penetration_active_m",
];

/// Whether two reconstruction settings differ in a field the alignment reads.
fn alignment_settings_differ(a: &ReconSettings, b: &ReconSettings) -> bool {
    ReconSettings::FIELDS
        .iter()
        .filter(|f| !CONSISTENCY_ONLY_FIELDS.contains(&f.name))
        .any(|f| a.get(f.name) != b.get(f.name))
}

/// The first stage whose inputs differ between two (settings, edits) pairs, or `None`
/// when nothing the run reads changed (notes, status). A trim change restarts the scene
/// (other frames: the caller makes a new [`Run`] of the newly trimmed clip).
pub fn first_affected(
    a: (&RunSettings, &ReconEdits),
    b: (&RunSettings, &ReconEdits),
) -> Option<StageId> {
    let (sa, ea) = a;
    let (sb, eb) = b;
    if sa.scene != sb.scene || ea.trim != eb.trim {
        Some(StageId::Scene)
    } else if ea.terrain != eb.terrain {
        Some(StageId::Terrain)
    } else if sa.tsdf_source != sb.tsdf_source || alignment_settings_differ(&sa.recon, &sb.recon) {
        Some(StageId::Alignment)
    } else if sa.contacts != sb.contacts || ea.band != eb.band || ea.parts != eb.parts {
        Some(StageId::Contacts)
    } else if sa.recon != sb.recon {
        Some(StageId::Consistency)
    } else if sa.retarget != sb.retarget {
        Some(StageId::Retarget)
    } else {
        None
    }
}

/// The frames whose band strokes differ between two edits (their contact candidates are
/// the only ones a band edit changes).
pub fn band_frames_changed(a: &BandEdits, b: &BandEdits) -> Vec<usize> {
    fn strokes(e: &BandEdits, t: usize) -> Vec<&crate::recon::contacts::BandStroke> {
        e.frames
            .iter()
            .filter(|f| f.frame == t)
            .flat_map(|f| f.strokes.iter())
            .collect()
    }
    let mut frames: Vec<usize> = a.frames.iter().chain(&b.frames).map(|f| f.frame).collect();
    frames.sort_unstable();
    frames.dedup();
    frames.retain(|&t| strokes(a, t) != strokes(b, t));
    frames
}

/// The whole run of `clip` (untrimmed: `edits.trim` is applied here) to the end;
/// `progress(stage, fraction of the run)` as it goes, `on_update` with every update.
pub fn run_clip(
    clip: std::sync::Arc<Clip>,
    settings: &RunSettings,
    edits: &ReconEdits,
    robot: std::sync::Arc<RobotSpec>,
    progress: &mut dyn FnMut(&str, f64),
    on_update: &mut dyn FnMut(&Update),
) -> Result<std::sync::Arc<RunResult>, RunError> {
    let clip = match trim_clip(&clip, edits)? {
        Cow::Borrowed(_) => clip,
        Cow::Owned(c) => std::sync::Arc::new(c),
    };
    Run::new(clip, settings.clone(), edits.clone(), robot).finish(progress, on_update)
}

#[cfg(test)]
mod tests;
