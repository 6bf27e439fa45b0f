//! The solver worker: one thread that owns the [`Run`] of the open clip (the same object
//! `meshmimic run` steps to the end), steps it, and streams its updates to the UI over a
//! bounded channel. Opening a clip or changing an edit or a weight is a message; the run
//! restarts only the stages the change affects. The UI never waits on it: a message that
//! finds the channel full is kept and sent with the next poll (only the newest settings
//! and edits matter), and the worker waits while the UI has not taken its updates.
//!
//! In the browser (wasm32, no threads) the same API steps the pipeline on the UI thread
//! instead: each [`Worker::poll`] runs steps for at most [`WEB_STEP_BUDGET_MS`] and asks
//! for another frame while work is left.

use super::live::{Quality, quality_of};
use meshmimic_core::bundle::Clip;
use meshmimic_core::run::{ReconEdits, RobotSpec, Run, RunSettings, Update};
use std::sync::Arc;

/// What the worker streams: the run's updates, and a finished run's quality strips (sent
/// just before its [`Update::Done`], computed off the UI thread).
pub enum Streamed {
    Run(Update),
    Quality(Arc<Quality>),
}

/// A step's updates as streamed: a `Done` preceded by its result's quality.
fn streamed(updates: Vec<Update>) -> impl Iterator<Item = Streamed> {
    updates.into_iter().flat_map(|u| {
        let q = match &u {
            Update::Done { result, .. } => Some(Streamed::Quality(Arc::new(quality_of(result)))),
            _ => None,
        };
        q.into_iter().chain(std::iter::once(Streamed::Run(u)))
    })
}
#[cfg(not(target_arch = "wasm32"))]
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};

/// Messages to the worker in flight at most (the UI keeps a newer one back).
#[cfg(not(target_arch = "wasm32"))]
const MESSAGES: usize = 16;
/// Updates in flight at most (the worker waits for the UI beyond that).
#[cfg(not(target_arch = "wasm32"))]
const UPDATES: usize = 4096;

#[cfg(target_arch = "wasm32")]
pub use web::{WEB_STEP_BUDGET_MS, Worker};

#[cfg(not(target_arch = "wasm32"))]
enum Msg {
    Open {
        generation: u64,
        clip: Arc<Clip>,
        settings: RunSettings,
        edits: ReconEdits,
        robot: Arc<RobotSpec>,
    },
    Update {
        generation: u64,
        settings: RunSettings,
        edits: ReconEdits,
    },
    Cancel,
}

/// The UI's handle on the worker.
#[cfg(not(target_arch = "wasm32"))]
pub struct Worker {
    tx: SyncSender<Msg>,
    rx: Receiver<(u64, Streamed)>,
    /// A message the full channel did not take yet (the newest one wins).
    held: std::cell::RefCell<Option<Msg>>,
    generation: u64,
    _thread: std::thread::JoinHandle<()>,
}

#[cfg(not(target_arch = "wasm32"))]
impl Worker {
    /// Starts the thread; `wake` is called after each batch of updates (the UI's repaint).
    pub fn spawn(wake: impl Fn() + Send + 'static) -> Self {
        let (tx, worker_rx) = sync_channel::<Msg>(MESSAGES);
        let (worker_tx, rx) = sync_channel(UPDATES);
        let thread = std::thread::Builder::new()
            .name("meshmimic-solver".into())
            .spawn(move || worker_loop(worker_rx, worker_tx, wake))
            .unwrap_or_else(|e| panic!("cannot start the solver thread: {e}"));
        Self {
            tx,
            rx,
            held: std::cell::RefCell::new(None),
            generation: 0,
            _thread: thread,
        }
    }

    /// Sends `m`, or holds it (replacing an older held one) when the channel is full.
    fn send(&self, m: Msg) {
        let m = match self.held.borrow_mut().take() {
            // An open makes every earlier message moot; an update after a held open
            // must follow it.
            Some(older) if !matches!(m, Msg::Open { .. }) && matches!(older, Msg::Open { .. }) => {
                match self.tx.try_send(older) {
                    Ok(()) => m,
                    Err(TrySendError::Full(older)) => {
                        // Still full: the open stays held, the update is folded into it.
                        *self.held.borrow_mut() = Some(fold(older, m));
                        return;
                    }
                    Err(TrySendError::Disconnected(_)) => return,
                }
            }
            _ => m,
        };
        if let Err(TrySendError::Full(m)) = self.tx.try_send(m) {
            *self.held.borrow_mut() = Some(m);
        }
    }

    /// The generation of the newest request: updates of older ones are stale.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Solves a clip from scratch.
    pub fn open(
        &mut self,
        clip: Arc<Clip>,
        settings: RunSettings,
        edits: ReconEdits,
        robot: Arc<RobotSpec>,
    ) -> u64 {
        self.generation += 1;
        self.send(Msg::Open {
            generation: self.generation,
            clip,
            settings,
            edits,
            robot,
        });
        self.generation
    }

    /// New settings or edits for the open clip (a warm restart downstream of the change).
    pub fn update(&mut self, settings: RunSettings, edits: ReconEdits) -> u64 {
        self.generation += 1;
        self.send(Msg::Update {
            generation: self.generation,
            settings,
            edits,
        });
        self.generation
    }

    /// Stops stepping (the last snapshot stays).
    pub fn cancel(&mut self) {
        self.send(Msg::Cancel);
    }

    /// Updates received so far (never blocks); sends a held message first.
    pub fn poll(&self) -> Vec<(u64, Streamed)> {
        if let Some(m) = self.held.borrow_mut().take()
            && let Err(TrySendError::Full(m)) = self.tx.try_send(m)
        {
            *self.held.borrow_mut() = Some(m);
        }
        self.rx.try_iter().collect()
    }

    /// Waits for the next update up to `timeout` (tests and the headless screenshot tool).
    pub fn wait(&self, timeout: std::time::Duration) -> Option<(u64, Streamed)> {
        self.rx.recv_timeout(timeout).ok()
    }
}

/// A held open with a later update folded in: the open with the update's settings, edits
/// and generation.
#[cfg(not(target_arch = "wasm32"))]
fn fold(open: Msg, later: Msg) -> Msg {
    match (open, later) {
        (
            Msg::Open { clip, robot, .. },
            Msg::Update {
                generation,
                settings,
                edits,
            },
        ) => Msg::Open {
            generation,
            clip,
            settings,
            edits,
            robot,
        },
        (open, _) => open,
    }
}

/// One step of `p`, a panic turned into [`Update::Failed`] (native; on wasm a panic aborts).
fn guarded_step(p: &mut Run) -> Vec<Update> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| p.step())).unwrap_or_else(|e| {
        let why = e
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| e.downcast_ref::<&str>().map(|s| (*s).to_owned()))
            .unwrap_or_else(|| "unknown panic".into());
        vec![Update::Failed(format!("the solver stopped: {why}"))]
    })
}

#[cfg(not(target_arch = "wasm32"))]
fn worker_loop(rx: Receiver<Msg>, tx: SyncSender<(u64, Streamed)>, wake: impl Fn()) {
    let mut pipeline: Option<Run> = None;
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
                    robot,
                } => {
                    pipeline = Some(Run::new(clip, settings, edits, robot).with_previews());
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
        let updates = guarded_step(p);
        let failed = updates.iter().any(|u| matches!(u, Update::Failed(_)));
        let n = updates.len();
        for u in streamed(updates) {
            if tx.send((generation, u)).is_err() {
                return;
            }
        }
        if n > 0 {
            wake();
        }
        if failed || p.is_done() || p.has_failed() {
            running = false;
        }
    }
}

#[cfg(target_arch = "wasm32")]
mod web {
    use super::*;
    use meshmimic_core::run::StageId;
    use std::collections::VecDeque;
    use web_time::{Duration, Instant};

    /// The solvers' least share of each browser frame, ms (one step may overrun it: a
    /// solver iteration, the primitive fit or a TSDF is one step).
    pub const WEB_STEP_BUDGET_MS: f64 = 6.0;
    /// The solvers' largest share of a frame, ms: when painting a frame takes longer than
    /// [`WEB_STEP_BUDGET_MS`] (software rendering), the solvers get as long as the rest
    /// of the frame took, up to this, so that they keep about half the page's time; and
    /// no more, so that a frame (solvers and painting) stays under the 50 ms a browser
    /// counts as a long task.
    pub const WEB_STEP_BUDGET_MAX_MS: f64 = 25.0;

    /// The pipeline stepped on the UI thread within a per-frame budget.
    pub struct Worker {
        pipeline: Option<Run>,
        generation: u64,
        /// The generation the pipeline's updates belong to.
        running_generation: u64,
        running: bool,
        pending: VecDeque<(u64, Streamed)>,
        wake: Box<dyn Fn()>,
        /// The longest single step of this run, ms, and its stage: logged to the console
        /// when the run ends (what the page stalls for at most, besides painting).
        longest: (f64, StageId),
        /// When the last poll that left work to do returned.
        last_poll: Option<Instant>,
    }

    impl Worker {
        pub fn spawn(wake: impl Fn() + Send + 'static) -> Self {
            Self {
                pipeline: None,
                generation: 0,
                running_generation: 0,
                running: false,
                pending: VecDeque::new(),
                wake: Box::new(wake),
                longest: (0.0, StageId::Scene),
                last_poll: None,
            }
        }

        pub fn generation(&self) -> u64 {
            self.generation
        }

        pub fn open(
            &mut self,
            clip: Arc<Clip>,
            settings: RunSettings,
            edits: ReconEdits,
            robot: Arc<RobotSpec>,
        ) -> u64 {
            self.generation += 1;
            self.pipeline = Some(Run::new(clip, settings, edits, robot).with_previews());
            self.longest = (0.0, StageId::Scene);
            self.running_generation = self.generation;
            self.running = true;
            (self.wake)();
            self.generation
        }

        pub fn update(&mut self, settings: RunSettings, edits: ReconEdits) -> u64 {
            self.generation += 1;
            if let Some(p) = &mut self.pipeline {
                p.update(settings, edits);
                self.longest = (0.0, StageId::Scene);
                self.running_generation = self.generation;
                self.running = true;
                (self.wake)();
            }
            self.generation
        }

        pub fn cancel(&mut self) {
            self.running = false;
        }

        /// Steps the pipeline for [`WEB_STEP_BUDGET_MS`], or as long as the page's own
        /// work took since the last poll (up to [`WEB_STEP_BUDGET_MAX_MS`]), and returns
        /// its updates.
        pub fn poll(&mut self) -> Vec<(u64, Streamed)> {
            let outside_ms = self
                .last_poll
                .map_or(0.0, |t| t.elapsed().as_secs_f64() * 1e3);
            let budget_ms = outside_ms.clamp(WEB_STEP_BUDGET_MS, WEB_STEP_BUDGET_MAX_MS);
            self.run_for(Duration::from_secs_f64(budget_ms / 1e3));
            self.last_poll = self.running.then(Instant::now);
            self.pending.drain(..).collect()
        }

        /// One step's first update (tests: nothing waits in the browser).
        pub fn wait(&mut self, _timeout: Duration) -> Option<(u64, Streamed)> {
            if self.pending.is_empty() {
                self.run_for(Duration::ZERO);
            }
            self.pending.pop_front()
        }

        fn run_for(&mut self, budget: Duration) {
            let start = Instant::now();
            while self.running {
                let Some(p) = &mut self.pipeline else {
                    self.running = false;
                    break;
                };
                let stage = p.stage();
                let t0 = Instant::now();
                let updates = guarded_step(p);
                let ms = t0.elapsed().as_secs_f64() * 1e3;
                if ms > self.longest.0 {
                    self.longest = (ms, stage);
                }
                let failed = updates.iter().any(|u| matches!(u, Update::Failed(_)));
                let g = self.running_generation;
                self.pending.extend(streamed(updates).map(|u| (g, u)));
                if failed || p.is_done() || p.has_failed() {
                    self.running = false;
                    web_sys::console::log_1(
                        &format!(
                            "meshmimic: the longest solver step took {:.0} ms ({})",
                            self.longest.0,
                            self.longest.1.label()
                        )
                        .into(),
                    );
                }
                if start.elapsed() >= budget {
                    break;
                }
            }
            if self.running {
                (self.wake)();
            }
        }
    }
}
