//! The solver worker: one thread that owns the [`LivePipeline`] of the open clip, steps it,
//! and streams its updates to the UI over a channel. Opening a clip or changing an edit or a
//! weight is a message; the worker restarts only the stages downstream of the change. The
//! UI never waits on it.

use super::pipeline::{LivePipeline, Update};
use meshmimic_core::bundle::Clip;
use meshmimic_core::recon::pipeline::{ReconEdits, RunSettings};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, TryRecvError, channel};

enum Msg {
    Open {
        generation: u64,
        clip: Arc<Clip>,
        settings: RunSettings,
        edits: ReconEdits,
    },
    Update {
        generation: u64,
        settings: RunSettings,
        edits: ReconEdits,
    },
    Cancel,
}

/// The UI's handle on the worker.
pub struct Worker {
    tx: Sender<Msg>,
    rx: Receiver<(u64, Update)>,
    generation: u64,
    _thread: std::thread::JoinHandle<()>,
}

impl Worker {
    /// Starts the thread; `wake` is called after each batch of updates (the UI's repaint).
    pub fn spawn(wake: impl Fn() + Send + 'static) -> Self {
        let (tx, worker_rx) = channel::<Msg>();
        let (worker_tx, rx) = channel();
        let thread = std::thread::Builder::new()
            .name("meshmimic-solver".into())
            .spawn(move || worker_loop(worker_rx, worker_tx, wake))
            .unwrap_or_else(|e| panic!("cannot start the solver thread: {e}"));
        Self {
            tx,
            rx,
            generation: 0,
            _thread: thread,
        }
    }

    /// The generation of the newest request: updates of older ones are stale.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Solves a clip from scratch.
    pub fn open(&mut self, clip: Arc<Clip>, settings: RunSettings, edits: ReconEdits) -> u64 {
        self.generation += 1;
        let _ = self.tx.send(Msg::Open {
            generation: self.generation,
            clip,
            settings,
            edits,
        });
        self.generation
    }

    /// New settings or edits for the open clip (a warm restart downstream of the change).
    pub fn update(&mut self, settings: RunSettings, edits: ReconEdits) -> u64 {
        self.generation += 1;
        let _ = self.tx.send(Msg::Update {
            generation: self.generation,
            settings,
            edits,
        });
        self.generation
    }

    /// Stops stepping (the last snapshot stays).
    pub fn cancel(&mut self) {
        let _ = self.tx.send(Msg::Cancel);
    }

    /// Updates received so far (never blocks).
    pub fn poll(&self) -> Vec<(u64, Update)> {
        self.rx.try_iter().collect()
    }

    /// Waits for the next update up to `timeout` (tests and the headless screenshot tool).
    pub fn wait(&self, timeout: std::time::Duration) -> Option<(u64, Update)> {
        self.rx.recv_timeout(timeout).ok()
    }
}

fn worker_loop(rx: Receiver<Msg>, tx: Sender<(u64, Update)>, wake: impl Fn()) {
    let mut pipeline: Option<LivePipeline> = None;
    let mut generation = 0;
    let mut running = false;
    loop {
        // Take every pending message; block only when there is nothing to do.
        let mut msgs = Vec::new();
        if running {
            loop {
                match rx.try_recv() {
                    Ok(m) => msgs.push(m),
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => return,
                }
            }
        } else {
            match rx.recv() {
                Ok(m) => msgs.push(m),
                Err(_) => return,
            }
        }
        for m in msgs {
            match m {
                Msg::Open {
                    generation: g,
                    clip,
                    settings,
                    edits,
                } => {
                    pipeline = Some(LivePipeline::new(clip, settings, edits));
                    generation = g;
                    running = true;
                }
                Msg::Update {
                    generation: g,
                    settings,
                    edits,
                } => {
                    if let Some(p) = &mut pipeline {
                        p.update(settings, edits);
                        generation = g;
                        running = true;
                    }
                }
                Msg::Cancel => running = false,
            }
        }
        if !running {
            continue;
        }
        let Some(p) = &mut pipeline else {
            running = false;
            continue;
        };
        let updates = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| p.step()))
            .unwrap_or_else(|e| {
                let why = e
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| e.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                    .unwrap_or_else(|| "unknown panic".into());
                vec![Update::Failed(format!("the solver stopped: {why}"))]
            });
        let failed = updates.iter().any(|u| matches!(u, Update::Failed(_)));
        for u in updates {
            if tx.send((generation, u)).is_err() {
                return;
            }
        }
        wake();
        if failed || p.is_done() {
            running = false;
        }
    }
}
