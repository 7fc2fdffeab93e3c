//! The claims table of `pida paper` (`paper.md`): each claim of the paper, where it is made, our
//! number from this run, and whether it is reproduced, refuted or not reproducible, with the
//! reason. Every number is computed here from the run's samples and metrics; none is typed in.
//! docs/paper.md is this file for the default seed, and a test checks that they are equal.

use std::fmt::Write as _;

use plant::{Params, State, hover_trim, jacobians};
use sim::Sample;
use sim::report::RunMetrics;
use sim::verdict::{self as rule, SweepEntry, Verdict};

use crate::paper::{Convergence, Flown, find, num, row};
use crate::sweep;

/// What the table is computed from.
pub struct Inputs<'a> {
    /// The flights of the paper's figures.
    pub flown: &'a Flown<'a>,
    /// Metrics of every flight so far.
    pub metrics: &'a [RunMetrics],
    /// Fig. 6's convergence record.
    pub convergence: &'a Convergence,
    /// The missing-measurement sweep.
    pub sweep: &'a [sweep::Row],
}

struct Claim {
    place: &'static str,
    claim: &'static str,
    ours: String,
    verdict: String,
}

fn largest(samples: &[Sample], f: impl Fn(&Sample) -> [f64; 3]) -> f64 {
    samples
        .iter()
        .flat_map(|s| f(s).into_iter())
        .fold(0.0_f64, |m, v| m.max(v.abs()))
}

/// The verdict cell: the rule's word, then the reason for it.
fn verdict(v: Verdict, yes: &str, no: &str) -> String {
    format!(
        "{}: {}",
        v.word(),
        if v == Verdict::Reproduced { yes } else { no }
    )
}

/// The table, as markdown.
pub fn table(i: &Inputs<'_>) -> String {
    let mut claims = Vec::new();
    open_loop(i, &mut claims);
    step_response(i, &mut claims);
    closed_loop(i, &mut claims);
    estimation(i, &mut claims);
    claims.push(Claim {
        place: "§2, Fig. 1",
        claim: "Earth-fixed and body-fixed coordinate systems",
        ours: "a drawing; our frames are NED and ZYX Euler angles (plant crate docs)".to_owned(),
        verdict: "not a result".to_owned(),
    });

    let mut s = String::from(
        "# The paper's claims, reproduced\n\n\
         Written by `pida paper` (results/paper.md); docs/paper.md is this file for the default seeds, and\n\
         `cargo test -p lab --test experiments` checks that they are equal. Every number below comes from the run.\n\
         The figures are `fig02_…` to `fig12_…` in the results folder.\n\n\
         | where | the paper's claim | our number | verdict |\n|---|---|---|---|\n",
    );
    for c in claims {
        s.push_str(&row(&[c.place.to_owned(), c.claim.to_owned(), c.ours, c.verdict]));
    }
    let _ = writeln!(
        s,
        "\nThe sweep behind the missing-measurement row is results/dropout_sweep.md."
    );
    s
}

/// The open-loop claims: the trimmed hover, the disturbed open loop, the eigenvalues at hover.
fn open_loop(i: &Inputs<'_>, claims: &mut Vec<Claim>) {
    let f = i.flown;
    // Figs. 2-3: the trimmed hover.
    let att = largest(f.hover, |s| s.truth.euler().into()).to_degrees();
    let rates = largest(f.hover, |s| s.truth.rates().into()).to_degrees();
    claims.push(Claim {
        place: "§5, Figs. 2–3",
        claim: "the initial state is stable at zero (no noise, no controller)",
        ours: format!("largest |φ|, |θ|, |ψ| over 60 s: {att:.2e}°; largest |p|, |q|, |r|: {rates:.2e}°/s"),
        verdict: verdict(
            rule::trim_holds(att, rates),
            "the trim holds exactly",
            "the trim drifts",
        ),
    });

    // Figs. 4-5: the disturbed open loop.
    let end_roll = f
        .disturbance
        .last()
        .map_or(0.0, |s| s.truth.euler()[0].to_degrees());
    let roll_at_5 = f
        .disturbance
        .iter()
        .take_while(|s| s.t <= 5.0)
        .fold(0.0_f64, |m, s| m.max(s.truth.euler()[0].abs()))
        .to_degrees();
    claims.push(Claim {
        place: "§5, Figs. 4–5",
        claim: "the roll disturbance (white noise, σ = 1, from 1 s) renders the system unstable",
        ours: format!("|φ| reaches {roll_at_5:.2}° by 5 s and {:.1}° at the end", end_roll.abs()),
        verdict: verdict(
            rule::disturbance_destabilises(end_roll),
            "the uncontrolled attitude leaves level flight (|φ| > 10°); it drifts (a random walk through a double integrator), it does not diverge exponentially",
            "the attitude stays within 10°",
        ),
    });

    // The eigenvalue claim, from the plant's Jacobian at hover.
    let p = Params::default();
    let hover = State::hover(0.0, 0.0, 50.0, 0.0);
    let max_re = jacobians(&p, &hover, &hover_trim(&p)).map(|(a, _)| {
        a.complex_eigenvalues()
            .iter()
            .fold(f64::NEG_INFINITY, |m, l| m.max(l.re))
    });
    claims.push(Claim {
        place: "§5 (and the conclusion)",
        claim: "the disturbance locates the eigenvalues of A in the right half-plane",
        ours: match &max_re {
            Ok(re) => format!("largest real part of the hover Jacobian's eigenvalues: {re:.1e}"),
            Err(e) => format!("the Jacobian failed: {e}"),
        },
        verdict: match (rule::eigenvalues_moved(max_re.as_ref().ok().copied()), max_re) {
            (Verdict::Refuted, _) => "refuted: every eigenvalue of A is at 0 (double integrators); an additive disturbance does not enter A, so it cannot move them".to_owned(),
            (_, Ok(re)) => format!("not reproducible: eigenvalues at Re = {re:.1e} without any disturbance"),
            (_, Err(_)) => "not reproducible: no Jacobian".to_owned(),
        },
    });
}

/// Table 3, the conclusion and Fig. 6: overshoot and settling with the paper's gains, the tuning's convergence.
fn step_response(i: &Inputs<'_>, claims: &mut Vec<Claim>) {
    // Table 3 and the conclusion: overshoot and settling with the paper's gains.
    if let Some(m) = find(i.metrics, "step", "paper") {
        for c in &m.channels {
            let (os, ts) = (c.overshoot_pct, c.settling_time);
            let ours = format!(
                "{}: overshoot {} %, 2 % settling {} s (time-optimal bound {} s), mixer saturated {:.1} s of 40",
                c.channel,
                num(os, 2),
                num(ts, 2),
                num(c.settling_bound, 2),
                c.time_saturated
            );
            let verdict = match rule::step_channel(os, ts, c.settling_bound) {
                Verdict::Reproduced => "reproduced: within a tenth of the objective's 5 % and 2 s".to_owned(),
                Verdict::NotReproducible => format!(
                    "not reproducible: no controller can settle in 2 s, the actuators' bang-bang bound is {} s",
                    num(c.settling_bound, 1)
                ),
                Verdict::Refuted if ts.is_some() => {
                    "refuted: settles, but not within a tenth of the objective's 5 % / 2 s".to_owned()
                }
                Verdict::Refuted => "refuted: does not settle within the run".to_owned(),
            };
            claims.push(Claim {
                place: "§5, Table 3, conclusion",
                claim: "with the tuned gains, overshoot and settling time are limited (the objective: 5 %, 2 s)",
                ours,
                verdict,
            });
        }
    }
    if let Some(m) = find(i.metrics, "step-realistic-c", "paper") {
        let c = &m.channels[2];
        claims.push(Claim {
            place: "§5, Table 3 (yaw)",
            claim: "the yaw step settles like the others once the actuator allows it",
            ours: format!(
                "with c = 0.0416 m (scenarios/step-realistic-c.toml): yaw overshoot {} %, settling {} s (bound {} s)",
                num(c.overshoot_pct, 1),
                num(c.settling_time, 2),
                num(c.settling_bound, 2)
            ),
            verdict: verdict(
                rule::yaw_realistic(c.overshoot_pct, c.settling_time),
                "within 5 % and 2 s",
                "the paper's yaw gains do not meet 5 % / 2 s even with realistic rotors",
            ),
        });
    }

    // Fig. 6.
    let rec = &i.convergence.record;
    let (first, last) = (rec[0].1, rec[rec.len() - 1].1);
    let k99 = rec
        .iter()
        .find(|(_, v)| first - v >= 0.99 * (first - last))
        .map_or(0.0, |(k, _)| *k);
    claims.push(Claim {
        place: "§5, Fig. 6",
        claim: "SDSA converges on the tuning objective",
        ours: format!(
            "best objective {first:.4} at iteration 1, {last:.4} at iteration {:.0}; 99 % of the decrease by iteration {k99:.0} ({})",
            rec[rec.len() - 1].0,
            i.convergence.source
        ),
        verdict: verdict(rule::sdsa_converges(first, last), "the shape: fast early descent, then a plateau", "no descent"),
    });
}

/// Figs. 7–12: the step and the spiral with PIDA and PIDA-GF.
fn closed_loop(i: &Inputs<'_>, claims: &mut Vec<Claim>) {
    // Figs. 7-9.
    if let (Some(a), Some(b)) = (
        find(i.metrics, "step", "paper"),
        find(i.metrics, "step", "paper+gf"),
    ) {
        let settled = |m: &RunMetrics| m.channels.iter().filter(|c| c.settling_time.is_some()).count();
        // Roll and pitch: the yaw is the row above (it cannot settle in this run with c = 3e-5).
        let ss = |m: &RunMetrics| {
            m.channels[..2]
                .iter()
                .fold(0.0_f64, |x, c| x.max(c.steady_state_error))
                .to_degrees()
        };
        claims.push(Claim {
            place: "§5, Figs. 7–9",
            claim: "the controller with GF adequately responds to and tracks the step commands in the noisy environment",
            ours: format!(
                "channels settled within the run: PIDA-GF {} of 4, PIDA {} of 4; largest roll/pitch steady-state error: PIDA-GF {:.3}°, PIDA {:.3}°",
                settled(b),
                settled(a),
                ss(b),
                ss(a)
            ),
            verdict: verdict(
                rule::gf_tracks_step(settled(b), settled(a), ss(b)),
                "PIDA-GF tracks as PIDA does",
                "PIDA-GF tracks worse than PIDA",
            ),
        });
    }

    // Figs. 10-12.
    if let (Some(a), Some(b)) = (
        find(i.metrics, "spiral", "paper"),
        find(i.metrics, "spiral", "paper+gf"),
    ) {
        let (ra, rb) = (
            a.position_rmse.unwrap_or(f64::NAN),
            b.position_rmse.unwrap_or(f64::NAN),
        );
        claims.push(Claim {
            place: "§5, Figs. 10–11",
            claim: "PIDA associated with GF boosts the performance on the spiral",
            ours: format!("horizontal position RMSE: PIDA-GF {rb:.3} m, PIDA {ra:.3} m"),
            verdict: verdict(
                rule::gf_spiral_closer(rb, ra),
                "PIDA-GF tracks the spiral more closely",
                "PIDA-GF tracks the spiral less closely than PIDA",
            ),
        });
        let jitter = |m: &RunMetrics, c: usize| m.channels[c].jitter.to_degrees();
        let smoother = rule::gf_smoother([jitter(b, 0), jitter(b, 1)], [jitter(a, 0), jitter(a, 1)]);
        claims.push(Claim {
            place: "§5, Fig. 12",
            claim: "PIDA's responses fluctuate where the drone turns; GF reduces the effect of the noise, PIDA-GF flies smoothly",
            ours: format!(
                "RMS second difference of roll / pitch (jitter): PIDA-GF {:.2e}° / {:.2e}°, PIDA {:.2e}° / {:.2e}°",
                jitter(b, 0),
                jitter(b, 1),
                jitter(a, 0),
                jitter(a, 1)
            ),
            verdict: verdict(smoother, "PIDA-GF's attitude is smoother", "PIDA-GF's attitude is not smoother"),
        });
    }
}

/// The GF: the missing-measurement case and the parameter estimation (the payload flight, the step without one).
fn estimation(i: &Inputs<'_>, claims: &mut Vec<Claim>) {
    let f = i.flown;
    // The missing-measurement case for the GF.
    let mut lossy = 0;
    let mut gf_wins = 0;
    let mut detail = Vec::new();
    for latency in sweep::LATENCIES {
        for dropout in sweep::DROPOUTS {
            let here: Vec<&sweep::Row> = i
                .sweep
                .iter()
                .filter(|r| r.dropout == dropout && r.latency == latency)
                .collect();
            let entries: Vec<SweepEntry<'_>> = here
                .iter()
                .map(|r| SweepEntry {
                    estimator: r.estimator,
                    stopped: r.stopped_at.is_some(),
                    attitude_rms: r.attitude_rms(),
                })
                .collect();
            let best = rule::sweep_best(&entries);
            let Some(best) = best else { continue };
            if dropout > 0.0 || latency > 0.0 {
                lossy += 1;
                gf_wins += usize::from(best.estimator == "PIDA-GF");
            }
            let cells: Vec<String> = here
                .iter()
                .map(|r| match r.stopped_at {
                    Some(t) => format!("{} stopped at {t:.1} s", r.estimator),
                    None => format!("{} {:.4}", r.estimator, r.attitude_rms()),
                })
                .collect();
            detail.push(format!(
                "{:.0} % / {:.0} ms: {} (best {})",
                dropout * 100.0,
                latency * 1e3,
                cells.join(", "),
                best.estimator
            ));
        }
    }
    claims.push(Claim {
        place: "§5 (before Fig. 7)",
        claim: "the delay time causes missing measurements; GF, as a robust filter, keeps the flight stable",
        ours: format!(
            "summed roll+pitch+yaw RMS error [rad] on `step_dropout` (missing fraction / latency): {}; PIDA-GF best in {gf_wins} of {lossy} lossy conditions",
            detail.join("; ")
        ),
        verdict: verdict(
            rule::gf_best_when_lossy(gf_wins, lossy),
            "PIDA-GF is best in most lossy conditions",
            "PIDA-GF is not the best in most lossy conditions (results/dropout_sweep.md)",
        ),
    });
    // The GF's parameters: the payload flight, and the step without a payload.
    let late_mass = |s: &[Sample]| -> (f64, f64) {
        let v: Vec<f64> = s
            .iter()
            .filter(|x| x.t >= 20.0)
            .filter_map(|x| x.parameters.map(|p| p.mass))
            .collect();
        let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
        let worst = v.iter().fold(0.0_f64, |m, x| m.max((x - mean).abs()));
        (mean, worst)
    };
    let (pm, pw) = late_mass(f.payload[1]);
    let (nm, nw) = late_mass(f.step_gf_params);
    let ss = |scenario: &str, label: &str| {
        find(i.metrics, scenario, label).map(|m| m.channels[3].steady_state_error)
    };
    let (a, b) = (
        ss("step-payload", "paper+gf"),
        ss("step-payload", "paper+gf-params"),
    );
    let (c, d) = (ss("step", "paper+gf"), ss("step", "paper+gf-params"));
    let (plant, model) = f.payload_masses;
    let payload_ok = rule::payload_found(pm, plant, b, a);
    claims.push(Claim {
        place: "§4, §5 (last paragraph)",
        claim: "GF performs integrated estimation of the observed states and parameters",
        ours: format!(
            "`--estimator gf-params` (the GF with parameter individuals: mass and roll bias, fed to its model and to the controller). `step-payload` (plant {plant} kg, modelled {model} kg): mass estimate over the last 20 s {pm:.3} kg (± {pw:.3}); altitude steady-state error {} m with it, {} m with the plain GF. `step` (plant {model} kg): estimate {nm:.3} kg (± {nw:.3}, {:+.1} %); altitude steady-state error {} m, plain GF {} m",
            num(b, 3),
            num(a, 3),
            100.0 * (nm / model - 1.0),
            num(d, 3),
            num(c, 3),
        ),
        verdict: {
            // On a correctly modelled airframe the estimate must do no harm: the altitude held
            // within 0.1 m, the mass within 2 %.
            let harmless = rule::parameters_harmless(d, nm, model);
            let base = verdict(
                payload_ok,
                "the payload's mass is found within 2 % and the altitude error falls",
                "the payload's mass is not found within 2 %, or the altitude error does not fall",
            );
            if harmless {
                format!("{base}; on the correctly modelled `step` the estimate does no harm (altitude within 0.1 m, mass within 2 %)")
            } else {
                format!("{base}; but on the correctly modelled `step` the estimate wanders (mass off by more than 2 %, or the altitude by more than 0.1 m): see the `step` numbers")
            }
        },
    });
}
