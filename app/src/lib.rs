//! MeshMimic Studio application library: what the command line and the studio share.
//!
//! * [`pipeline`]: [`pipeline::export_clip`], the whole pipeline on one clip and its
//!   export folder (`meshmimic run`, `meshmimic export`);
//! * [`demo`]: [`demo::ensure_demo_project`], the built-in demo project;
//! * [`synth`]: synthetic clip bundles as `meshmimic synth` writes them.

pub mod demo;
pub mod pipeline;
pub mod synth;
