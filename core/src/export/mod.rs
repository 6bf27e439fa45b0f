//! Export-folder writers (DESIGN.md, "Export folder").
//!
//! - [`motion`]: the robot reference files trainers consume: `motion.csv`, `motion.npz`,
//!   `motion_gmr.pkl`.
//! - [`recording`]: the run as the recordings hold it ([`recording::Recording`]) and what
//!   both writers refuse.
//! - [`mcap`]: `recording.mcap`, the run for Foxglove.
//! - `rrd` (feature `rerun`, native only): `recording.rrd`, the run for the rerun viewer,
//!   and live streaming to one.
//! - [`scene`]: `scene.xml`, the robot and the convex terrain for MuJoCo.

#[cfg(not(target_arch = "wasm32"))]
pub mod mcap;
pub mod motion;
mod pickle;
pub mod recording;
#[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
pub mod rrd;
pub mod scene;
