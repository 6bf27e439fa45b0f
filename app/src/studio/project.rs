//! The studio's project is core's ([`meshmimic_core::project`]): versioned JSON with
//! statuses, notes, edits and settings; atomic saves, autosave and recovery.

pub use meshmimic_core::project::{ClipStatus, LoadedFrom, Project, ProjectClip, Recovered};
