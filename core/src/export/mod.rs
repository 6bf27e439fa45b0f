//! Export-folder writers (DESIGN.md, "Export folder").
//!
//! - [`motion`]: the robot reference files trainers consume: `motion.csv`, `motion.npz`,
//!   `motion_gmr.pkl`.

pub mod motion;
mod pickle;
