//! The sensor model's missing measurements and latency against their definitions: the long-run
//! missing fraction and mean burst length of the two-state chain (within 3σ of their sampling
//! error), and a latency that delivers exactly the sample taken n periods earlier.

use plant::{Measurement, Params, Plant, State, hover_trim};

/// Runs of consecutive missing samples of one group: (missing fraction, number of bursts, mean
/// burst length, sample variance of the burst lengths).
fn bursts(flags: &[bool]) -> (f64, usize, f64, f64) {
    let mut lengths = Vec::new();
    let mut run = 0usize;
    for &missing in flags {
        if missing {
            run += 1;
        } else if run > 0 {
            lengths.push(run as f64);
            run = 0;
        }
    }
    if run > 0 {
        lengths.push(run as f64);
    }
    let fraction = flags.iter().filter(|m| **m).count() as f64 / flags.len() as f64;
    let n = lengths.len() as f64;
    let mean = lengths.iter().sum::<f64>() / n;
    let var = lengths.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (fraction, lengths.len(), mean, var)
}

#[test]
fn dropout_fraction_and_mean_burst_length_are_the_configured_ones() {
    let n = 200_000;
    // (missing fraction p, mean burst length L); the third is the independent-draws case
    // L = 1 / (1 - p).
    for (case, (p, l)) in [(0.1, 1.0), (0.3, 4.0), (0.3, 1.0 / 0.7), (0.6, 5.0)]
        .into_iter()
        .enumerate()
    {
        let mut params = Params::noise_free();
        params.dropout_burst_length = l;
        // Different fractions per group: each group follows its own setting.
        params.dropout_attitude = p;
        params.dropout_rates = p / 2.0;
        params.dropout_altitude = 0.0;
        params.dropout_position = p;
        let mut plant =
            Plant::new(params, State::hover(0.0, 0.0, 50.0, 0.0), 7 + case as u64).expect("valid parameters");
        let mut flags = [vec![], vec![], vec![], vec![]];
        for _ in 0..n {
            let v = plant.measure().validity();
            for g in 0..4 {
                flags[g].push(!v[g]);
            }
        }
        for (g, want) in [(0, p), (1, p / 2.0), (3, p)] {
            let (fraction, count, mean, var) = bursts(&flags[g]);
            // The chain's second eigenvalue ρ = 1 - 1/L - a makes samples correlated: the variance
            // of a time average of N samples is p(1-p)/N · (1+ρ)/(1-ρ).
            let a = want / (l * (1.0 - want));
            let rho = 1.0 - 1.0 / l - a;
            let sigma_f = (want * (1.0 - want) / n as f64 * (1.0 + rho) / (1.0 - rho)).sqrt();
            assert!(
                (fraction - want).abs() < 3.0 * sigma_f + 1e-9,
                "case {case} group {g}: missing fraction {fraction}, configured {want} (3σ = {})",
                3.0 * sigma_f
            );
            // Burst lengths are geometric with mean L and variance L(L-1).
            let sigma_l = (l * (l - 1.0) / count as f64).sqrt();
            assert!(
                (mean - l).abs() < 3.0 * sigma_l + 1e-9,
                "case {case} group {g}: mean burst {mean} over {count} bursts, configured {l} (3σ = {})",
                3.0 * sigma_l
            );
            assert!(
                (var - l * (l - 1.0)).abs() < 0.2 * l * l,
                "case {case} group {g}: burst length variance {var}, geometric {}",
                l * (l - 1.0)
            );
        }
        assert!(
            flags[2].iter().all(|m| !m),
            "case {case}: a group set to 0 never drops"
        );
    }
}

#[test]
fn independent_draws_are_the_case_l_equals_one_over_one_minus_p() {
    // With L = 1/(1-p), whether a sample is missing does not depend on the one before.
    let p = 0.3;
    let mut params = Params::noise_free();
    params.set_dropout(p);
    params.dropout_burst_length = 1.0 / (1.0 - p);
    let mut plant = Plant::new(params, State::hover(0.0, 0.0, 50.0, 0.0), 3).expect("valid");
    let flags: Vec<bool> = (0..200_000).map(|_| plant.measure().attitude.is_none()).collect();
    let after_missing: Vec<bool> = flags.windows(2).filter(|w| w[0]).map(|w| w[1]).collect();
    let conditional = after_missing.iter().filter(|m| **m).count() as f64 / after_missing.len() as f64;
    let sigma = (p * (1.0 - p) / after_missing.len() as f64).sqrt();
    assert!(
        (conditional - p).abs() < 3.0 * sigma,
        "P(missing | previous missing) = {conditional}, independent draws give {p}"
    );
}

#[test]
fn a_latency_of_n_periods_delivers_the_true_state_of_n_periods_earlier() {
    for n in [1u32, 5, 20] {
        let params = Params {
            latency_periods: n,
            ..Params::noise_free()
        };
        let mut plant = Plant::new(params.clone(), State::hover(0.0, 0.0, 50.0, 0.0), 1).expect("valid");
        let trim = hover_trim(&params);
        let mut truth = Vec::new();
        let mut times = Vec::new();
        for k in 0..300u32 {
            truth.push(*plant.state());
            times.push(plant.time());
            let m = plant.measure();
            if k < n {
                assert_eq!(m.validity(), [false; 4], "n = {n}, call {k}: nothing arrived yet");
                assert_eq!(m.taken, None, "n = {n}, call {k}: nothing arrived, no stamp");
            } else {
                // Noise-free: exactly what the sensors read n calls ago, bit for bit, stamped with
                // the time it was taken then (the latency delays the arrival, not the stamp).
                let j = (k - n) as usize;
                let want = Measurement::noiseless(&truth[j]).taken_at(Some(times[j]));
                assert_eq!(m, want, "n = {n}, call {k}");
                assert!(
                    (m.taken.unwrap() - f64::from(k - n) * 1e-3).abs() < 1e-12,
                    "n = {n}, call {k}"
                );
                assert_ne!(
                    m,
                    Measurement::noiseless(plant.state()),
                    "n = {n}, call {k}: the plant moves, so a delayed sample differs from now"
                );
            }
            // A roll command so that the state changes every step.
            let u = [trim[0] + 0.05, trim[1] - 0.05, trim[2] - 0.05, trim[3] + 0.05];
            plant.step(u, 1e-3).expect("step");
        }
    }
}

#[test]
fn dropout_and_latency_settings_do_not_change_the_noise_draws() {
    // The same number of draws whatever the settings: the noise of the k-th sample is the same with
    // and without dropout, so experiments that sweep dropout share their random numbers.
    let base = Params::default().without_disturbance();
    let mut with = base.clone();
    with.set_dropout(0.3);
    with.dropout_burst_length = 3.0;
    let s = State::hover(0.0, 0.0, 50.0, 0.0);
    let (mut a, mut b) = (
        Plant::new(base, s, 11).expect("valid"),
        Plant::new(with, s, 11).expect("valid"),
    );
    let mut compared = 0;
    for _ in 0..5_000 {
        let (ma, mb) = (a.measure(), b.measure());
        if let (Some(x), Some(y)) = (ma.altitude, mb.altitude) {
            assert_eq!(x.to_bits(), y.to_bits());
            compared += 1;
        }
    }
    assert!(compared > 3_000, "{compared} samples compared");
}
