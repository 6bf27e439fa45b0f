//! MeshMimic Studio core: algorithms and IO, no GUI crates.
//!
//! See `ARCHITECTURE.md` at the workspace root for the module table.

pub mod bundle;
pub mod eval;
pub mod export;
pub mod geometry;
pub mod import;
pub mod mesh;
pub mod metrics;
pub mod mocap;
pub mod npz;
pub mod project;
pub mod quality;
pub mod recon;
pub mod retarget;
pub mod robot;
pub mod run;
pub mod scene;
pub mod skeleton;
pub mod stats;
pub mod synth;
pub mod tsdf;
