//! MeshMimic Studio application library: what the command line and the studio share, so
//! that integration tests drive the real app.
//!
//! * [`cli`]: the command line (`meshmimic …`);
//! * [`pipeline`]: [`pipeline::export_clip`], the whole pipeline on one clip and its
//!   export folder (`meshmimic run`, `meshmimic export`, the studio's export);
//! * [`demo`]: [`demo::ensure_demo_project`], the built-in demo project;
//! * [`synth`]: synthetic clip bundles as `meshmimic synth` writes them;
//! * `studio` (feature `gui`): the studio GUI.

pub mod cli;
pub mod demo;
pub mod pipeline;
#[cfg(feature = "gui")]
pub mod studio;
pub mod synth;
