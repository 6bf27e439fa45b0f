//! Command-line parsing and dispatch (DESIGN.md "◆ Headless command line").

mod batch;
mod bench;
mod eval;
mod export;
mod import;
mod project;
pub mod robot;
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
    /// Write a synthetic clip bundle with ground truth: one of the paper's eight scenes, or
    /// a real motion capture staged on its terrain (`--motion`).
    Synth(synth::SynthArgs),
    /// Benchmarks: `fidelity` runs the pipeline on clips made from real motion capture and
    /// scores them against their ground truth.
    Bench(bench::BenchArgs),
    /// The whole pipeline on one clip: scene → contacts → alignment → consistency → retarget.
    Run(run::RunArgs),
    /// A clip bundle from a video and the front-end tools' own outputs (π³, SAM2, SAM 3D
    /// Body).
    Import(import::ImportArgs),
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
        /// The robot to retarget to (it becomes the project's robot).
        #[command(flatten)]
        robot: robot::RobotArgs,
    },
    /// Robots: `profile MODEL` proposes a retarget profile for an MJCF/URDF robot.
    Robot(robot::RobotCommand),
    /// Serve the web studio (web/build.sh builds it) and a project's clips over HTTP.
    Serve(ServeArgs),
    /// Check a clip bundle and print what it holds.
    Inspect {
        /// The clip bundle folder.
        clip: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// The project file (default: the built-in demo project, as `meshmimic` opens).
    project: Option<PathBuf>,
    /// The port (0: any free one; the address is printed).
    #[arg(long, default_value_t = 8080)]
    port: u16,
    /// The address to listen on; anything but loopback exposes the project's files.
    #[arg(long, default_value = "127.0.0.1")]
    bind: std::net::IpAddr,
    /// Accept the project file back (the studio's save); read-only without it.
    #[arg(long)]
    allow_edits: bool,
    /// The built web studio (default: $MESHMIMIC_WEB_DIR, ./web/dist, or the source tree's
    /// web/dist).
    #[arg(long)]
    web_dir: Option<PathBuf>,
    /// Seconds a client may take to send its request head before it is answered 408 and
    /// dropped (slow clients cannot hold the server's worker threads).
    #[arg(long, default_value_t = 5.0, value_name = "SECONDS")]
    client_timeout: f64,
}

fn serve(a: &ServeArgs) -> anyhow::Result<()> {
    use std::io::Write;
    let project = match &a.project {
        Some(p) => p.clone(),
        None => {
            let dir = crate::demo::default_demo_dir()?;
            eprintln!(
                "serving the demo project in {} (written on first start)",
                dir.display()
            );
            crate::demo::ensure_demo_project(&dir)?
        }
    };
    let server = crate::serve::Server::bind(&crate::serve::ServeOptions {
        project: project.clone(),
        bind: a.bind,
        port: a.port,
        allow_edits: a.allow_edits,
        web_dir: a.web_dir.clone(),
        timeouts: crate::serve::Timeouts {
            head: std::time::Duration::try_from_secs_f64(a.client_timeout)
                .ok()
                .filter(|d| !d.is_zero())
                .ok_or_else(|| {
                    anyhow::anyhow!(
                        "--client-timeout {}: expected a positive number of seconds",
                        a.client_timeout
                    )
                })?,
            ..crate::serve::Timeouts::default()
        },
    })?;
    let addr = server
        .addr()
        .ok_or_else(|| anyhow::anyhow!("the server has no IP address"))?;
    // Written without println!: a reader that closes the pipe after the first line
    // (`meshmimic serve | head -1`, a test reading the address) must not make the next
    // write panic and take the server down.
    let mut banner = format!(
        "serving {} at http://{addr}/ ({}; web studio from {})\n",
        project.display(),
        if a.allow_edits {
            "edits are saved back"
        } else {
            "read-only"
        },
        server.web_dir().display()
    );
    if a.allow_edits {
        // For scripts (curl): the studio page gets it from api/manifest.
        banner.push_str(&format!(
            "saving takes POST /api/project with Content-Type: application/json and {}: {}\n",
            crate::serve::TOKEN_HEADER,
            server.token()
        ));
    }
    let mut out = std::io::stdout();
    let _ = out.write_all(banner.as_bytes()).and_then(|()| out.flush());
    server.run();
    Ok(())
}

pub fn run() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Some(Command::Synth(a)) => synth::run(&a),
        Some(Command::Bench(a)) => bench::run(&a),
        Some(Command::Eval(a)) => eval::run(&a),
        Some(Command::Run(a)) => run::run(&a),
        Some(Command::Export(a)) => export::run(&a),
        Some(Command::Import(a)) => import::run(&a),
        Some(Command::Project(a)) => project::run(&a),
        Some(Command::Scene(a)) => scene::run(&a),
        Some(Command::Inspect { clip, json }) => eval::inspect(&clip, json),
        Some(Command::Serve(a)) => serve(&a),
        #[cfg(feature = "gui")]
        Some(Command::Studio { paths, robot }) => studio_open(&paths, &robot),
        Some(Command::Robot(a)) => robot::run(&a),
        #[cfg(feature = "gui")]
        None => studio_open(&[], &robot::RobotArgs::default()),
        #[cfg(not(feature = "gui"))]
        None => anyhow::bail!(
            "this build has no studio GUI (built without the `gui` feature); see `meshmimic --help`"
        ),
    }
}

/// Opens the studio on a project file, on clip folders, or (no paths) on the demo project.
#[cfg(feature = "gui")]
fn studio_open(paths: &[PathBuf], robot: &robot::RobotArgs) -> anyhow::Result<()> {
    let project_robot = match &robot.robot {
        Some(model) => {
            // Checked now (a clear error before the window opens), then kept in the project.
            robot::load(model, robot.profile.as_deref())?;
            let abs =
                |p: &std::path::Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
            Some(meshmimic_core::project::ProjectRobot {
                model: abs(model),
                profile: robot.profile.as_deref().map(abs),
            })
        }
        None => None,
    };
    if paths.is_empty() {
        let dir = crate::demo::default_demo_dir()?;
        if !crate::demo::demo_ready(&dir) {
            // First start: the window and its progress at once, the clips on a thread.
            eprintln!(
                "writing the demo project into {} (first start)",
                dir.display()
            );
            return crate::studio::launch::run(dir, project_robot);
        }
    }
    let (mut project, path) = crate::studio::open_paths(paths)?;
    if let Some(r) = project_robot {
        project.robot = Some(match &path {
            Some(file) => robot_relative_to(r, file),
            None => r,
        });
    }
    crate::studio::run(project, path)
}

/// The robot's paths relative to the project file's folder where they lie inside it (the
/// project and its robot move together); absolute otherwise.
#[cfg(feature = "gui")]
fn robot_relative_to(
    r: meshmimic_core::project::ProjectRobot,
    project_file: &std::path::Path,
) -> meshmimic_core::project::ProjectRobot {
    let dir = project_file
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    let Ok(dir) = std::fs::canonicalize(dir) else {
        return r;
    };
    let rel = |p: PathBuf| {
        p.strip_prefix(&dir)
            .map(std::path::Path::to_path_buf)
            .unwrap_or(p)
    };
    meshmimic_core::project::ProjectRobot {
        model: rel(r.model),
        profile: r.profile.map(rel),
    }
}

#[cfg(all(test, feature = "gui"))]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn studio_robot_paths_are_kept_relative_inside_the_project_folder() {
        let tmp = tempfile::tempdir().unwrap();
        let root = std::fs::canonicalize(tmp.path()).unwrap();
        std::fs::create_dir_all(root.join("project/robots")).unwrap();
        std::fs::create_dir_all(root.join("elsewhere")).unwrap();
        let inside = root.join("project/robots/g1.xml");
        let outside = root.join("elsewhere/g1.retarget.toml");
        std::fs::write(&inside, "<mujoco/>").unwrap();
        std::fs::write(&outside, "").unwrap();
        let file = root.join("project/clips.mmproj.json");
        let r = robot_relative_to(
            meshmimic_core::project::ProjectRobot {
                model: inside.clone(),
                profile: Some(outside.clone()),
            },
            &file,
        );
        assert_eq!(r.model, PathBuf::from("robots/g1.xml"));
        assert_eq!(r.profile.as_deref(), Some(outside.as_path()));
        // Resolved against the project file, both come back as they were.
        let (model, profile) = r.paths(&file);
        assert_eq!(model, inside);
        assert_eq!(profile, Some(outside));
    }
}
