//! The run from the coordinator's side, phase after phase: the peers' joins, the FMU set up, the
//! steps (with swaps and replacements), the end.

use super::*;

pub(super) fn drive(
    session: &Session,
    hosted: &mut PlantPort<'_>,
    setup: &Setup,
    opts: &CoordinatorOptions,
    on_sample: &mut impl FnMut(&Sample),
    on_message: &mut impl FnMut(u64, Channel, &[u8]),
) -> Result<Report, BridgeError> {
    let run = opts.run.as_str();
    let nonce = new_nonce();
    let nonce = nonce.as_str();
    let keys = Keys::new(run);
    let (tx, rx): (Sender<Event>, Receiver<Event>) = channel();

    // Subscribers first, so the peers' outputs are matched as soon as they declare them.
    let (estimates, _subscribers) = subscribe(session, &keys, &tx)?;
    let block = |key: &str| {
        session
            .declare_publisher(key.to_owned())
            // Express: a step's message goes out at once instead of through zenoh's batching
            // queue; a lockstep never has a second message to batch it with (pida bench lockstep,
            // tcp default, binary: 185 µs a step vs 190 pinned, 299 vs 450 unpinned, in two runs).
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(zerr("declaring a publisher"))
    };
    let joins = Arc::new(Mutex::new(joins::Joins::default()));
    let mut link = Lockstep {
        run: run.to_owned(),
        nonce: nonce.to_owned(),
        keys: keys.clone(),
        pub_r: block(&keys.reference)?,
        pub_y: block(&keys.measurement)?,
        pub_tel: block(&keys.telemetry)?,
        rx,
        estimates,
        observed: Arc::new(std::sync::atomic::AtomicBool::new(false)),
        names: HashMap::new(),
        rejected: Rejected::default(),
        timeout: opts.timeout,
        startup_timeout: opts.startup_timeout,
        telemetry: opts.telemetry,
        cancel: opts.cancel.clone(),
        encoding: opts.encoding,
        grace: opts.grace,
        held: HashMap::new(),
        joins: joins.clone(),
        handovers: Vec::new(),
        session,
        implementations: HashMap::new(),
        setup_controller: setup.gains.kind().name().to_owned(),
        standby: Vec::new(),
        swaps: setup.scenario.swap.iter().map(|s| (s.at, s.controller)).collect(),
    };
    let _desks = open_desks(&link, setup, opts, &joins, tx)?;

    let pending = await_peers(&mut link, &keys, opts)?;

    let started = Instant::now();
    let (samples, outcome, episodes, last_h) = if opts.episodes {
        match serve_episodes(&mut link, hosted, setup, opts, pending, on_sample, on_message) {
            Ok(r) => r,
            Err(e) => {
                // A tuner waiting on another query (e.g. the controller's parameters, when the
                // controller died between episodes) hears the reason on the telemetry.
                let _ = link.telemetry_end(0, 0.0, format!("aborted: {}", e.chain()), None);
                return Err(e);
            }
        }
    } else {
        let (samples, outcome) = link.steps(hosted, setup, None, on_sample, on_message)?;
        (samples, outcome, 0, setup.period)
    };
    let wall = started.elapsed();
    let status = if opts.episodes {
        format!("finished after {episodes} episodes")
    } else {
        outcome.status()
    };
    let end_k = samples.saturating_sub(1);
    let end_t = if opts.episodes { 0.0 } else { end_k as f64 * last_h };
    publish(
        &link.pub_r,
        &ReferenceMsg::bare(run, nonce, Kind::End, end_k, end_t),
    )?;
    publish(
        &link.pub_y,
        &MeasurementMsg::bare(run, nonce, Kind::End, end_k, end_t),
    )?;
    let _ = link.telemetry_end(end_k, end_t, status, None);
    leave_last(&mut link, run, nonce, opts);
    for (_, q) in link.standby.drain(..) {
        let _ = q.reply_err("the run is over: no swap took this standby").wait();
    }
    let refused_joins = joins.lock().map(|g| g.refused.clone()).unwrap_or_default();
    let mut peers: Vec<(Role, String)> = link.names.into_iter().collect();
    peers.sort_by_key(|(r, _)| r.name());
    Ok(Report {
        run: run.to_owned(),
        samples,
        outcome,
        episodes,
        rejected: link.rejected,
        peers,
        refused_joins,
        guid: String::new(),
        fmi_version: 0,
        wall,
        handovers: link.handovers,
    })
}

/// The subscriptions of a run (x̂, u, checkpoints, the peers' liveliness), each turning what
/// arrives into an [`Event`]; kept alive as long as the run by the caller.
fn subscribe(
    session: &Session,
    keys: &Keys,
    tx: &Sender<Event>,
) -> Result<(Arc<Estimates>, Vec<zenoh::pubsub::Subscriber<()>>), BridgeError> {
    let (t, estimates) = (tx.clone(), Arc::new(Estimates::default()));
    let e = estimates.clone();
    let estimate = session
        .declare_subscriber(&keys.estimate)
        .callback(move |s| e.arrive(s.payload().to_bytes().into_owned(), &t))
        .wait()
        .map_err(zerr("subscribing to x̂"))?;
    let t = tx.clone();
    let control = session
        .declare_subscriber(&keys.control)
        .callback(move |s| {
            crate::trace::control_arrived();
            let _ = t.send(Event::Control(s.payload().to_bytes().into_owned()));
        })
        .wait()
        .map_err(zerr("subscribing to u"))?;
    let t = tx.clone();
    let checkpoint = session
        .declare_subscriber(&keys.checkpoint)
        .callback(move |s| {
            let _ = t.send(Event::Checkpoint(s.payload().to_bytes().into_owned()));
        })
        .wait()
        .map_err(zerr("subscribing to checkpoints"))?;
    let t = tx.clone();
    let alive = session
        .liveliness()
        .declare_subscriber(&keys.alive_all)
        .history(true)
        .callback(move |s| {
            let role = s.key_expr().as_str().rsplit('/').next().unwrap_or("").to_owned();
            let _ = t.send(Event::Alive(role, s.kind() == SampleKind::Put));
        })
        .wait()
        .map_err(zerr("watching liveliness"))?;
    Ok((estimates, vec![estimate, control, checkpoint, alive]))
}

/// What a run declares for the peers to find it by: matching listeners on r and y (the start
/// waits for both) and on the telemetry (encoded only while someone listens), the episode
/// queryable in episode mode, the bridge's liveliness token and the join desk. Dropped at the
/// end of the run, which undeclares them all.
struct Desks {
    _listeners: Vec<zenoh::matching::MatchingListener<()>>,
    _queryables: Vec<zenoh::query::Queryable<()>>,
    _token: zenoh::liveliness::LivelinessToken,
}

fn open_desks(
    link: &Lockstep<'_>,
    setup: &Setup,
    opts: &CoordinatorOptions,
    joins: &Arc<Mutex<joins::Joins>>,
    tx: Sender<Event>,
) -> Result<Desks, BridgeError> {
    let (session, keys) = (link.session, &link.keys);
    let mut listeners = Vec::new();
    for p in [&link.pub_r, &link.pub_y] {
        let t = tx.clone();
        listeners.push(
            p.matching_listener()
                .callback(move |_| {
                    let _ = t.send(Event::Matching);
                })
                .wait()
                .map_err(zerr("matching listener"))?,
        );
    }
    // Telemetry is encoded only while someone listens: at 1 kHz the encoding is a fifth of a step.
    let o = link.observed.clone();
    listeners.push(
        link.pub_tel
            .matching_listener()
            .callback(move |m| o.store(m.matching(), std::sync::atomic::Ordering::Release))
            .wait()
            .map_err(zerr("telemetry matching listener"))?,
    );
    let mut queryables = Vec::new();
    if opts.episodes {
        let t = tx.clone();
        queryables.push(
            session
                .declare_queryable(&keys.episode)
                .callback(move |q| {
                    let _ = t.send(Event::Episode(q));
                })
                .wait()
                .map_err(zerr("declaring the episode queryable"))?,
        );
    }
    let token = session
        .liveliness()
        .declare_token(keys.alive(Role::Bridge))
        .wait()
        .map_err(zerr("declaring the bridge's liveliness token"))?;
    let t = tx.clone();
    queryables.push(
        joins::JoinDesk {
            joins: joins.clone(),
            setup: setup.clone(),
            run: link.run.clone(),
            nonce: link.nonce.clone(),
            serves: vec![Role::Estimator, Role::Controller, Role::Tuner],
            encoding: opts.encoding,
            low_latency: Some(opts.low_latency),
            on_join: Box::new(move |role, name, snapshots, imp| {
                let _ = t.send(Event::Joined(role, name, snapshots, imp));
            }),
            on_standby: if opts.episodes {
                None
            } else {
                Some(Box::new(move |j, q| {
                    let _ = tx.send(Event::Standby(j, q));
                }))
            },
        }
        .declare(session, keys)?,
    );
    Ok(Desks {
        _listeners: listeners,
        _queryables: queryables,
        _token: token,
    })
}

/// Waits until both peers have joined, are alive and are matched by our publishers (or the start-up
/// time-out, naming what is missing), then probes the chain; returns the episode requests that came
/// meanwhile.
fn await_peers(
    link: &mut Lockstep<'_>,
    keys: &Keys,
    opts: &CoordinatorOptions,
) -> Result<Vec<zenoh::query::Query>, BridgeError> {
    // Wait for both peers: joined, alive, and matched by our publishers.
    let mut alive: HashMap<String, bool> = HashMap::new();
    let mut pending: Vec<zenoh::query::Query> = Vec::new();
    let deadline = Instant::now() + opts.startup_timeout;
    let matched =
        |p: &zenoh::pubsub::Publisher<'_>| p.matching_status().wait().map(|m| m.matching()).unwrap_or(false);
    loop {
        link.check_cancel(0, 0.0)?;
        let ready = REQUIRED
            .iter()
            .all(|r| link.names.contains_key(r) && alive.get(r.name()).copied().unwrap_or(false));
        if ready && matched(&link.pub_r) && matched(&link.pub_y) {
            break;
        }
        let left = deadline.saturating_duration_since(Instant::now());
        match link.next_event(left.min(Duration::from_millis(50)), false) {
            Ok(Event::Joined(role, name, snapshots, imp)) => link.joined(role, name, snapshots, imp),
            Ok(Event::Alive(role, up)) => {
                alive.insert(role, up);
            }
            Ok(Event::Episode(q)) => pending.push(q),
            Ok(Event::Standby(j, q)) => link.standby_joined(j, q),
            // Nothing was sent yet: an x̂, u or checkpoint now is a leftover or a stranger's.
            Ok(Event::Estimate(_) | Event::Control(_) | Event::Checkpoint(_)) => {}
            // Matching is re-read at the top of the loop.
            Ok(Event::Matching) => {}
            Err(RecvTimeoutError::Timeout) if left.is_zero() => {
                let missing: Vec<String> = REQUIRED
                    .iter()
                    .filter(|r| {
                        !(link.names.contains_key(r) && alive.get(r.name()).copied().unwrap_or(false))
                    })
                    .map(|r| r.name().to_owned())
                    .collect();
                let unmatched: Vec<&str> = [(&link.pub_r, &keys.reference), (&link.pub_y, &keys.measurement)]
                    .into_iter()
                    .filter(|(p, _)| !matched(p))
                    .map(|(_, k)| k.as_str())
                    .collect();
                let what = if missing.is_empty() {
                    format!(
                        "the peers joined, but nobody subscribed to {}",
                        unmatched.join(" and ")
                    )
                } else {
                    format!("no {} ready (joined and alive)", missing.join(" and no "))
                };
                // Why a peer that did come was sent away (the first few), so the coordinator's own
                // error says it and not only the refused peer's.
                let refused = link
                    .joins
                    .lock()
                    .map(|g| g.refused.iter().take(3).cloned().collect::<Vec<_>>())
                    .unwrap_or_default();
                let refused = if refused.is_empty() {
                    String::new()
                } else {
                    format!("; refused: {}", refused.join("; "))
                };
                return Err(BridgeError::Startup(format!(
                    "run `{}`: {what} within {:?}{refused}{}",
                    opts.run,
                    opts.startup_timeout,
                    crate::net::refusals_since_start()
                )));
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {
                return Err(BridgeError::Zenoh("the session's callbacks went away".into()));
            }
        }
    }
    link.probe(deadline, &mut pending)?;
    Ok(pending)
}

/// Leaves last: waits (briefly) for the peers to drop their tokens, so none of them sees the
/// coordinator vanish before it has read `end`; what still arrives is refused and counted.
fn leave_last(link: &mut Lockstep<'_>, run: &str, nonce: &str, opts: &CoordinatorOptions) {
    let mut gone: Vec<Role> = Vec::new();
    let until = Instant::now() + opts.timeout.min(Duration::from_secs(2));
    while gone.len() < REQUIRED.len() {
        let left = until.saturating_duration_since(Instant::now());
        match link.next_event(left, false) {
            Ok(Event::Alive(role, false)) => {
                if let Some(r) = REQUIRED.iter().find(|r| r.name() == role)
                    && !gone.contains(r)
                {
                    gone.push(*r);
                }
            }
            Ok(Event::Estimate(b)) => {
                if let Err(r) = accept::<EstimateMsg>(&b, run, nonce, u64::MAX, true) {
                    link.rejected.count(&r);
                }
            }
            Ok(Event::Control(b)) => {
                if let Err(r) = accept::<ControlMsg>(&b, run, nonce, u64::MAX, true) {
                    link.rejected.count(&r);
                }
            }
            Ok(Event::Episode(q)) => {
                let _ = q.reply_err("the run is over").wait();
            }
            Ok(Event::Standby(_, q)) => {
                let _ = q.reply_err("the run is over").wait();
            }
            Ok(Event::Alive(_, true) | Event::Joined(..) | Event::Matching | Event::Checkpoint(_)) => {}
            Err(_) => break,
        }
    }
    // Late duplicates that arrived after the last step are refusals too.
    while let Ok(ev) = link.next_event(Duration::ZERO, false) {
        let r = match ev {
            Event::Estimate(b) => accept::<EstimateMsg>(&b, run, nonce, u64::MAX, true).err(),
            Event::Control(b) => accept::<ControlMsg>(&b, run, nonce, u64::MAX, true).err(),
            Event::Episode(q) => {
                let _ = q.reply_err("the run is over").wait();
                None
            }
            Event::Standby(_, q) => {
                let _ = q.reply_err("the run is over").wait();
                None
            }
            Event::Alive(..) | Event::Joined(..) | Event::Matching | Event::Checkpoint(_) => None,
        };
        if let Some(r) = r {
            link.rejected.count(&r);
        }
    }
}
