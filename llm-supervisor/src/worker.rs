//! The inference worker: the backend lives on its own thread, so the supervisor's loop keeps
//! draining summaries, following mission time and publishing heartbeats (state `Busy`) while
//! the model thinks. One window at a time: [`DecisionWorker::submit`] refuses a second job
//! while one is in flight, and the loop keeps only the newest waiting window.
//!
//! The backend is built *on* the worker thread by an init closure (a llama.cpp context borrows
//! its model, so the two are made and kept together there), and [`DecisionWorker::spawn`]
//! returns only once it is ready, or with the init error (e.g. the model cannot be loaded).
//!
//! ```
//! use llm_supervisor::backend::rules::RulesBackend;
//! use llm_supervisor::worker::DecisionWorker;
//! let worker = DecisionWorker::spawn(|serve| {
//!     serve.run(&mut RulesBackend);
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
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Self {
                jobs: Some(jobs_tx),
                done: done_rx,
                in_flight: None,
                handle: Some(handle),
            }),
            Ok(Err(e)) => {
                let _ = handle.join();
                Err(WorkerError::Init(e))
            }
            Err(_) => {
                let _ = handle.join();
                Err(WorkerError::Gone)
            }
        }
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
        // is not waited for: the process is stopping and the answer would be discarded.
        self.jobs = None;
        if !self.busy()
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
