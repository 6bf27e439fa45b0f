//! MeshMimic Studio application library: what the command line and the studio share, so
//! that integration tests drive the real app.
//!
//! * [`cli`]: the command line (`meshmimic …`);
//! * [`export`]: [`export::export_clip`], a clip's run ([`meshmimic_core::run::Run`]) and
//!   its export folder (`meshmimic run`, `meshmimic export`), and [`export::write_export`],
//!   the folder of a finished run (the studio's export of what it shows);
//! * [`demo`]: [`demo::ensure_demo_project`], the built-in demo project;
//! * [`synth`]: synthetic clip bundles as `meshmimic synth` writes them;
//! * [`bench`]: the fidelity benchmark over clips made from real motion capture;
//! * [`serve`]: `meshmimic serve`, the web studio's HTTP server;
//! * `studio` (feature `gui`): the studio GUI;
//! * `live` (feature `rerun`): `--rerun`, a run streamed live to a rerun viewer.
//!
//! On wasm32 (the web studio, `web/build.sh`) only `studio` is built: the command line,
//! the exporter and the synthetic clips write files and run threads.

#[cfg(not(target_arch = "wasm32"))]
pub mod bench;
#[cfg(not(target_arch = "wasm32"))]
pub mod cli;
#[cfg(not(target_arch = "wasm32"))]
pub mod demo;
#[cfg(not(target_arch = "wasm32"))]
pub mod export;
#[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
pub mod live;
#[cfg(not(target_arch = "wasm32"))]
pub mod serve;
#[cfg(feature = "gui")]
pub mod studio;
#[cfg(not(target_arch = "wasm32"))]
pub mod synth;
