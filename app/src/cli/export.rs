//! `meshmimic export`: every approved clip of a project → `OUT/<clip name>/`.

use super::batch::{Job, Options, failures, jobs_or_cores, run_jobs, summarize};
use anyhow::Context;
use clap::Args;
use meshmimic_core::project::{ClipStatus, Project};
use std::collections::HashSet;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// The project file (`NAME.mmproj.json`).
    project: PathBuf,
    /// Parent folder: each approved clip is written to OUT/<clip name>/.
    #[arg(long)]
    out: PathBuf,
    /// Print a JSON summary (exported clips with their reports' figures, skipped clips).
    #[arg(long)]
    json: bool,
    /// Stream each clip's run live to a rerun viewer (one recording per clip; see
    /// `meshmimic run --rerun`). No viewer there is a warning, not an error.
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = super::run::DEFAULT_RERUN_URL)]
    rerun: Option<String>,
    /// Clips exported at once (0: one per core); their stages share one thread pool. A
    /// failing clip is reported and the others go on.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Leave a clip's finished export folder as it is (every file there): a re-run redoes
    /// only what is missing.
    #[arg(long)]
    skip_existing: bool,
    #[command(flatten)]
    robot: super::robot::RobotArgs,
}

/// A clip name that is a plain folder name (no separators, not `.`/`..`, not empty).
fn check_folder_name(name: &str) -> anyhow::Result<()> {
    let bad = name.is_empty()
        || name == "."
        || name == ".."
        || name.contains(['/', '\\', '\0'])
        || name.trim() != name;
    if bad {
        anyhow::bail!(
            "clip name \"{name}\" cannot be an export folder name (it must be a plain, non-empty folder name)"
        );
    }
    Ok(())
}

pub fn run(a: &ExportArgs) -> anyhow::Result<()> {
    let project = Project::load(&a.project)?;
    let approved: Vec<_> = project.approved().collect();
    let skipped: Vec<&str> = project
        .clips
        .iter()
        .filter(|c| c.status != ClipStatus::Approved)
        .map(|c| c.name.as_str())
        .collect();
    // Check everything that can be checked before the long work starts.
    let mut seen = HashSet::new();
    for c in &approved {
        check_folder_name(&c.name).with_context(|| format!("project {}", a.project.display()))?;
        if !seen.insert(c.name.as_str()) {
            anyhow::bail!(
                "project {}: two approved clips are named \"{}\": they would export to the same folder",
                a.project.display(),
                c.name
            );
        }
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let robot = a.robot.spec(Some((&project, &a.project)))?;
    let jobs: Vec<Job> = approved
        .iter()
        .map(|c| Job {
            name: c.name.clone(),
            source: c.source_path(&a.project),
            out: a.out.join(&c.name),
            settings: c.settings.clone(),
            edits: c.edits.clone(),
            robot: robot.clone(),
        })
        .collect();
    let options = Options {
        jobs: jobs_or_cores(a.jobs),
        skip_existing: a.skip_existing,
        rerun: a.rerun.clone(),
        quiet: a.json,
    };
    let outcomes = run_jobs(&jobs, &options);
    let (entries, [done, existing, failed]) = summarize(&jobs, &outcomes);
    let exported: Vec<&serde_json::Value> = entries
        .iter()
        .filter(|e| e["status"] == "exported" || e["status"] == "skipped")
        .collect();
    let failed_entries: Vec<&serde_json::Value> =
        entries.iter().filter(|e| e["status"] == "failed").collect();
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "project": a.project.display().to_string(),
                "out": a.out.display().to_string(),
                "exported": exported,
                "failed": failed_entries,
                "skipped": skipped,
            }))?
        );
    } else {
        println!(
            "{} exported{}, {} failed, {} skipped as not approved → {}",
            done,
            if existing > 0 {
                format!(" ({existing} already finished, left as they were)")
            } else {
                String::new()
            },
            failed,
            skipped.len(),
            a.out.display()
        );
    }
    failures(&jobs, &outcomes)
}
