//! Episode mode: one whole episode per request of the tuner, until it asks to finish.

use super::*;
use crate::protocol::Channel;
use crate::replies::between_episodes;

/// Episode mode: waits for `episode` queries and answers each with a whole episode (FMU restored to
/// its initial state, peers reset, steps 0..=N, telemetry tagged with the episode), until a `finish`
/// query, the tuner leaving, or no query for the start-up time-out. Returns (samples of all
/// episodes, the last outcome, episodes run, h).
#[allow(clippy::too_many_arguments)]
pub(super) fn serve_episodes(
    link: &mut Lockstep<'_>,
    hosted: &mut PlantPort<'_>,
    setup: &Setup,
    opts: &CoordinatorOptions,
    mut pending: Vec<zenoh::query::Query>,
    on_sample: &mut impl FnMut(&Sample),
    on_message: &mut impl FnMut(u64, Channel, &[u8]),
) -> Result<(u64, Outcome, u64, f64), BridgeError> {
    let (run, nonce) = (link.run.clone(), link.nonce.clone());
    let (mut samples, mut outcome, mut episodes) = (0u64, Outcome::Completed, 0u64);
    pending.reverse();
    let mut idle_since = Instant::now();
    loop {
        link.check_cancel(0, 0.0)?;
        let q = match pending.pop() {
            Some(q) => q,
            None => match link.next_event(Duration::from_millis(100), false) {
                Ok(Event::Episode(q)) => q,
                Ok(Event::Alive(role, false)) => {
                    if let Some(r) = link.watched(&role, true) {
                        return Err(BridgeError::Aborted {
                            role: r,
                            name: link.names.get(&r).cloned().unwrap_or_default(),
                            k: 0,
                            t: 0.0,
                            why: format!(
                                "its liveliness token went away between episodes (after {episodes} episodes)"
                            ),
                        });
                    }
                    continue;
                }
                Ok(Event::Joined(role, name, snapshots, imp)) => {
                    link.joined(role, name, snapshots, imp);
                    continue;
                }
                // Episodes are not continued across a peer's death: checkpoints are not kept.
                Ok(Event::Checkpoint(_)) => continue,
                Ok(Event::Estimate(b)) => {
                    if let Some(r) = between_episodes::<EstimateMsg>(&b, &run, &nonce) {
                        link.rejected.count(&r);
                    }
                    continue;
                }
                Ok(Event::Control(b)) => {
                    if let Some(r) = between_episodes::<ControlMsg>(&b, &run, &nonce) {
                        link.rejected.count(&r);
                    }
                    continue;
                }
                Ok(_) | Err(RecvTimeoutError::Timeout) => {
                    if idle_since.elapsed() > opts.startup_timeout {
                        return Err(BridgeError::Startup(format!(
                            "run `{run}`: no episode request on {} for {:?} (after {episodes} episodes)",
                            link.keys.episode, opts.startup_timeout
                        )));
                    }
                    continue;
                }
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(BridgeError::Zenoh("the session's callbacks went away".into()));
                }
            },
        };
        let bytes = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        let req: EpisodeRequest = match decode_in(&bytes, &run, &nonce) {
            Ok(r) => r,
            Err(e) => {
                let _ = q.reply_err(format!("refused episode request: {e}")).wait();
                continue;
            }
        };
        let reply = |q: &zenoh::query::Query, samples: u64, status: String| -> Result<(), BridgeError> {
            let body = encode_msg(&EpisodeReply {
                v: VERSION,
                run: run.clone(),
                episode: req.episode,
                samples,
                status,
            })?;
            q.reply(q.key_expr().clone(), body)
                .wait()
                .map_err(zerr("answering an episode request"))
        };
        if req.op == EpisodeOp::Finish {
            reply(&q, 0, format!("finished after {episodes} episodes"))?;
            return Ok((samples, outcome, episodes, setup.period));
        }
        let mut episode = || -> Result<(u64, Outcome), BridgeError> {
            hosted.restore()?;
            publish(
                &link.pub_r,
                &ReferenceMsg::bare(&run, &nonce, Kind::Reset, 0, 0.0),
            )?;
            publish(
                &link.pub_y,
                &MeasurementMsg::bare(&run, &nonce, Kind::Reset, 0, 0.0),
            )?;
            // The controller acknowledges its reset on `u`; the probe through the chain comes back
            // only after the estimator took its reset (same key, same order).
            link.reset_ack(Instant::now() + opts.timeout, &mut pending)?;
            link.probe(Instant::now() + opts.timeout, &mut pending)?;
            let (n, o) = link.steps(hosted, setup, Some(req.episode), on_sample, on_message)?;
            let last = n.saturating_sub(1);
            link.telemetry_end(last, last as f64 * setup.period, o.status(), Some(req.episode))?;
            Ok((n, o))
        };
        let (n, o) = match episode() {
            Ok(r) => r,
            Err(e) => {
                // The tuner waits on this query: tell it why before leaving.
                let _ = q
                    .reply_err(format!("episode {}: {}", req.episode, e.chain()))
                    .wait();
                return Err(e);
            }
        };
        reply(&q, n, o.status())?;
        samples += n;
        outcome = o;
        episodes += 1;
        idle_since = Instant::now();
    }
}
