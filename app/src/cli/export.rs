//! `meshmimic export`: every approved clip of a project → `OUT/<clip name>/`.

use crate::pipeline::export_clip_observed;
use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use meshmimic_core::bundle::read_bundle;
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
    let bar = ProgressBar::new(approved.len() as u64 * 100);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{bar:30}] clip {prefix} {msg} ({elapsed}, eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let mut exported = Vec::new();
    for (i, c) in approved.iter().enumerate() {
        bar.set_prefix(format!("{}/{}", i + 1, approved.len()));
        let source = c.source_path(&a.project);
        let out = a.out.join(&c.name);
        let result = (|| {
            let clip = read_bundle(&source)?;
            let mut observer =
                bar.suspend(|| super::run::rerun_observer(a.rerun.as_deref(), &c.name))?;
            export_clip_observed(
                &source,
                &clip,
                &c.settings,
                &c.edits,
                &out,
                &mut |stage, f| {
                    bar.set_message(format!("{}: {stage}", c.name));
                    bar.set_position(i as u64 * 100 + (f * 100.0) as u64);
                },
                observer.as_mut(),
            )
        })();
        let report = match result {
            Ok(r) => r,
            Err(e) => {
                bar.finish_and_clear();
                return Err(e.context(format!(
                    "clip \"{}\" ({}) → {}",
                    c.name,
                    source.display(),
                    out.display()
                )));
            }
        };
        bar.set_position((i as u64 + 1) * 100);
        if !a.json {
            bar.println(super::run::summary_line(&report, &out));
        }
        exported.push(serde_json::json!({
            "name": c.name,
            "source": source.display().to_string(),
            "out": out.display().to_string(),
            "scale": report["scale"],
            "frames": report["frames"],
            "quality": report["quality"],
            "metrics": report.get("metrics"),
        }));
    }
    bar.finish_and_clear();
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "project": a.project.display().to_string(),
                "out": a.out.display().to_string(),
                "exported": exported,
                "skipped": skipped,
            }))?
        );
    } else {
        println!(
            "{} exported, {} skipped as not approved → {}",
            exported.len(),
            skipped.len(),
            a.out.display()
        );
    }
    Ok(())
}
