//! The vector environment's worker threads: each owns a share of the vehicles for the
//! environment's life and steps it when the calling thread asks.
//!
//! Why not a thread pool (rayon) or a thread started per step: measured at N = 1,024 with 2
//! threads, where two single-threaded processes reach 3.1M vehicle-steps/s together, a rayon
//! pool's `install` (the caller asleep while the pool works) reached 1.84M, `in_place_scope` (the
//! caller stepping one share) 1.6–1.8M, a scoped thread per step 1.02M, two threads handing over
//! by blocking channels about one thread's rate (the woken thread is placed on its waker's core).
//! Here a worker owns its vehicles for the environment's life (they stay in its core's cache), is
//! pinned to a core of its own, and both sides spin for a short while for the other's message
//! before sleeping, so that in a training loop neither virtual core idles.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, TryRecvError, channel};
use std::time::{Duration, Instant};

use crate::env::{Common, OBS, Vehicle, step_share};

/// A share's actions in and results out, handed back and forth so that no step allocates (a
/// buffer of a large share is a fresh mapping a step otherwise, and its unmapping interrupts the
/// other core).
pub struct Buffers {
    /// Actions, 4 a vehicle.
    pub a: Vec<f64>,
    /// Observations, [`OBS`] a vehicle.
    pub o: Vec<f32>,
    /// Rewards.
    pub r: Vec<f64>,
    /// Terminated.
    pub te: Vec<bool>,
    /// Truncated.
    pub tr: Vec<bool>,
}

impl Buffers {
    fn new(n: usize) -> Self {
        Self {
            a: vec![0.0; n * 4],
            o: vec![0.0; n * OBS],
            r: vec![0.0; n],
            te: vec![false; n],
            tr: vec![false; n],
        }
    }
}

/// What the calling thread asks of a worker.
pub enum Job {
    /// Step every vehicle of the share with the actions in the buffers.
    Step(Buffers),
    /// Start vehicle `i` of the share anew (episode 0 of `seed`, or its next episode).
    Reset { i: usize, seed: Option<u64> },
}

/// A worker's answer.
pub enum Reply {
    /// The buffers with the share's observations, rewards, terminated and truncated.
    Step(Buffers),
    /// The vehicle's first observation, or why it could not start.
    Reset(Result<[f32; OBS], String>),
}

/// One worker thread and its share: vehicles `start..start + len`.
pub struct Worker {
    jobs: Option<Sender<Job>>,
    replies: Receiver<Reply>,
    /// Index of the share's first vehicle.
    pub start: usize,
    /// Vehicles in the share.
    pub len: usize,
    /// The buffers while the worker does not hold them.
    pub spare: Option<Buffers>,
    handle: Option<std::thread::JoinHandle<()>>,
}

/// The next job, spinning for up to [`SPIN`] before sleeping (a training loop's next step comes
/// within it; a pause in Python lets the worker sleep).
fn receive<T>(rx: &Receiver<T>) -> Option<T> {
    answer(rx)
}

/// How long a thread spins for the other's message before it sleeps: longer than its caller
/// spends in Python between two steps, and than a share of a step takes. A sleeping thread's
/// virtual core idles, and the hypervisor takes up to a millisecond to bring it back (measured:
/// two threads handing over by blocking channels stepped at one thread's rate, or slower).
const SPIN: Duration = Duration::from_millis(20);

/// A worker's answer, spinning for up to [`SPIN`] before sleeping.
fn answer<T>(rx: &Receiver<T>) -> Option<T> {
    let since = Instant::now();
    loop {
        match rx.try_recv() {
            Ok(v) => return Some(v),
            Err(TryRecvError::Disconnected) => return None,
            Err(TryRecvError::Empty) if since.elapsed() > SPIN => return rx.recv().ok(),
            Err(TryRecvError::Empty) => std::hint::spin_loop(),
        }
    }
}

impl Worker {
    /// A thread owning `vehicles` (indices from `start`), kept on `core` when the system lets it.
    pub fn spawn(
        common: Arc<Common>,
        mut vehicles: Vec<Vehicle>,
        start: usize,
        core: Option<core_affinity::CoreId>,
    ) -> std::io::Result<Self> {
        let (jobs, inbox) = channel::<Job>();
        let (outbox, replies) = channel::<Reply>();
        let len = vehicles.len();
        let handle = std::thread::Builder::new()
            .name(format!("pida-env-{start}"))
            .spawn(move || {
                // Pinned, a woken worker cannot be placed on its caller's core; where the system
                // refuses, it runs unpinned (the same results, only slower).
                if let Some(c) = core {
                    core_affinity::set_for_current(c);
                }
                while let Some(job) = receive(&inbox) {
                    let reply = match job {
                        Job::Step(mut b) => {
                            step_share(
                                &common,
                                &mut vehicles,
                                &b.a,
                                &mut b.o,
                                &mut b.r,
                                &mut b.te,
                                &mut b.tr,
                            );
                            Reply::Step(b)
                        }
                        Job::Reset { i, seed } => Reply::Reset(match vehicles.get_mut(i) {
                            Some(v) => {
                                let mut o = [0.0; OBS];
                                v.restart(&common, seed, &mut o).map(|()| o)
                            }
                            None => Err(format!("vehicle {} is not in this share", start + i)),
                        }),
                    };
                    if outbox.send(reply).is_err() {
                        return;
                    }
                }
            })?;
        Ok(Self {
            jobs: Some(jobs),
            replies,
            start,
            len,
            spare: Some(Buffers::new(len)),
            handle: Some(handle),
        })
    }

    /// Sends `job`.
    pub fn send(&self, job: Job) -> Result<(), String> {
        self.jobs
            .as_ref()
            .and_then(|j| j.send(job).ok())
            .ok_or_else(|| self.gone())
    }

    /// The answer to the last job.
    pub fn receive(&self) -> Result<Reply, String> {
        answer(&self.replies).ok_or_else(|| self.gone())
    }

    fn gone(&self) -> String {
        format!(
            "the worker thread of vehicles {}..{} is gone",
            self.start,
            self.start + self.len
        )
    }
}

impl Drop for Worker {
    /// Closes the job channel (the thread's loop ends) and waits for the thread.
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
