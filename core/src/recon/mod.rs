//! Human–scene reconstruction (paper §3.2): contacts, metric-scale alignment, kinematic
//! consistency.

pub mod banded;
pub mod bound;
pub mod contacts;
pub mod result;
pub mod settings;
pub mod solver;
