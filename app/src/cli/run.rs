//! `meshmimic run`: the pipeline on one clip — scene → alignment → contacts → consistency →
//! retarget — writing the export folder (see [`crate::export::export_clip`]).

use crate::export::{NoObserver, RunObserver, export_clip_observed, load_edits, load_settings};
use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use meshmimic_core::bundle::read_bundle;
use meshmimic_core::project::Project;
use meshmimic_core::run::{ReconEdits, Report, RobotSpec, RunSettings};
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Args, Debug)]
pub struct RunArgs {
    /// The clip bundle; or several, for a batch (each exported to OUT/<its folder name>/).
    #[arg(required = true, num_args = 1..)]
    clips: Vec<PathBuf>,
    /// The export folder to write (for several clips: their parent folder).
    #[arg(long)]
    out: PathBuf,
    /// Settings file (TOML: [recon], [contacts], [scene], [retarget] tables and
    /// tsdf_source; missing fields take their defaults, unknown ones are an error).
    #[arg(long)]
    settings: Option<PathBuf>,
    /// Edits file (TOML or JSON: contact band strokes, part overrides, terrain edits, trim).
    #[arg(long)]
    edits: Option<PathBuf>,
    /// Project file: take this clip's settings and edits from it (the clip is matched by
    /// its source folder, else by name). Not with --settings or --edits.
    #[arg(long)]
    project: Option<PathBuf>,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Stream the run live to a rerun viewer: the losses as each solver iteration happens,
    /// then the results. URL default: rerun+http://127.0.0.1:9876/proxy. No viewer there
    /// is a warning, not an error; a URL that is not a rerun proxy URL is an error.
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = DEFAULT_RERUN_URL)]
    rerun: Option<String>,
    /// Several clips: how many run at once (0: one per core); their stages share one
    /// thread pool. A failing clip is reported and the others go on.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Leave a finished export folder as it is (every file there): a re-run, or one task
    /// per clip on a cluster, redoes only what is missing.
    #[arg(long)]
    skip_existing: bool,
    #[command(flatten)]
    robot: super::robot::RobotArgs,
}

/// The rerun viewer's default gRPC proxy URL (as `rerun` itself listens by default).
pub const DEFAULT_RERUN_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// The observer `--rerun URL` asks for: a live stream to that viewer (a warning and
/// nothing if it is not there), or nothing. An error for a malformed URL, or if this
/// build has no rerun.
pub fn rerun_observer(url: Option<&str>, name: &str) -> anyhow::Result<Box<dyn RunObserver>> {
    match url {
        None => Ok(Box::new(NoObserver)),
        #[cfg(all(feature = "rerun", not(target_arch = "wasm32")))]
        Some(url) => Ok(Box::new(crate::live::RerunLive::connect(url, name)?)),
        #[cfg(not(all(feature = "rerun", not(target_arch = "wasm32"))))]
        Some(_) => {
            let _ = name;
            anyhow::bail!("--rerun: this meshmimic was built without the `rerun` feature")
        }
    }
}

/// A bar for one clip's pipeline (percent, stage in the message).
pub fn clip_bar(len: u64) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{bar:30}] {percent:>3}% {msg} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}

/// The robot: `--robot`, else `--project`'s, else the built-in G1.
fn robot_for(a: &RunArgs) -> anyhow::Result<Arc<RobotSpec>> {
    let project = a
        .project
        .as_ref()
        .map(|p| Project::load(p).map(|pr| (pr, p.clone())))
        .transpose()?;
    a.robot
        .spec(project.as_ref().map(|(pr, p)| (pr, p.as_path())))
}

/// The settings and edits for one clip: from the project, or the files (or defaults).
fn clip_settings(
    a: &RunArgs,
    clip_dir: &std::path::Path,
    name: &str,
) -> anyhow::Result<(RunSettings, ReconEdits)> {
    match &a.project {
        Some(p) => {
            if a.settings.is_some() || a.edits.is_some() {
                anyhow::bail!(
                    "--project takes the clip's settings and edits from the project: give either --project or --settings/--edits, not both"
                );
            }
            let project = Project::load(p)?;
            let i = project.find_clip(p, clip_dir, name)?;
            let c = &project.clips[i];
            Ok((c.settings.clone(), c.edits.clone()))
        }
        None => Ok((
            a.settings
                .as_deref()
                .map(load_settings)
                .transpose()?
                .unwrap_or_default(),
            a.edits
                .as_deref()
                .map(load_edits)
                .transpose()?
                .unwrap_or_default(),
        )),
    }
}

pub fn run(a: &RunArgs) -> anyhow::Result<()> {
    if a.clips.len() > 1 {
        return run_batch(a);
    }
    let clip_dir = &a.clips[0];
    let clip = Arc::new(read_bundle(clip_dir)?);
    let (settings, edits) = clip_settings(a, clip_dir, &clip.meta.name)?;
    let robot = robot_for(a)?;
    if a.skip_existing && super::batch::is_finished_export(&a.out) {
        println!(
            "{}: skipped, a finished export is there → {}",
            clip.meta.name,
            a.out.display()
        );
        return Ok(());
    }
    let name = clip.meta.name.clone();
    let mut observer = rerun_observer(a.rerun.as_deref(), &name)?;
    let bar = clip_bar(100);
    let report = export_clip_observed(
        clip_dir,
        clip,
        &settings,
        &edits,
        robot,
        &a.out,
        &mut |stage, f| {
            bar.set_message(format!("{name}: {stage}"));
            bar.set_position((f * 100.0) as u64);
        },
        observer.as_mut(),
    );
    bar.finish_and_clear();
    let report = report.with_context(|| format!("exporting to {}", a.out.display()))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("{}", summary_line(&report, &a.out));
    }
    Ok(())
}

/// Several clips: each to OUT/<its folder name>/, `--jobs` at a time.
fn run_batch(a: &RunArgs) -> anyhow::Result<()> {
    use super::batch::{Job, Options, failures, jobs_or_cores, run_jobs, summarize};
    let robot = robot_for(a)?;
    let mut jobs = Vec::with_capacity(a.clips.len());
    let mut names = std::collections::HashSet::new();
    for dir in &a.clips {
        let folder = dir
            .canonicalize()
            .unwrap_or_else(|_| dir.clone())
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .ok_or_else(|| anyhow::anyhow!("{}: a clip folder has no name", dir.display()))?;
        if !names.insert(folder.clone()) {
            anyhow::bail!(
                "two clips are in folders named \"{folder}\": they would export to the same {}",
                a.out.join(&folder).display()
            );
        }
        // Settings are checked for every clip before the long work starts.
        let (settings, edits) = clip_settings(a, dir, &folder)?;
        jobs.push(Job {
            name: folder.clone(),
            source: dir.clone(),
            out: a.out.join(&folder),
            settings,
            edits,
            robot: robot.clone(),
        });
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let options = Options {
        jobs: jobs_or_cores(a.jobs),
        skip_existing: a.skip_existing,
        rerun: a.rerun.clone(),
        quiet: a.json,
    };
    let t0 = std::time::Instant::now();
    let outcomes = run_jobs(&jobs, &options);
    let (entries, [done, existing, failed]) = summarize(&jobs, &outcomes);
    let wall_s = t0.elapsed().as_secs_f64();
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "out": a.out.display().to_string(),
                "jobs": options.jobs,
                "wall_s": wall_s,
                "clips": entries,
            }))?
        );
    } else {
        println!(
            "{done} exported, {existing} already finished, {failed} failed in {wall_s:.1} s ({} at a time) → {}",
            options.jobs,
            a.out.display()
        );
    }
    failures(&jobs, &outcomes)
}

/// One line about an export: α, iterations, quality, metrics, folder.
pub fn summary_line(report: &Report, out: &std::path::Path) -> String {
    let q = &report.quality.human;
    let metric = |f: fn(&meshmimic_core::metrics::Metrics) -> f64| {
        report
            .metrics
            .as_ref()
            .map_or("n/a".into(), |m| format!("{:.1}", f(m)))
    };
    format!(
        "{}: α = {:.4}, {} + {} iterations, penetration max {:.3} m, foot skate {:.4} m/frame, W-MPJPE {} mm, WA-MPJPE {} mm → {}",
        report.clip,
        report.scale,
        report.losses.alignment_history.len(),
        report.losses.consistency_history.len(),
        q.penetration_max_m,
        q.foot_skate_m,
        metric(|m| m.w_mpjpe_mm),
        metric(|m| m.wa_mpjpe_mm),
        out.display()
    )
}
