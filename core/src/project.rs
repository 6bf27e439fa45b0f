//! The studio project file: which clips, their review status, notes, edits and settings.
//!
//! A project is one JSON file, by convention `NAME.mmproj.json` ([`PROJECT_SUFFIX`]):
//!
//! ```json
//! {
//!   "version": 1,
//!   "clips": [
//!     {
//!       "name": "jb1",
//!       "source": "clips/jb1",
//!       "status": "approved",
//!       "notes": "box edge fixed",
//!       "edits": { "band": { "frames": [] }, "parts": { "entries": [] },
//!                  "terrain": [ { "Translate": { "id": 3, "offset": [0.0, -0.04, 0.0] } } ],
//!                  "trim": [10, 200] },
//!       "settings": { "recon": { … }, "contacts": { … }, "scene": { … }, "tsdf_source": "primitives", "retarget": { … } }
//!     }
//!   ]
//! }
//! ```
//!
//! `source` is the clip bundle folder, relative to the project file's folder when the
//! clip lies below it or beside it, else absolute. `status` is `new`, `in_review`,
//! `approved` or `rejected`. Every field has a default, so a file written by an older
//! build (or one that leaves fields out) loads; a `version` other than
//! [`PROJECT_VERSION`] is refused. A key this build does not know is refused too, with its
//! JSON path (`clips[0].notez`): loading would drop it and the next save would lose it
//! for good, so a typo or a newer build's field is an error, never silently gone. The file
//! holds no view state and no caches. [`Project::from_json_strict`] (what `serve` takes
//! from a browser) also requires `version` and `clips`.
//!
//! [`Project::save`] is atomic (a temporary file in the same folder, fsync, rename over
//! the old file) and keeps [`BACKUP_GENERATIONS`] earlier states (`NAME.bak` the newest,
//! then `NAME.bak.1`, `NAME.bak.2`); a kill at any moment leaves the project file old or
//! new, never between (a test kills savers with SIGKILL). [`Project::autosave`] writes
//! `NAME.autosave` the same way, and [`Project::recover`] loads the autosave when it is
//! newer than the project file and says which one it used.

use crate::run::{ReconEdits, RunSettings};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::Write;
use std::path::{Component, Path, PathBuf};

/// The project format version this build reads and writes.
pub const PROJECT_VERSION: u32 = 1;

/// The conventional project file name ending.
pub const PROJECT_SUFFIX: &str = ".mmproj.json";

fn default_version() -> u32 {
    PROJECT_VERSION
}

/// A studio project.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Project {
    /// Format version, [`PROJECT_VERSION`].
    #[serde(default = "default_version")]
    pub version: u32,
    pub clips: Vec<ProjectClip>,
    /// The robot every clip of the project is retargeted to; absent: the built-in G1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<ProjectRobot>,
}

impl Default for Project {
    fn default() -> Self {
        Self {
            version: PROJECT_VERSION,
            clips: Vec::new(),
            robot: None,
        }
    }
}

/// A project's robot: its MJCF or URDF file and, optionally, its retarget profile (TOML);
/// relative paths are relative to the project file's folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProjectRobot {
    pub model: PathBuf,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<PathBuf>,
}

impl ProjectRobot {
    /// The model and profile paths resolved against the project file's folder.
    pub fn paths(&self, project_file: &Path) -> (PathBuf, Option<PathBuf>) {
        let resolve = |p: &Path| {
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                project_dir(project_file).join(p)
            }
        };
        (resolve(&self.model), self.profile.as_deref().map(resolve))
    }
}

/// Review state of a clip.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClipStatus {
    #[default]
    New,
    InReview,
    Approved,
    Rejected,
}

impl ClipStatus {
    /// The file's spelling (`new`, `in_review`, `approved`, `rejected`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::New => "new",
            Self::InReview => "in_review",
            Self::Approved => "approved",
            Self::Rejected => "rejected",
        }
    }
}

impl ClipStatus {
    /// The status as a person reads it ("in review").
    pub fn label(self) -> &'static str {
        match self {
            Self::New => "new",
            Self::InReview => "in review",
            Self::Approved => "approved",
            Self::Rejected => "rejected",
        }
    }
}

impl std::fmt::Display for ClipStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One clip of a project.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ProjectClip {
    /// Display name; also the export sub-folder's name.
    pub name: String,
    /// The clip bundle folder, as stored (relative to the project folder, or absolute):
    /// resolve it with [`ProjectClip::source_path`].
    pub source: PathBuf,
    pub status: ClipStatus,
    pub notes: String,
    pub edits: ReconEdits,
    pub settings: RunSettings,
}

/// A status change that is not allowed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("clip \"{clip}\": cannot {action} a clip that is {from}{hint}")]
pub struct TransitionError {
    pub clip: String,
    pub action: &'static str,
    pub from: ClipStatus,
    pub hint: &'static str,
}

impl ProjectClip {
    /// A new clip entry (status `new`, no edits, default settings).
    pub fn new(name: impl Into<String>, source: impl Into<PathBuf>) -> Self {
        Self {
            name: name.into(),
            source: source.into(),
            ..Default::default()
        }
    }

    /// The bundle folder: `source` joined to the project file's folder when relative.
    pub fn source_path(&self, project_file: &Path) -> PathBuf {
        if self.source.is_absolute() {
            self.source.clone()
        } else {
            project_dir(project_file).join(&self.source)
        }
    }

    fn transition(
        &mut self,
        action: &'static str,
        allowed: &[ClipStatus],
        to: ClipStatus,
        hint: &'static str,
    ) -> Result<(), TransitionError> {
        if self.status == to {
            return Ok(());
        }
        if !allowed.contains(&self.status) {
            return Err(TransitionError {
                clip: self.name.clone(),
                action,
                from: self.status,
                hint,
            });
        }
        self.status = to;
        Ok(())
    }

    /// `new` → `in_review` (the studio calls it when the clip is first opened).
    pub fn start_review(&mut self) -> Result<(), TransitionError> {
        self.transition(
            "start reviewing",
            &[ClipStatus::New],
            ClipStatus::InReview,
            "",
        )
    }

    /// `new` / `in_review` → `approved` (approving an approved clip does nothing).
    pub fn approve(&mut self) -> Result<(), TransitionError> {
        self.transition(
            "approve",
            &[ClipStatus::New, ClipStatus::InReview],
            ClipStatus::Approved,
            " (reopen it first)",
        )
    }

    /// `new` / `in_review` → `rejected` (rejecting a rejected clip does nothing).
    pub fn reject(&mut self) -> Result<(), TransitionError> {
        self.transition(
            "reject",
            &[ClipStatus::New, ClipStatus::InReview],
            ClipStatus::Rejected,
            " (reopen it first)",
        )
    }

    /// `approved` / `rejected` → `in_review`.
    pub fn reopen(&mut self) -> Result<(), TransitionError> {
        self.transition(
            "reopen",
            &[ClipStatus::Approved, ClipStatus::Rejected],
            ClipStatus::InReview,
            " (only approved or rejected clips are reopened)",
        )
    }
}

/// Why a project could not be read, written or used.
#[derive(Debug, thiserror::Error)]
pub enum ProjectError {
    #[error("project file {}: cannot {op}: {source}", .path.display())]
    Io {
        path: PathBuf,
        op: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("project file {}: not valid JSON at line {line}, column {column}: {message}", .path.display())]
    Syntax {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("project file {}: key \"{key}\": {message}{}", .path.display(), .line.map_or(String::new(), |(l, c)| format!(" (line {l}, column {c})")))]
    Value {
        path: PathBuf,
        /// JSON path of the bad value, e.g. `clips[2].status`.
        key: String,
        /// serde's message: what was expected, what was found.
        message: String,
        line: Option<(usize, usize)>,
    },
    #[error("project file {}: unknown project version {found}: this build reads version {}", .path.display(), PROJECT_VERSION)]
    Version { path: PathBuf, found: u64 },
    #[error("project file {}: cannot write it: {message}", .path.display())]
    Serialize { path: PathBuf, message: String },
    #[error("project {}: no clip {wanted} (the project has: {have})", .path.display())]
    NoSuchClip {
        path: PathBuf,
        wanted: String,
        have: String,
    },
    #[error("project {}: clip name \"{name}\" is used by {count} clips: name them apart", .path.display())]
    AmbiguousClip {
        path: PathBuf,
        name: String,
        count: usize,
    },
}

/// Which file [`Project::recover`] loaded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LoadedFrom {
    /// The project file itself.
    Project,
    /// `NAME.autosave`, newer than the project file (or the project file is gone).
    Autosave,
}

/// What [`Project::recover`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct Recovered {
    pub project: Project,
    pub from: LoadedFrom,
    /// The file that was loaded.
    pub path: PathBuf,
    /// Why a newer autosave was *not* used (it could not be read), for the UI to show.
    pub warning: Option<String>,
}

fn project_dir(project_file: &Path) -> PathBuf {
    match project_file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// `path` with `suffix` appended to its file name (`a.mmproj.json` → `a.mmproj.json.bak`).
pub fn sibling_path(path: &Path, suffix: &str) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(suffix);
    path.with_file_name(name)
}

/// The autosave file of a project file (`NAME.autosave`).
pub fn autosave_path(path: &Path) -> PathBuf {
    sibling_path(path, ".autosave")
}

/// How many earlier states [`Project::save`] keeps: `NAME.bak`, `NAME.bak.1`, `NAME.bak.2`.
pub const BACKUP_GENERATIONS: usize = 3;

/// The backup of the previous save (`NAME.bak`).
pub fn backup_path(path: &Path) -> PathBuf {
    sibling_path(path, ".bak")
}

/// The `generation`-th backup: 0 is `NAME.bak` (the previous save), 1 is `NAME.bak.1`, ….
pub fn backup_generation_path(path: &Path, generation: usize) -> PathBuf {
    if generation == 0 {
        backup_path(path)
    } else {
        sibling_path(path, &format!(".bak.{generation}"))
    }
}

/// A serde_ignored path as the project's key notation: `clips[2].settings.recon.x`.
fn json_path(p: &serde_ignored::Path<'_>) -> String {
    use serde_ignored::Path as P;
    match p {
        P::Root => String::new(),
        P::Seq { parent, index } => format!("{}[{index}]", json_path(parent)),
        P::Map { parent, key } => {
            let up = json_path(parent);
            if up.is_empty() {
                key.clone()
            } else {
                format!("{up}.{key}")
            }
        }
        P::Some { parent } | P::NewtypeStruct { parent } | P::NewtypeVariant { parent } => {
            json_path(parent)
        }
    }
}

/// Line and column (1-based) of the first `"needle"` in `text` at or after `from_line`.
fn locate(text: &str, needle: &str, from_line: usize) -> Option<(usize, usize)> {
    let quoted = format!("\"{needle}\"");
    text.lines()
        .enumerate()
        .skip(from_line.saturating_sub(1))
        .find_map(|(i, l)| l.find(&quoted).map(|c| (i + 1, c + 1)))
}

fn check_field<T: serde::de::DeserializeOwned>(
    value: Option<&serde_json::Value>,
    key: String,
) -> Result<(), (String, String)> {
    match value {
        None => Ok(()),
        Some(v) => T::deserialize(v)
            .map(|_| ())
            .map_err(|e| (key, e.to_string())),
    }
}

/// Finds the deepest key we know whose value does not deserialize, for a specific message.
fn find_bad_value(v: &serde_json::Value) -> Option<(String, String)> {
    let obj = v.as_object()?;
    if let Some(clips) = obj.get("clips") {
        let Some(arr) = clips.as_array() else {
            return Some((
                "clips".into(),
                format!("expected an array of clips, found {}", kind_of(clips)),
            ));
        };
        for (i, c) in arr.iter().enumerate() {
            let at = |k: &str| format!("clips[{i}].{k}");
            let Some(co) = c.as_object() else {
                return Some((
                    format!("clips[{i}]"),
                    format!("expected a clip object, found {}", kind_of(c)),
                ));
            };
            let r = check_field::<String>(co.get("name"), at("name"))
                .and_then(|()| check_field::<PathBuf>(co.get("source"), at("source")))
                .and_then(|()| check_field::<ClipStatus>(co.get("status"), at("status")))
                .and_then(|()| check_field::<String>(co.get("notes"), at("notes")))
                .and_then(|()| {
                    let Some(e) = co.get("edits").and_then(|e| e.as_object()) else {
                        return check_field::<ReconEdits>(co.get("edits"), at("edits"));
                    };
                    check_field::<crate::recon::contacts::BandEdits>(
                        e.get("band"),
                        at("edits.band"),
                    )
                    .and_then(|()| {
                        check_field::<crate::recon::contacts::PartOverrides>(
                            e.get("parts"),
                            at("edits.parts"),
                        )
                    })
                    .and_then(|()| {
                        if let Some(t) = e.get("terrain").and_then(|t| t.as_array()) {
                            for (k, edit) in t.iter().enumerate() {
                                check_field::<crate::scene::primitives::PrimitiveEdit>(
                                    Some(edit),
                                    at(&format!("edits.terrain[{k}]")),
                                )?;
                            }
                        }
                        check_field::<ReconEdits>(co.get("edits"), at("edits"))
                    })
                })
                .and_then(|()| {
                    let Some(s) = co.get("settings").and_then(|s| s.as_object()) else {
                        return check_field::<RunSettings>(co.get("settings"), at("settings"));
                    };
                    check_field::<crate::recon::settings::ReconSettings>(
                        s.get("recon"),
                        at("settings.recon"),
                    )
                    .and_then(|()| {
                        check_field::<crate::recon::contacts::ContactSettings>(
                            s.get("contacts"),
                            at("settings.contacts"),
                        )
                    })
                    .and_then(|()| {
                        check_field::<crate::scene::stage::SceneSettings>(
                            s.get("scene"),
                            at("settings.scene"),
                        )
                    })
                    .and_then(|()| {
                        check_field::<crate::retarget::RetargetSettings>(
                            s.get("retarget"),
                            at("settings.retarget"),
                        )
                    })
                    .and_then(|()| check_field::<RunSettings>(co.get("settings"), at("settings")))
                });
            if let Err(e) = r {
                return Some(e);
            }
        }
    }
    None
}

fn kind_of(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "a boolean",
        serde_json::Value::Number(_) => "a number",
        serde_json::Value::String(_) => "a string",
        serde_json::Value::Array(_) => "an array",
        serde_json::Value::Object(_) => "an object",
    }
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, fsync,
/// rename over `path`, fsync of the folder.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ProjectError> {
    let io = |op: &'static str, p: &Path| {
        let p = p.to_path_buf();
        move |source| ProjectError::Io {
            path: p,
            op,
            source,
        }
    };
    let tmp = sibling_path(path, &format!(".tmp{}", std::process::id()));
    let result = (|| {
        // The file is closed (end of this block) before it is renamed.
        {
            let mut f = File::create(&tmp).map_err(io("create a temporary file", &tmp))?;
            f.write_all(bytes).map_err(io("write", &tmp))?;
            f.sync_all().map_err(io("sync", &tmp))?;
        }
        std::fs::rename(&tmp, path).map_err(io("rename the temporary file over", path))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result?;
    // The rename itself is durable once the folder is synced (best effort: not every
    // platform opens folders).
    if let Ok(d) = File::open(project_dir(path)) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// How old a temporary file of [`write_atomic`] must be before a save takes it for the
/// leftover of a process that was killed while writing (a write takes milliseconds).
const STALE_TEMPORARY: std::time::Duration = std::time::Duration::from_secs(60);

/// Removes `NAME.tmp<pid>`, `NAME.bak.tmp<pid>`, … beside `path` that are older than
/// [`STALE_TEMPORARY`]: what savers killed mid-write left (best effort; a file that
/// cannot be removed stays).
fn remove_stale_temporaries(path: &Path) {
    let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return;
    };
    let Ok(entries) = std::fs::read_dir(project_dir(path)) else {
        return;
    };
    let now = std::time::SystemTime::now();
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        let Some(rest) = file.strip_prefix(name.as_str()) else {
            continue;
        };
        let ours = [".tmp", ".bak.tmp", ".autosave.tmp"].iter().any(|prefix| {
            rest.strip_prefix(prefix)
                .is_some_and(|pid| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
        });
        let old = e
            .metadata()
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| now.duration_since(t).ok())
            .is_some_and(|age| age > STALE_TEMPORARY);
        if ours && old {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

fn modified(path: &Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

impl Project {
    /// An empty project.
    pub fn new() -> Self {
        Self::default()
    }

    /// Parses project JSON; `path` names the file in errors.
    pub fn from_json(text: &str, path: &Path) -> Result<Self, ProjectError> {
        Self::parse(text, path, false)
    }

    /// [`Project::from_json`] for a project that did not come from a file of ours (the web
    /// studio's POST): the top level must also carry `version` and `clips`.
    pub fn from_json_strict(text: &str, path: &Path) -> Result<Self, ProjectError> {
        Self::parse(text, path, true)
    }

    /// [`Project::from_json`], and with `strict` [`Project::from_json_strict`].
    fn parse(text: &str, path: &Path, strict: bool) -> Result<Self, ProjectError> {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| ProjectError::Syntax {
                path: path.to_path_buf(),
                line: e.line(),
                column: e.column(),
                message: strip_position(&e.to_string()),
            })?;
        if !value.is_object() {
            return Err(ProjectError::Value {
                path: path.to_path_buf(),
                key: "(top level)".into(),
                message: format!(
                    "expected an object with \"version\" and \"clips\", found {}",
                    kind_of(&value)
                ),
                line: Some((1, 1)),
            });
        }
        match value.get("version") {
            None => {}
            Some(v) => match v.as_u64() {
                Some(n) if n == u64::from(PROJECT_VERSION) => {}
                Some(n) => {
                    return Err(ProjectError::Version {
                        path: path.to_path_buf(),
                        found: n,
                    });
                }
                None => {
                    return Err(ProjectError::Value {
                        path: path.to_path_buf(),
                        key: "version".into(),
                        message: format!("expected a whole number ({PROJECT_VERSION}), found {v}"),
                        line: locate(text, "version", 1),
                    });
                }
            },
        }
        let mut unknown: Vec<String> = Vec::new();
        let project = serde_ignored::deserialize(
            &mut serde_json::Deserializer::from_str(text),
            |p: serde_ignored::Path<'_>| unknown.push(json_path(&p)),
        )
        .map_err(|e: serde_json::Error| {
            let (key, message) = find_bad_value(&value)
                .unwrap_or_else(|| ("(unknown)".into(), strip_position(&e.to_string())));
            ProjectError::Value {
                path: path.to_path_buf(),
                key,
                message: strip_position(&message),
                line: Some((e.line(), e.column())),
            }
        })?;
        if let Some(first) = unknown.first() {
            let name = first.rsplit(['.', ']']).next().unwrap_or(first);
            return Err(ProjectError::Value {
                path: path.to_path_buf(),
                key: first.clone(),
                message: format!(
                    "unknown key (this build does not know it; loading would drop it){}",
                    if unknown.len() > 1 {
                        format!(
                            "; {} unknown keys in all: {}",
                            unknown.len(),
                            unknown.join(", ")
                        )
                    } else {
                        String::new()
                    }
                ),
                line: locate(text, name, 1),
            });
        }
        if strict
            && let Some(key) = ["version", "clips"]
                .into_iter()
                .find(|k| value.get(k).is_none())
        {
            return Err(ProjectError::Value {
                path: path.to_path_buf(),
                key: key.into(),
                message: format!(
                    "missing: a project must carry \"version\": {PROJECT_VERSION} and \"clips\": [...]"
                ),
                line: None,
            });
        }
        Ok(project)
    }

    /// Reads a project file.
    pub fn load(path: &Path) -> Result<Self, ProjectError> {
        let text = std::fs::read_to_string(path).map_err(|source| ProjectError::Io {
            path: path.to_path_buf(),
            op: "read",
            source,
        })?;
        Self::from_json(&text, path)
    }

    /// The project as pretty JSON (what [`Project::save`] writes).
    pub fn to_json(&self, path: &Path) -> Result<String, ProjectError> {
        let mut s = serde_json::to_string_pretty(self).map_err(|e| ProjectError::Serialize {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        s.push('\n');
        Ok(s)
    }

    /// Saves atomically; the previous file, if any, becomes `NAME.bak` and the earlier
    /// backups move down one generation (`NAME.bak` → `NAME.bak.1` → `NAME.bak.2`; the
    /// oldest of [`BACKUP_GENERATIONS`] is dropped). Saving the same content again keeps
    /// the backups as they are (an autosave loop does not push real history out). A stale
    /// `NAME.autosave` is removed (the saved file is now the newest).
    ///
    /// Every step is a rename or an atomic write, and the project file is replaced last:
    /// killed at any moment, the project file holds the old state or the new one.
    pub fn save(&self, path: &Path) -> Result<(), ProjectError> {
        let json = self.to_json(path)?;
        if path.exists() {
            let old = std::fs::read(path).map_err(|source| ProjectError::Io {
                path: path.to_path_buf(),
                op: "read (for the backup)",
                source,
            })?;
            if old != json.as_bytes() {
                for g in (1..BACKUP_GENERATIONS).rev() {
                    let from = backup_generation_path(path, g - 1);
                    if from.exists() {
                        let to = backup_generation_path(path, g);
                        std::fs::rename(&from, &to).map_err(|source| ProjectError::Io {
                            path: from.clone(),
                            op: "move the backup down a generation",
                            source,
                        })?;
                    }
                }
                write_atomic(&backup_path(path), &old)?;
            }
        }
        write_atomic(path, json.as_bytes())?;
        let auto = autosave_path(path);
        if auto.exists() {
            std::fs::remove_file(&auto).map_err(|source| ProjectError::Io {
                path: auto,
                op: "remove the stale autosave",
                source,
            })?;
        }
        remove_stale_temporaries(path);
        Ok(())
    }

    /// Writes `NAME.autosave` beside `path` atomically (the project file is untouched).
    pub fn autosave(&self, path: &Path) -> Result<PathBuf, ProjectError> {
        let auto = autosave_path(path);
        write_atomic(&auto, self.to_json(path)?.as_bytes())?;
        Ok(auto)
    }

    /// Loads the project at `path`, or its autosave when that is newer (or the project
    /// file is missing). An unreadable newer autosave falls back to the project file
    /// with a warning.
    pub fn recover(path: &Path) -> Result<Recovered, ProjectError> {
        let auto = autosave_path(path);
        let (tp, ta) = (modified(path), modified(&auto));
        let auto_newer = match (tp, ta) {
            (_, None) => false,
            (None, Some(_)) => true,
            (Some(p), Some(a)) => a > p,
        };
        if auto_newer {
            match Self::load(&auto) {
                Ok(project) => {
                    return Ok(Recovered {
                        project,
                        from: LoadedFrom::Autosave,
                        path: auto,
                        warning: None,
                    });
                }
                Err(e) if tp.is_some() => {
                    let project = Self::load(path)?;
                    return Ok(Recovered {
                        project,
                        from: LoadedFrom::Project,
                        path: path.to_path_buf(),
                        warning: Some(format!("the newer autosave was not used: {e}")),
                    });
                }
                Err(e) => return Err(e),
            }
        }
        Ok(Recovered {
            project: Self::load(path)?,
            from: LoadedFrom::Project,
            path: path.to_path_buf(),
            warning: None,
        })
    }

    /// Adds a clip bundle folder under `name`; its source is stored relative to the
    /// folder of `project_file` when possible. Returns its index.
    pub fn add_clip(&mut self, project_file: &Path, name: &str, clip_dir: &Path) -> usize {
        let source = relative_source(project_file, clip_dir);
        self.clips.push(ProjectClip::new(name, source));
        self.clips.len() - 1
    }

    /// The clip whose source is `clip_dir` (compared canonicalised), else the one named
    /// `name` (an error when several share it, or none matches).
    pub fn find_clip(
        &self,
        project_file: &Path,
        clip_dir: &Path,
        name: &str,
    ) -> Result<usize, ProjectError> {
        let want = std::fs::canonicalize(clip_dir).ok();
        if let Some(w) = &want
            && let Some(i) = self.clips.iter().position(|c| {
                std::fs::canonicalize(c.source_path(project_file))
                    .ok()
                    .as_ref()
                    == Some(w)
            })
        {
            return Ok(i);
        }
        let named: Vec<usize> = (0..self.clips.len())
            .filter(|&i| self.clips[i].name == name)
            .collect();
        match named.as_slice() {
            [i] => Ok(*i),
            [] => Err(ProjectError::NoSuchClip {
                path: project_file.to_path_buf(),
                wanted: format!("with source {} or name \"{name}\"", clip_dir.display()),
                have: if self.clips.is_empty() {
                    "no clips".into()
                } else {
                    self.clips
                        .iter()
                        .map(|c| format!("\"{}\" ({})", c.name, c.source.display()))
                        .collect::<Vec<_>>()
                        .join(", ")
                },
            }),
            many => Err(ProjectError::AmbiguousClip {
                path: project_file.to_path_buf(),
                name: name.into(),
                count: many.len(),
            }),
        }
    }

    /// The clips with status `approved`, in project order.
    pub fn approved(&self) -> impl Iterator<Item = &ProjectClip> {
        self.clips
            .iter()
            .filter(|c| c.status == ClipStatus::Approved)
    }
}

/// serde_json appends " at line L column C"; the errors here say it their own way.
fn strip_position(msg: &str) -> String {
    match msg.rfind(" at line ") {
        Some(i) => msg[..i].to_string(),
        None => msg.to_string(),
    }
}

fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            std::env::current_dir()
                .map(|d| d.join(p))
                .unwrap_or_else(|_| p.to_path_buf())
        }
    })
}

/// `clip_dir` relative to the project file's folder when they share a root (with `..`
/// steps where needed, at most two), else absolute.
pub fn relative_source(project_file: &Path, clip_dir: &Path) -> PathBuf {
    let base = absolute(&project_dir(project_file));
    let target = absolute(clip_dir);
    let b: Vec<Component> = base.components().collect();
    let t: Vec<Component> = target.components().collect();
    let common = b.iter().zip(&t).take_while(|(x, y)| x == y).count();
    let ups = b.len() - common;
    if common == 0 || ups > 2 {
        return target;
    }
    let mut rel = PathBuf::new();
    for _ in 0..ups {
        rel.push("..");
    }
    for c in &t[common..] {
        rel.push(c.as_os_str());
    }
    if rel.as_os_str().is_empty() {
        rel.push(".");
    }
    rel
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn transitions() {
        let mut c = ProjectClip::new("a", "a");
        c.start_review().unwrap();
        assert_eq!(c.status, ClipStatus::InReview);
        c.approve().unwrap();
        c.approve().unwrap();
        assert!(c.reject().unwrap_err().to_string().contains("reopen"));
        c.reopen().unwrap();
        assert_eq!(c.status, ClipStatus::InReview);
        c.reject().unwrap();
        assert!(c.approve().is_err());
        c.reopen().unwrap();
        assert!(c.reopen().is_ok()); // already in review: no change
        let mut n = ProjectClip::new("b", "b");
        assert!(n.reopen().is_err());
    }

    #[test]
    fn relative_sources() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("proj").join("x.mmproj.json");
        std::fs::create_dir_all(tmp.path().join("proj/clips/jb1")).unwrap();
        std::fs::create_dir_all(tmp.path().join("other/cb1")).unwrap();
        assert_eq!(
            relative_source(&p, &tmp.path().join("proj/clips/jb1")),
            PathBuf::from("clips/jb1")
        );
        assert_eq!(
            relative_source(&p, &tmp.path().join("other/cb1")),
            PathBuf::from("../other/cb1")
        );
    }
}
