//! `--rerun [URL]`: a run streamed live to a rerun viewer (feature `rerun`): the solvers'
//! losses as each iteration happens, then the results. A viewer that is not there, or
//! that goes away, never fails the run: it is a warning on stderr.

use crate::export::RunObserver;
use meshmimic_core::export::mcap::Recording;
use meshmimic_core::export::rrd::{LiveRecording, RrdError};
use meshmimic_core::recon::solver::{Snapshot, Stage};
use std::time::Duration;

/// How long `connect` waits for the viewer to take a first message.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(3);
/// How long sending the results may take before it is given up.
const RESULTS_TIMEOUT: Duration = Duration::from_secs(30);

/// Streams a run to a viewer, or does nothing after a warning.
pub struct RerunLive {
    live: Option<LiveRecording>,
    url: String,
    /// The rows streamed in all, once the results went out.
    pub sent_rows: Option<u64>,
}

impl RerunLive {
    /// Connects to the viewer at `url` (a `rerun+http://HOST:PORT/proxy` URL) for the
    /// recording `name`; when no viewer answers, warns on stderr and streams nothing. A URL
    /// that is not a rerun proxy URL is an error (before the run starts).
    pub fn connect(url: &str, name: &str) -> anyhow::Result<Self> {
        let live = match LiveRecording::connect(Some(url), name, CONNECT_TIMEOUT) {
            Ok(l) => {
                eprintln!("rerun: streaming {name} to {url}");
                Some(l)
            }
            Err(e @ RrdError::BadUrl { .. }) => return Err(anyhow::anyhow!("--rerun: {e}")),
            Err(e) => {
                eprintln!(
                    "warning: --rerun: {e}; the run goes on without live view (start a viewer with `rerun`, or check the URL)"
                );
                None
            }
        };
        Ok(RerunLive {
            live,
            url: url.to_string(),
            sent_rows: None,
        })
    }
}

impl RunObserver for RerunLive {
    fn iteration(&mut self, stage: Stage, snapshot: &Snapshot) {
        if let Some(l) = &mut self.live
            && let Err(e) = l.iteration(stage, snapshot)
        {
            eprintln!(
                "warning: --rerun: {e}; no more live data goes to {}",
                self.url
            );
            self.live = None;
        }
    }

    fn finished(&mut self, recording: &Recording) {
        if let Some(l) = self.live.take() {
            match l.results(recording, RESULTS_TIMEOUT) {
                Ok(s) => {
                    let rows = s.entities.values().sum();
                    self.sent_rows = Some(rows);
                    eprintln!(
                        "rerun: sent {rows} rows on {} entities to {}",
                        s.entities.len(),
                        self.url
                    );
                }
                Err(e) => eprintln!("warning: --rerun: sending the results to {}: {e}", self.url),
            }
        }
    }
}
