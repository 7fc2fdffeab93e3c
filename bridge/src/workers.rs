//! Distributed evaluation: `pida worker` serves evaluations of a tuning objective as a zenoh
//! queryable; a [`Pool`] spreads a batch of (point, seed) jobs over local threads and every worker
//! present, re-dispatching the jobs of a worker that fails or falls silent.
//!
//! Why the result cannot depend on the workers: a job is (problem, x, seed) and its value is a pure
//! function of them, computed by the same code wherever it runs; the pool only decides who computes.
//! The keys and messages are in [`crate::protocol`] ([`EvalRequest`], [`EvalAnswer`],
//! [`worker_eval_key`], [`worker_alive_key`]) and docs/protocol.md.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

use zenoh::Session;
use zenoh::Wait;

use crate::protocol::{
    EvalAnswer, EvalRequest, VERSION, WORKERS_ALIVE, decode_versioned, worker_alive_key, worker_eval_key,
};
use crate::{BridgeError, zerr};

/// Serves evaluations until `stop` is set: `threads` threads take queries from one queue and answer
/// each with `eval(problem, x, seed)`.
pub fn serve_worker(
    session: &Session,
    id: &str,
    threads: usize,
    stop: &AtomicBool,
    eval: impl Fn(&serde_json::Value, &[f64], u64) -> Result<f64, String> + Sync,
) -> Result<u64, BridgeError> {
    crate::protocol::check_run_id(id).map_err(BridgeError::Config)?;
    let queryable = session
        .declare_queryable(worker_eval_key(id))
        .wait()
        .map_err(zerr("declaring the worker's queryable"))?;
    let _token = session
        .liveliness()
        .declare_token(worker_alive_key(id))
        .wait()
        .map_err(zerr("declaring the worker's token"))?;
    let served = std::sync::atomic::AtomicU64::new(0);
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| {
                while !stop.load(Ordering::Acquire) {
                    let Ok(Some(q)) = queryable.recv_timeout(Duration::from_millis(200)) else {
                        continue;
                    };
                    let bytes = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                    let answer = decode_versioned::<EvalRequest>(&bytes, "request")
                        .and_then(|r| eval(&r.problem, &r.x, r.seed));
                    let _ = match answer {
                        Ok(v) => {
                            let a = EvalAnswer {
                                v: VERSION,
                                value: v.is_finite().then_some(v),
                            };
                            q.reply(q.key_expr().clone(), serde_json::to_vec(&a).unwrap_or_default())
                                .wait()
                        }
                        Err(e) => q.reply_err(e).wait(),
                    };
                    served.fetch_add(1, Ordering::Relaxed);
                }
            });
        }
    });
    Ok(served.into_inner())
}

/// How many remote workers a pool waits for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Workers {
    /// Whoever is present at each batch (possibly none).
    Auto,
    /// At least this many before the first batch.
    AtLeast(usize),
}

impl std::str::FromStr for Workers {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "auto" {
            return Ok(Self::Auto);
        }
        s.parse()
            .map(Self::AtLeast)
            .map_err(|_| format!("--workers takes `auto` or a number, not `{s}`"))
    }
}

/// Local threads plus the workers on the zenoh network.
pub struct Pool {
    session: Session,
    problem: serde_json::Value,
    local_threads: usize,
    timeout: Duration,
    /// Per batch: jobs computed locally and remotely, re-dispatched jobs.
    pub stats: Mutex<PoolStats>,
}

/// What a pool did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PoolStats {
    /// Jobs computed by local threads.
    pub local: u64,
    /// Jobs computed by workers.
    pub remote: u64,
    /// Jobs given back to the queue after a worker failed or fell silent.
    pub redispatched: u64,
}

struct Queue {
    todo: VecDeque<usize>,
    results: Vec<Option<f64>>,
    left: usize,
}

impl Pool {
    /// A pool that sends `problem` with every job; waits for `workers` first.
    pub fn new(
        session: Session,
        problem: serde_json::Value,
        local_threads: usize,
        workers: Workers,
        timeout: Duration,
    ) -> Result<Self, BridgeError> {
        let pool = Self {
            session,
            problem,
            local_threads,
            timeout,
            stats: Mutex::new(PoolStats::default()),
        };
        if let Workers::AtLeast(n) = workers {
            let deadline = Instant::now() + Duration::from_secs(30);
            loop {
                let have = pool.present()?.len();
                if have >= n {
                    break;
                }
                if Instant::now() > deadline {
                    return Err(BridgeError::Startup(format!(
                        "{have} of {n} workers present after 30 s"
                    )));
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        Ok(pool)
    }

    /// The workers present now (their ids).
    pub fn present(&self) -> Result<Vec<String>, BridgeError> {
        let replies = self
            .session
            .liveliness()
            .get(WORKERS_ALIVE)
            .timeout(Duration::from_secs(2))
            .wait()
            .map_err(zerr("listing workers"))?;
        let mut ids = Vec::new();
        while let Ok(r) = replies.recv() {
            if let Ok(s) = r.result()
                && let Some(id) = s.key_expr().as_str().rsplit('/').next()
            {
                ids.push(id.to_owned());
            }
        }
        ids.sort();
        Ok(ids)
    }

    /// Values of `jobs`, computed by `local` on this machine's threads and by the workers; a job a
    /// worker does not answer within the time-out goes back to the queue and that worker gets no
    /// more jobs in this batch.
    pub fn eval_batch(
        &self,
        jobs: &[(&[f64], u64)],
        local: &(dyn Fn(&[f64], u64) -> f64 + Sync),
    ) -> Vec<f64> {
        let workers = self.present().unwrap_or_default();
        let q = Mutex::new(Queue {
            todo: (0..jobs.len()).collect(),
            results: vec![None; jobs.len()],
            left: jobs.len(),
        });
        let cv = Condvar::new();
        let take = || -> Option<usize> {
            let mut g = q.lock().ok()?;
            loop {
                if let Some(i) = g.todo.pop_front() {
                    return Some(i);
                }
                if g.left == 0 {
                    return None;
                }
                // Outstanding remote jobs may still come back to the queue.
                g = cv.wait_timeout(g, Duration::from_millis(20)).ok()?.0;
            }
        };
        let done = |i: usize, v: f64| {
            if let Ok(mut g) = q.lock()
                && g.results[i].is_none()
            {
                g.results[i] = Some(v);
                g.left -= 1;
            }
            cv.notify_all();
        };
        let give_back = |i: usize| {
            if let Ok(mut g) = q.lock() {
                g.todo.push_front(i);
            }
            cv.notify_all();
        };
        let (mut n_local, mut n_remote, mut n_back) = (0u64, 0u64, 0u64);
        std::thread::scope(|s| {
            let mut handles = Vec::new();
            for _ in 0..self.local_threads.max(1) {
                handles.push(s.spawn(|| {
                    let mut n = 0u64;
                    while let Some(i) = take() {
                        done(i, local(jobs[i].0, jobs[i].1));
                        n += 1;
                    }
                    (n, 0u64, 0u64)
                }));
            }
            for id in &workers {
                handles.push(s.spawn(move || {
                    let mut n = 0u64;
                    while let Some(i) = take() {
                        match self.remote(id, jobs[i].0, jobs[i].1) {
                            Ok(v) => {
                                done(i, v);
                                n += 1;
                            }
                            Err(_) => {
                                give_back(i);
                                return (0, n, 1);
                            }
                        }
                    }
                    (0, n, 0)
                }));
            }
            for h in handles {
                if let Ok((l, r, b)) = h.join() {
                    n_local += l;
                    n_remote += r;
                    n_back += b;
                }
            }
        });
        if let Ok(mut st) = self.stats.lock() {
            st.local += n_local;
            st.remote += n_remote;
            st.redispatched += n_back;
        }
        let results = q.into_inner().map(|g| g.results).unwrap_or_default();
        // Every slot is filled: local threads run until none is left.
        results.into_iter().map(|v| v.unwrap_or(f64::MAX)).collect()
    }

    fn remote(&self, id: &str, x: &[f64], seed: u64) -> Result<f64, String> {
        let req = EvalRequest {
            v: VERSION,
            problem: self.problem.clone(),
            x: x.to_vec(),
            seed,
        };
        let body = serde_json::to_vec(&req).map_err(|e| e.to_string())?;
        let replies = self
            .session
            .get(worker_eval_key(id))
            .payload(body)
            .timeout(self.timeout)
            .wait()
            .map_err(|e| e.to_string())?;
        let reply = replies
            .recv_timeout(self.timeout + Duration::from_millis(500))
            .map_err(|e| e.to_string())?
            .ok_or_else(|| format!("worker {id} did not answer within {:?}", self.timeout))?;
        match reply.result() {
            Ok(s) => {
                let a: EvalAnswer = decode_versioned(&s.payload().to_bytes(), "worker's answer")?;
                Ok(a.value.unwrap_or(f64::MAX))
            }
            Err(e) => Err(String::from_utf8_lossy(&e.payload().to_bytes()).into_owned()),
        }
    }
}
