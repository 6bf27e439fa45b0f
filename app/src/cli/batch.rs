//! Batches: many clips through the pipeline at once (`run CLIP… --jobs N`, `export --jobs N`),
//! N clips in flight on worker threads whose stages share rayon's one global pool; one
//! progress bar over all clips; a summary line per clip as it ends; a failing clip is
//! reported and the batch goes on; with `--skip-existing` a finished export folder is left
//! as it is (a re-run after a crash, or one task per clip on a cluster, redoes only what is
//! missing).

use crate::export::{EXPORT_FILES, export_clip_observed};
use indicatif::{ProgressBar, ProgressStyle};
use meshmimic_core::bundle::read_bundle;
use meshmimic_core::run::{ReconEdits, Report, RobotSpec, RunSettings};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// One clip of a batch.
#[derive(Clone, Debug)]
pub struct Job {
    pub name: String,
    pub source: PathBuf,
    pub out: PathBuf,
    pub settings: RunSettings,
    pub edits: ReconEdits,
    pub robot: Arc<RobotSpec>,
}

/// How a clip of a batch ended.
#[derive(Clone, Debug)]
pub enum Outcome {
    /// Exported; its report.
    Done(Box<Report>),
    /// A finished export folder was there (`--skip-existing`).
    Skipped,
    /// Why it failed (the whole error chain, one line).
    Failed(String),
}

/// Batch options.
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// Clips in flight at once (at least 1).
    pub jobs: usize,
    pub skip_existing: bool,
    /// `--rerun URL`: one live recording per clip.
    pub rerun: Option<String>,
    /// No summary lines on stdout (`--json` prints one document instead).
    pub quiet: bool,
}

/// `--jobs`: 0 means one per core.
pub fn jobs_or_cores(jobs: usize) -> usize {
    if jobs == 0 {
        std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
    } else {
        jobs
    }
}

/// Whether `dir` is a finished export folder: every file of the contract there and a
/// readable `report.json` (an interrupted export leaves `DIR.incomplete`, never `DIR`).
pub fn is_finished_export(dir: &Path) -> bool {
    EXPORT_FILES.iter().all(|f| dir.join(f).is_file())
        && Report::read(&dir.join("report.json")).is_ok()
}

fn one(job: &Job, o: &Options, progress: &mut dyn FnMut(&str, f64)) -> anyhow::Result<Report> {
    let clip = Arc::new(read_bundle(&job.source)?);
    let mut observer = super::run::rerun_observer(o.rerun.as_deref(), &job.name)?;
    export_clip_observed(
        &job.source,
        clip,
        &job.settings,
        &job.edits,
        job.robot.clone(),
        &job.out,
        progress,
        observer.as_mut(),
    )
}

/// Runs the jobs, `o.jobs` at a time; the outcomes in the jobs' order.
pub fn run_jobs(jobs: &[Job], o: &Options) -> Vec<Outcome> {
    let n = jobs.len();
    let bar = ProgressBar::new(n as u64 * 100);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{bar:30}] {pos:>3}/{len} {msg} ({elapsed}, eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let done_so_far = Mutex::new((vec![0.0f64; n], 0usize));
    let running: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let outcomes: Mutex<Vec<Option<Outcome>>> = Mutex::new(vec![None; n]);
    let next = AtomicUsize::new(0);
    let workers = o.jobs.max(1).min(n.max(1));
    let show = |bar: &ProgressBar, fractions: &[f64], finished: usize, running: &[String]| {
        let sum: f64 = fractions.iter().sum();
        bar.set_position((sum * 100.0) as u64);
        bar.set_message(format!(
            "{finished}/{n} clips done; running: {}",
            running.join(", ")
        ));
    };
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(i) else { break };
                    let outcome = if o.skip_existing && is_finished_export(&job.out) {
                        Outcome::Skipped
                    } else {
                        if let Ok(mut r) = running.lock() {
                            r.push(job.name.clone());
                        }
                        let mut progress = |_stage: &str, f: f64| {
                            if let (Ok(mut d), Ok(r)) = (done_so_far.lock(), running.lock()) {
                                d.0[i] = f.clamp(0.0, 1.0);
                                show(&bar, &d.0, d.1, &r);
                            }
                        };
                        let r = one(job, o, &mut progress);
                        if let Ok(mut r) = running.lock() {
                            r.retain(|x| x != &job.name);
                        }
                        match r {
                            Ok(report) => Outcome::Done(Box::new(report)),
                            Err(e) => Outcome::Failed(format!("{e:#}")),
                        }
                    };
                    let line = match &outcome {
                        Outcome::Done(report) => super::run::summary_line(report, &job.out),
                        Outcome::Skipped => format!(
                            "{}: skipped, a finished export is there → {}",
                            job.name,
                            job.out.display()
                        ),
                        Outcome::Failed(e) => {
                            format!("{}: FAILED ({}): {e}", job.name, job.source.display())
                        }
                    };
                    if !o.quiet {
                        bar.println(line);
                    }
                    if let (Ok(mut d), Ok(r)) = (done_so_far.lock(), running.lock()) {
                        d.0[i] = 1.0;
                        d.1 += 1;
                        show(&bar, &d.0, d.1, &r);
                    }
                    if let Ok(mut out) = outcomes.lock() {
                        out[i] = Some(outcome);
                    }
                }
            });
        }
    });
    bar.finish_and_clear();
    outcomes
        .into_inner()
        .unwrap_or_default()
        .into_iter()
        .map(|o| o.unwrap_or_else(|| Outcome::Failed("not run".into())))
        .collect()
}

/// The batch's JSON summary entries and counts (done, skipped, failed).
pub fn summarize(jobs: &[Job], outcomes: &[Outcome]) -> (Vec<serde_json::Value>, [usize; 3]) {
    let mut counts = [0usize; 3];
    let entries = jobs
        .iter()
        .zip(outcomes)
        .map(|(j, o)| {
            let mut e = serde_json::json!({
                "name": j.name,
                "source": j.source.display().to_string(),
                "out": j.out.display().to_string(),
            });
            match o {
                Outcome::Done(report) => {
                    counts[0] += 1;
                    e["status"] = "exported".into();
                    e["scale"] = report.scale.into();
                    e["frames"] = report.frames.into();
                    e["quality"] = serde_json::to_value(&report.quality).unwrap_or_default();
                    e["metrics"] = serde_json::to_value(report.metrics).unwrap_or_default();
                    e["timings_ms"] = serde_json::to_value(&report.timings_ms).unwrap_or_default();
                }
                Outcome::Skipped => {
                    counts[1] += 1;
                    e["status"] = "skipped".into();
                }
                Outcome::Failed(why) => {
                    counts[2] += 1;
                    e["status"] = "failed".into();
                    e["error"] = why.clone().into();
                }
            }
            e
        })
        .collect();
    (entries, counts)
}

/// The error a batch with failures ends with (after its summary): which clips and why.
pub fn failures(jobs: &[Job], outcomes: &[Outcome]) -> anyhow::Result<()> {
    let failed: Vec<String> = jobs
        .iter()
        .zip(outcomes)
        .filter_map(|(j, o)| match o {
            Outcome::Failed(e) => Some(format!("{}: {e}", j.name)),
            _ => None,
        })
        .collect();
    if failed.is_empty() {
        Ok(())
    } else {
        anyhow::bail!(
            "{} of {} clips failed: {}",
            failed.len(),
            jobs.len(),
            failed.join("; ")
        )
    }
}
