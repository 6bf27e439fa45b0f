//! Command-line parsing and dispatch (DESIGN.md "◆ Headless command line").

mod eval;
mod export;
mod project;
mod run;
mod scene;
mod synth;

use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "meshmimic",
    version,
    about = "MeshMimic Studio: human–terrain reconstruction and humanoid retargeting from monocular video"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Write a synthetic clip bundle with ground truth (the paper's eight scenes).
    Synth(synth::SynthArgs),
    /// The whole pipeline on one clip: scene → contacts → alignment → consistency → retarget.
    Run(run::RunArgs),
    /// Export every approved clip of a project to OUT/<clip name>/.
    Export(export::ExportArgs),
    /// Create a project from clip folders, or write the demo project.
    Project(project::ProjectArgs),
    /// Score a result folder (or the naive input) against the clip's ground truth.
    Eval(eval::EvalArgs),
    /// Run the scene stage alone: planar polygon primitives, export frame, TSDFs, terrain files.
    Scene(scene::SceneArgs),
    /// Open the studio on a project file or on clip bundle folders.
    #[cfg(feature = "gui")]
    Studio {
        /// A project file, or one or more clip bundle folders.
        paths: Vec<PathBuf>,
    },
    /// Check a clip bundle and print what it holds.
    Inspect {
        /// The clip bundle folder.
        clip: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

pub fn run() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Some(Command::Synth(a)) => synth::run(&a),
        Some(Command::Eval(a)) => eval::run(&a),
        Some(Command::Run(a)) => run::run(&a),
        Some(Command::Export(a)) => export::run(&a),
        Some(Command::Project(a)) => project::run(&a),
        Some(Command::Scene(a)) => scene::run(&a),
        Some(Command::Inspect { clip, json }) => eval::inspect(&clip, json),
        #[cfg(feature = "gui")]
        Some(Command::Studio { paths }) => studio_open(&paths),
        #[cfg(feature = "gui")]
        None => studio_open(&[]),
        #[cfg(not(feature = "gui"))]
        None => anyhow::bail!(
            "this build has no studio GUI (built without the `gui` feature); see `meshmimic --help`"
        ),
    }
}

/// Opens the studio on a project file, on clip folders, or (no paths) on the demo project.
#[cfg(feature = "gui")]
fn studio_open(paths: &[PathBuf]) -> anyhow::Result<()> {
    let (project, path) = crate::studio::open_paths(paths)?;
    crate::studio::run(project, path)
}
