//! Export-folder writers (DESIGN.md, "Export folder").
//!
//! - [`motion`]: the robot reference files trainers consume: `motion.csv`, `motion.npz`,
//!   `motion_gmr.pkl`.
//! - [`mcap`]: `recording.mcap`, the run for Foxglove.
//! - [`scene`]: `scene.xml`, the robot and the convex terrain for MuJoCo.

#[cfg(not(target_arch = "wasm32"))]
pub mod mcap;
pub mod motion;
mod pickle;
pub mod scene;
