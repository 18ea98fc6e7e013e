//! The inference worker: the backend lives on its own thread, so the supervisor's loop keeps
//! draining summaries, following mission time and publishing heartbeats (state `Busy`) while
//! the model thinks. One window at a time: [`DecisionWorker::submit`] refuses a second job
//! while one is in flight, and the loop keeps only the newest waiting window.
//!
//! The backend is built *on* the worker thread by an init closure (a llama.cpp context borrows
//! its model, so the two are made and kept together there). [`DecisionWorker::start`] returns at
//! once and [`DecisionWorker::wait_ready`] reports when the init is done or how it failed (e.g.
//! the model cannot be loaded), so the caller can beat `Starting` heartbeats meanwhile;
//! [`DecisionWorker::spawn`] is the blocking form.
//!
//! ```
//! use llm_supervisor::backend::rules::RulesBackend;
//! use llm_supervisor::worker::DecisionWorker;
//! let worker = DecisionWorker::spawn(|serve| {
//!     serve.run(&mut RulesBackend::default());
//!     Ok(())
//! })
//! .unwrap();
//! assert!(!worker.busy());
//! ```

use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::backend::{Backend, BackendError, Recommendation};
use crate::window::WindowStats;

/// The worker could not start or has stopped.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// The init closure failed (the backend could not be built).
    #[error(transparent)]
    Init(#[from] BackendError),
    /// The worker thread ended without becoming ready, or died.
    #[error("the inference worker thread has stopped")]
    Gone,
    /// A job is already in flight.
    #[error("the inference worker is busy")]
    Busy,
    /// The thread could not be created.
    #[error("cannot start the inference worker thread: {0}")]
    Spawn(std::io::Error),
}

/// One finished job.
#[derive(Debug)]
pub struct Finished {
    /// The window it answers.
    pub window: WindowStats,
    /// The backend's answer.
    pub result: Result<Recommendation, BackendError>,
    /// Wall time from submission to the answer.
    pub elapsed: Duration,
}

/// The worker's side of the channels, handed to the init closure.
pub struct Serve {
    jobs: Receiver<(WindowStats, Instant)>,
    done: Sender<Finished>,
    ready: Sender<Result<(), BackendError>>,
}

impl Serve {
    /// Reports ready, then answers jobs with `backend` until the supervisor drops its side.
    pub fn run(self, backend: &mut dyn Backend) {
        if self.ready.send(Ok(())).is_err() {
            return;
        }
        while let Ok((window, submitted)) = self.jobs.recv() {
            let result = backend.recommend(&window);
            let f = Finished {
                window,
                result,
                elapsed: submitted.elapsed(),
            };
            if self.done.send(f).is_err() {
                return;
            }
        }
    }
}

/// The supervisor's handle on the worker thread.
#[derive(Debug)]
pub struct DecisionWorker {
    jobs: Option<Sender<(WindowStats, Instant)>>,
    done: Receiver<Finished>,
    /// The init's outcome, until it has been received (`None`: ready).
    starting: Option<Receiver<Result<(), BackendError>>>,
    in_flight: Option<u64>,
    handle: Option<JoinHandle<()>>,
}

impl DecisionWorker {
    /// Starts the worker thread, runs `init` there, and waits until it calls [`Serve::run`]
    /// (ready) or returns an error.
    pub fn spawn<F>(init: F) -> Result<Self, WorkerError>
    where
        F: FnOnce(Serve) -> Result<(), BackendError> + Send + 'static,
    {
        let mut w = Self::start(init)?;
        while !w.wait_ready(Duration::from_secs(3600))? {}
        Ok(w)
    }

    /// Starts the worker thread and runs `init` there; returns at once. Jobs submitted before
    /// the init is done wait for it; [`DecisionWorker::wait_ready`] tells when it is.
    pub fn start<F>(init: F) -> Result<Self, WorkerError>
    where
        F: FnOnce(Serve) -> Result<(), BackendError> + Send + 'static,
    {
        let (jobs_tx, jobs_rx) = mpsc::channel();
        let (done_tx, done_rx) = mpsc::channel();
        let (ready_tx, ready_rx) = mpsc::channel();
        let serve = Serve {
            jobs: jobs_rx,
            done: done_tx,
            ready: ready_tx.clone(),
        };
        let handle = std::thread::Builder::new()
            .name("inference".into())
            .spawn(move || {
                if let Err(e) = init(serve) {
                    let _ = ready_tx.send(Err(e));
                }
            })
            .map_err(WorkerError::Spawn)?;
        Ok(Self {
            jobs: Some(jobs_tx),
            done: done_rx,
            starting: Some(ready_rx),
            in_flight: None,
            handle: Some(handle),
        })
    }

    /// Waits up to `timeout` for the init: `true` once the backend is ready (at once when it
    /// already was), `false` while it is still being built, the init's error if it failed.
    pub fn wait_ready(&mut self, timeout: Duration) -> Result<bool, WorkerError> {
        let Some(rx) = self.starting.as_ref() else {
            return Ok(true);
        };
        let outcome = match rx.recv_timeout(timeout) {
            Ok(Ok(())) => Ok(true),
            Ok(Err(e)) => Err(WorkerError::Init(e)),
            Err(RecvTimeoutError::Timeout) => return Ok(false),
            Err(RecvTimeoutError::Disconnected) => Err(WorkerError::Gone),
        };
        self.starting = None;
        if outcome.is_err() {
            self.jobs = None;
            if let Some(h) = self.handle.take() {
                let _ = h.join();
            }
        }
        outcome
    }

    /// Whether the backend is ready (the init's success has been seen by
    /// [`DecisionWorker::wait_ready`]).
    pub fn is_ready(&self) -> bool {
        self.starting.is_none() && self.handle.is_some()
    }

    /// Whether a job is in flight.
    pub fn busy(&self) -> bool {
        self.in_flight.is_some()
    }

    /// The window being answered, if any.
    pub fn in_flight(&self) -> Option<u64> {
        self.in_flight
    }

    /// Hands a window to the worker (refused while busy).
    pub fn submit(&mut self, window: WindowStats) -> Result<(), WorkerError> {
        if self.busy() {
            return Err(WorkerError::Busy);
        }
        let id = window.window_id;
        self.jobs
            .as_ref()
            .ok_or(WorkerError::Gone)?
            .send((window, Instant::now()))
            .map_err(|_| WorkerError::Gone)?;
        self.in_flight = Some(id);
        Ok(())
    }

    /// The finished job, if there is one now (never blocks).
    pub fn poll(&mut self) -> Result<Option<Finished>, WorkerError> {
        match self.done.try_recv() {
            Ok(f) => {
                self.in_flight = None;
                Ok(Some(f))
            }
            Err(TryRecvError::Empty) => Ok(None),
            Err(TryRecvError::Disconnected) => Err(WorkerError::Gone),
        }
    }

    /// Waits up to `timeout` for the job in flight (for `eval` and tests).
    pub fn wait(&mut self, timeout: Duration) -> Result<Option<Finished>, WorkerError> {
        match self.done.recv_timeout(timeout) {
            Ok(f) => {
                self.in_flight = None;
                Ok(Some(f))
            }
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(WorkerError::Gone),
        }
    }
}

impl Drop for DecisionWorker {
    fn drop(&mut self) {
        // Closing the job channel ends the worker's loop after its current job. A job in flight
        // is not waited for, nor an init still running (a model half loaded): the process is
        // stopping and the answer would be discarded.
        self.jobs = None;
        if !self.busy()
            && self.starting.is_none()
            && let Some(h) = self.handle.take()
        {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::mock::MockBackend;

    fn window(id: u64) -> WindowStats {
        WindowStats {
            window_id: id,
            end_s: (id + 1) as f64,
            episodes: 1,
            avg_duration_steps: 5.0,
            avg_gradient: 0.1,
            avg_danger_pct: 1.0,
            current_alpha: 0.3,
            current_levers: crate::window::CurrentLevers::DEFAULTS,
            limit_c: 60.0,
        }
    }

    #[test]
    fn answers_one_job_at_a_time_without_blocking_the_caller() {
        let mut w = DecisionWorker::spawn(|serve| {
            let mut m = MockBackend::parse("moderate:0.3")
                .unwrap()
                .with_delay(Duration::from_millis(200));
            serve.run(&mut m);
            Ok(())
        })
        .unwrap();
        w.submit(window(7)).unwrap();
        assert!(w.busy());
        assert!(matches!(w.submit(window(8)), Err(WorkerError::Busy)));
        assert!(w.poll().unwrap().is_none(), "the mock takes 200 ms");
        let f = w.wait(Duration::from_secs(30)).unwrap().unwrap();
        assert_eq!(f.window.window_id, 7);
        assert!(f.elapsed >= Duration::from_millis(200));
        assert!(!w.busy());
    }

    #[test]
    fn start_returns_before_the_init_is_done_and_wait_ready_tells_when() {
        let (go_tx, go_rx) = mpsc::channel::<()>();
        let mut w = DecisionWorker::start(move |serve| {
            // The init blocks until the test lets it finish (a model being loaded).
            let _ = go_rx.recv();
            serve.run(&mut MockBackend::parse("keep").unwrap());
            Ok(())
        })
        .unwrap();
        assert!(!w.is_ready());
        assert!(!w.wait_ready(Duration::from_millis(20)).unwrap());
        // A job submitted now waits for the init.
        w.submit(window(1)).unwrap();
        go_tx.send(()).unwrap();
        while !w.wait_ready(Duration::from_millis(20)).unwrap() {}
        assert!(w.is_ready() && w.wait_ready(Duration::ZERO).unwrap());
        let f = w.wait(Duration::from_secs(30)).unwrap().unwrap();
        assert_eq!(f.window.window_id, 1);
    }

    #[test]
    fn an_init_failure_is_returned_by_wait_ready() {
        let mut w = DecisionWorker::start(|_serve| {
            std::thread::sleep(Duration::from_millis(50));
            Err(BackendError::ModelUnavailable("no such file".into()))
        })
        .unwrap();
        let err = loop {
            match w.wait_ready(Duration::from_millis(10)) {
                Ok(false) => {}
                Ok(true) => panic!("the init failed"),
                Err(e) => break e,
            }
        };
        assert!(
            matches!(err, WorkerError::Init(BackendError::ModelUnavailable(_))),
            "{err}"
        );
        assert!(!w.is_ready());
    }

    #[test]
    fn an_init_failure_is_returned_by_spawn() {
        let err = DecisionWorker::spawn(|_serve| {
            Err(BackendError::ModelUnavailable("no such file".into()))
        })
        .unwrap_err();
        assert!(
            matches!(err, WorkerError::Init(BackendError::ModelUnavailable(_))),
            "{err}"
        );
    }
}
