//! The peer's runtime: its subscriptions, the step handler on one thread, the answers, the end.

use super::*;

pub(super) type Handler<T> = fn(&mut T, &[u8]);
pub(super) type Answer<T> = fn(&mut T, &[u8]) -> Result<Vec<u8>, String>;

/// The runtime both roles share: join, build the core, route each input key to its handler inside
/// zenoh's callback (and queries on `query`'s key to its answer), declare readiness, wait for the
/// end, report.
#[allow(clippy::too_many_arguments)]
pub(super) fn serve<T: Send + 'static>(
    session: &Session,
    opts: &PeerOptions,
    role: Role,
    out_key: &str,
    make: impl FnOnce(PeerState) -> Result<T, BridgeError>,
    resume: fn(&mut T, &crate::handover::Handover) -> Result<(), String>,
    inputs: &[(&String, Handler<T>)],
    query: Option<(&String, Answer<T>)>,
    base_of: fn(&T) -> &PeerState,
) -> Result<PeerReport, BridgeError> {
    let Welcome {
        setup,
        nonce,
        encoding,
        handover,
        ..
    } = join(session, role, opts)?;
    let keys = Keys::new(&opts.run);
    let (tx, rx) = channel();
    let steps = Arc::new(AtomicU64::new(0));
    let progress = Arc::new(AtomicU64::new(0));
    let last_step = setup.steps;
    let base = PeerState {
        encoding,
        busy: Duration::ZERO,
        expected: 0,
        rejected: Rejected::default(),
        out: block_publisher(session, out_key)?,
        run: opts.run.clone(),
        nonce,
        tx: tx.clone(),
        steps: steps.clone(),
        progress: progress.clone(),
        setup,
        checkpoint_every: opts.checkpoint_every,
        ended: false,
        checkpoints: if opts.checkpoint_every > 0 {
            Some(block_publisher(session, &keys.checkpoint)?)
        } else {
            None
        },
        role,
    };
    let mut core = make(base)?;
    if let Some(h) = &handover {
        resume(&mut core, h).map_err(|why| BridgeError::Refused(format!("the handover: {why}")))?;
    }
    let core = Arc::new(Mutex::new(core));
    let _queryable = match query {
        Some((key, answer)) => {
            let c = core.clone();
            Some(
                session
                    .declare_queryable(key.clone())
                    .callback(move |q| {
                        let bytes = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                        let result = match c.lock() {
                            Ok(mut g) => answer(&mut g, &bytes),
                            Err(_) => Err("peer state poisoned".into()),
                        };
                        let _ = match result {
                            Ok(body) => q.reply(q.key_expr().clone(), body).wait(),
                            Err(why) => q.reply_err(why).wait(),
                        };
                    })
                    .wait()
                    .map_err(zerr("declaring a queryable"))?,
            )
        }
        None => None,
    };
    let mut subscribers = Vec::new();
    for (key, handler) in inputs {
        let (c, handler) = (core.clone(), *handler);
        subscribers.push(
            session
                .declare_subscriber((*key).clone())
                .callback(move |s| {
                    if let Ok(mut g) = c.lock() {
                        handler(&mut g, &s.payload().to_bytes());
                    }
                })
                .wait()
                .map_err(zerr("subscribing to an input"))?,
        );
    }
    wait_for_end(
        session,
        &keys,
        role,
        opts,
        (tx, rx),
        (&steps, &progress),
        last_step,
    )?;
    if let Err(e) = crate::trace::write(role.name()) {
        tracing::warn!("the trace could not be written: {e}");
    }
    let g = core
        .lock()
        .map_err(|_| BridgeError::Zenoh(format!("{role} state poisoned")))?;
    let b = base_of(&g);
    Ok(PeerReport {
        role,
        steps: b.expected,
        rejected: b.rejected,
        busy_s: b.busy.as_secs_f64(),
    })
}

fn block_publisher(session: &Session, key: &str) -> Result<Publisher<'static>, BridgeError> {
    session
        .declare_publisher(key.to_owned())
        // Express: a step's message goes out at once instead of through zenoh's batching
        // queue; a lockstep never has a second message to batch it with (pida bench lockstep,
        // tcp default, binary: 185 µs a step vs 190 pinned, 299 vs 450 unpinned, in two runs).
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(zerr("declaring a publisher"))
}

/// Declares the peer's liveliness token (it is ready: subscribers and publisher exist) and waits
/// until the run ends, the coordinator leaves, or nothing happens for too long.
fn wait_for_end(
    session: &Session,
    keys: &Keys,
    role: Role,
    opts: &PeerOptions,
    (tx, rx): (Sender<PeerEvent>, std::sync::mpsc::Receiver<PeerEvent>),
    (steps, progress): (&AtomicU64, &AtomicU64),
    last_step: u64,
) -> Result<(), BridgeError> {
    let t = tx.clone();
    let _watch = session
        .liveliness()
        .declare_subscriber(keys.alive(Role::Bridge))
        .history(true)
        .callback(move |s| {
            if s.kind() == SampleKind::Delete {
                let _ = t.send(PeerEvent::CoordinatorGone);
            }
        })
        .wait()
        .map_err(zerr("watching the coordinator"))?;
    drop(tx);
    let _token = session
        .liveliness()
        .declare_token(keys.alive(role))
        .wait()
        .map_err(zerr("declaring the liveliness token"))?;
    let mut last = (0u64, Instant::now());
    loop {
        match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(PeerEvent::End) => return Ok(()),
            Ok(PeerEvent::Failed(why)) => return Err(BridgeError::Peer(format!("{role}: {why}"))),
            // The token's removal can overtake the `end` message (declarations travel at a higher
            // priority than data): after the last step it is the normal end.
            Ok(PeerEvent::CoordinatorGone) if steps.load(Ordering::Acquire) > last_step => return Ok(()),
            Ok(PeerEvent::CoordinatorGone) => {
                return Err(BridgeError::Peer(format!(
                    "{role}: the coordinator of run `{}` went away after step {}",
                    opts.run,
                    steps.load(Ordering::Acquire)
                )));
            }
            Err(RecvTimeoutError::Timeout) | Err(RecvTimeoutError::Disconnected) => {
                if opts.cancel.load(Ordering::Acquire) {
                    return Err(BridgeError::Peer("cancelled".into()));
                }
                let n = progress.load(Ordering::Acquire);
                if n != last.0 {
                    last = (n, Instant::now());
                }
                // Mid-run silence is a fault; waiting before step 0 (for the start, or in episode
                // mode for the tuner's next episode) or after step N may take as long as a start.
                let at = steps.load(Ordering::Acquire);
                let limit = if at == 0 || at > last_step {
                    opts.startup_timeout
                } else {
                    opts.timeout
                };
                if last.1.elapsed() > limit {
                    return Err(BridgeError::Peer(format!(
                        "{role}: no step from the coordinator of run `{}` within {limit:?} (after step {})",
                        opts.run,
                        steps.load(Ordering::Acquire)
                    )));
                }
            }
        }
    }
}
