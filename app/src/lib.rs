//! MeshMimic Studio application library: what the command line and the studio share, so
//! that integration tests drive the real app.
//!
//! * [`cli`]: the command line (`meshmimic …`);
//! * [`pipeline`]: [`pipeline::export_clip`], the whole pipeline on one clip and its
//!   export folder (`meshmimic run`, `meshmimic export`, the studio's export);
//! * [`demo`]: [`demo::ensure_demo_project`], the built-in demo project;
//! * [`synth`]: synthetic clip bundles as `meshmimic synth` writes them;
//! * `studio` (feature `gui`): the studio GUI;
//! * `live` (feature `rerun`): `--rerun`, a run streamed live to a rerun viewer.

pub mod cli;
pub mod demo;
#[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
pub mod live;
pub mod pipeline;
#[cfg(feature = "gui")]
pub mod studio;
pub mod synth;
