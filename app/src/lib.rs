//! The `meshmimic` binary's library: the command line and (feature `gui`) the studio, so
//! that integration tests drive the real app.

pub mod cli;
#[cfg(feature = "gui")]
pub mod studio;
