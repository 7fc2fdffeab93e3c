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

/// What a worker answers a job with: a tuning objective's value, or a whole result (a campaign
/// run's), as JSON.
#[derive(Debug, Clone, PartialEq)]
pub enum Answer {
    /// An objective's value.
    Value(f64),
    /// A result as JSON ([`EvalAnswer::result`]).
    Json(serde_json::Value),
}

/// Serves evaluations until `stop` is set: `threads` threads take queries from one queue and answer
/// each with `eval(problem, x, seed)`.
pub fn serve_worker(
    session: &Session,
    id: &str,
    threads: usize,
    stop: &AtomicBool,
    eval: impl Fn(&serde_json::Value, &[f64], u64) -> Result<Answer, String> + Sync,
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
                        Ok(answer) => {
                            let a = match answer {
                                Answer::Value(v) => EvalAnswer {
                                    v: VERSION,
                                    value: v.is_finite().then_some(v),
                                    result: None,
                                },
                                Answer::Json(r) => EvalAnswer {
                                    v: VERSION,
                                    value: None,
                                    result: Some(r),
                                },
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

struct Queue<T> {
    todo: VecDeque<usize>,
    /// A job whose result is being handed to the caller's `landed` (taken by whoever finished it
    /// first: a late answer of a job given back is dropped).
    claimed: Vec<bool>,
    results: Vec<Option<T>>,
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
        let results = self.run_jobs(
            jobs.len(),
            &|i| local(jobs[i].0, jobs[i].1),
            &|i| EvalRequest {
                v: VERSION,
                problem: self.problem.clone(),
                x: jobs[i].0.to_vec(),
                seed: jobs[i].1,
            },
            &|_, a| Ok(a.value.unwrap_or(f64::MAX)),
            &|_, _| {},
        );
        // Every slot is filled: local threads run until none is left.
        results.into_iter().map(|v| v.unwrap_or(f64::MAX)).collect()
    }

    /// Jobs `0..n`, each computed once: by `local` on this machine's threads, or by a worker present
    /// now, sent `request(i)`, its answer read by `decode` (an error: the answer is refused, the job
    /// goes back to the queue and that worker gets no more jobs here, as for one that fails or falls
    /// silent past the time-out). `landed(i, &result)` is called once per job as it lands, from the
    /// thread that finished it (a campaign writes its result file there, so a killed coordinator
    /// loses only the jobs in flight). Every slot is filled when it returns: the local threads run
    /// until none is left.
    pub fn run_jobs<T: Send>(
        &self,
        n: usize,
        local: &(dyn Fn(usize) -> T + Sync),
        request: &(dyn Fn(usize) -> EvalRequest + Sync),
        decode: &(dyn Fn(usize, EvalAnswer) -> Result<T, String> + Sync),
        landed: &(dyn Fn(usize, &T) + Sync),
    ) -> Vec<Option<T>> {
        let workers = self.present().unwrap_or_default();
        let q = Mutex::new(Queue {
            todo: (0..n).collect(),
            claimed: vec![false; n],
            results: (0..n).map(|_| None).collect(),
            left: n,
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
        let done = |i: usize, v: T| {
            let first = q
                .lock()
                .is_ok_and(|mut g| !std::mem::replace(&mut g.claimed[i], true));
            if first {
                landed(i, &v);
                if let Ok(mut g) = q.lock() {
                    g.results[i] = Some(v);
                    g.left -= 1;
                }
            }
            cv.notify_all();
        };
        let give_back = |i: usize| {
            if let Ok(mut g) = q.lock()
                && !g.claimed[i]
            {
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
                        done(i, local(i));
                        n += 1;
                    }
                    (n, 0u64, 0u64)
                }));
            }
            for id in &workers {
                handles.push(s.spawn(move || {
                    let mut n = 0u64;
                    while let Some(i) = take() {
                        match self.remote(id, &request(i)).and_then(|a| decode(i, a)) {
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
        q.into_inner().map(|g| g.results).unwrap_or_default()
    }

    fn remote(&self, id: &str, req: &EvalRequest) -> Result<EvalAnswer, String> {
        let body = serde_json::to_vec(req).map_err(|e| e.to_string())?;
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
            Ok(s) => decode_versioned(&s.payload().to_bytes(), "worker's answer"),
            Err(e) => Err(String::from_utf8_lossy(&e.payload().to_bytes()).into_owned()),
        }
    }
}
