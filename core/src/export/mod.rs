//! Export-folder writers (DESIGN.md, "Export folder").
//!
//! - [`motion`]: the robot reference files trainers consume: `motion.csv`, `motion.npz`,
//!   `motion_gmr.pkl`.
//! - [`scene`]: `scene.xml`, the robot and the convex terrain for MuJoCo.

pub mod motion;
mod pickle;
pub mod scene;
