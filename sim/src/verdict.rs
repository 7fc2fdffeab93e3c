//! The verdicts of the paper's claims, as functions of the numbers a run measures. `pida paper`
//! writes its claims table with these, and a test recomputes the numbers from the run's own files
//! and checks the table says what these functions say; their thresholds are unit-tested here, so a
//! verdict cannot drift from its stated rule without a test failing.

use serde::Serialize;

/// What a claim's row says of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// Our run shows what the paper says.
    Reproduced,
    /// Our run shows otherwise.
    Refuted,
    /// No run can show it (the claim asks for what the model or the actuators cannot do).
    NotReproducible,
}

impl Verdict {
    /// The word the claims table opens its verdict cell with.
    pub fn word(self) -> &'static str {
        match self {
            Self::Reproduced => "reproduced",
            Self::Refuted => "refuted",
            Self::NotReproducible => "not reproducible",
        }
    }

    fn of(ok: bool) -> Self {
        if ok { Self::Reproduced } else { Self::Refuted }
    }
}

/// Figs. 2–3: the trimmed hover holds exactly when neither an attitude (°) nor a rate (°/s) moves
/// beyond round-off.
pub fn trim_holds(largest_attitude_deg: f64, largest_rate_deg_s: f64) -> Verdict {
    Verdict::of(largest_attitude_deg < 1e-9 && largest_rate_deg_s < 1e-9)
}

/// Figs. 4–5: the disturbance "renders the system unstable" when the uncontrolled roll leaves level
/// flight, |φ| > 10° at the end of the run.
pub fn disturbance_destabilises(end_roll_deg: f64) -> Verdict {
    Verdict::of(end_roll_deg.abs() > 10.0)
}

/// §5: the disturbance "locates the eigenvalues of A in the right half-plane". With every eigenvalue
/// of the hover Jacobian at 0 the claim is refuted (an additive disturbance does not enter A).
pub fn eigenvalues_moved(max_real_part: Option<f64>) -> Verdict {
    match max_real_part {
        Some(re) if re.abs() < 1e-9 => Verdict::Refuted,
        _ => Verdict::NotReproducible,
    }
}

/// Table 3: a step channel meets the objective's 5 % and 2 s within a tenth of each (the paper's
/// objective is a squared penalty about them, not a hard limit); when it does not and the
/// actuators' bang-bang bound exceeds 2 s, no controller could.
pub fn step_channel(
    overshoot_pct: Option<f64>,
    settling_s: Option<f64>,
    bang_bang_s: Option<f64>,
) -> Verdict {
    if overshoot_pct.is_some_and(|o| o <= 5.5) && settling_s.is_some_and(|t| t <= 2.2) {
        Verdict::Reproduced
    } else if bang_bang_s.is_some_and(|b| b > 2.0) {
        Verdict::NotReproducible
    } else {
        Verdict::Refuted
    }
}

/// Table 3 (yaw with realistic rotors): within 5 % and 2 s, strictly.
pub fn yaw_realistic(overshoot_pct: Option<f64>, settling_s: Option<f64>) -> Verdict {
    Verdict::of(settling_s.is_some_and(|t| t <= 2.0) && overshoot_pct.is_some_and(|o| o <= 5.0))
}

/// Fig. 6: SDSA converges when its best objective falls.
pub fn sdsa_converges(first_best: f64, last_best: f64) -> Verdict {
    Verdict::of(last_best < first_best)
}

/// Figs. 7–9: PIDA-GF tracks the step as PIDA does: at least as many channels settled, and its
/// largest roll/pitch steady-state error under half a degree.
pub fn gf_tracks_step(settled_gf: usize, settled: usize, steady_state_gf_deg: f64) -> Verdict {
    Verdict::of(settled_gf >= settled && steady_state_gf_deg < 0.5)
}

/// Figs. 10–11: PIDA-GF "boosts the performance" when its position RMSE is lower.
pub fn gf_spiral_closer(rmse_gf: f64, rmse: f64) -> Verdict {
    Verdict::of(rmse_gf < rmse)
}

/// Fig. 12: PIDA-GF flies smoother when both its roll and pitch jitter are lower.
pub fn gf_smoother(jitter_gf: [f64; 2], jitter: [f64; 2]) -> Verdict {
    Verdict::of(jitter_gf[0] < jitter[0] && jitter_gf[1] < jitter[1])
}

/// One flight of the missing-measurement sweep, as the ranking sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepEntry<'a> {
    /// PIDA, PIDA-GF or PIDA-EKF.
    pub estimator: &'a str,
    /// Whether the flight ended early.
    pub stopped: bool,
    /// Summed roll + pitch + yaw RMS error, rad.
    pub attitude_rms: f64,
}

/// The best flight of one sweep condition: a completed flight beats one that ended early, then the
/// lower attitude error; the first listed wins a tie.
pub fn sweep_best<'a>(entries: &[SweepEntry<'a>]) -> Option<SweepEntry<'a>> {
    entries.iter().copied().reduce(|best, e| {
        let key = |x: &SweepEntry<'_>| (x.stopped, x.attitude_rms);
        if key(&e).partial_cmp(&key(&best)) == Some(std::cmp::Ordering::Less) {
            e
        } else {
            best
        }
    })
}

/// §5 (before Fig. 7): the GF "keeps the flight stable" when it is the best in most lossy
/// conditions (strictly more than half).
pub fn gf_best_when_lossy(gf_wins: usize, lossy: usize) -> Verdict {
    Verdict::of(lossy > 0 && 2 * gf_wins > lossy)
}

/// §4: the GF's parameter estimation finds the payload when the mass estimate is within 2 % of the
/// plant's and the altitude steady-state error is lower than the plain GF's.
pub fn payload_found(
    mass_estimate: f64,
    plant_mass: f64,
    error_with: Option<f64>,
    error_plain: Option<f64>,
) -> Verdict {
    Verdict::of(
        (mass_estimate / plant_mass - 1.0).abs() < 0.02
            && error_with.zip(error_plain).is_some_and(|(a, b)| a < b),
    )
}

/// §4, on a correctly modelled airframe: the parameter estimate does no harm when the altitude
/// steady-state error is within 0.1 m and the mass within 2 % of the model's.
pub fn parameters_harmless(altitude_error: Option<f64>, mass_estimate: f64, model_mass: f64) -> bool {
    altitude_error.is_some_and(|d| d.abs() < 0.1) && (mass_estimate / model_mass - 1.0).abs() < 0.02
}

#[cfg(test)]
mod tests {
    use super::*;
    use Verdict::*;

    #[test]
    fn each_threshold_is_where_its_rule_says() {
        assert_eq!(trim_holds(0.0, 0.0), Reproduced);
        assert_eq!(trim_holds(2e-9, 0.0), Refuted);
        assert_eq!(trim_holds(0.0, 2e-9), Refuted);
        assert_eq!(disturbance_destabilises(-10.5), Reproduced);
        assert_eq!(disturbance_destabilises(9.9), Refuted);
        assert_eq!(eigenvalues_moved(Some(0.0)), Refuted);
        assert_eq!(eigenvalues_moved(Some(0.3)), NotReproducible);
        assert_eq!(eigenvalues_moved(None), NotReproducible);
        assert_eq!(step_channel(Some(5.5), Some(2.2), Some(0.5)), Reproduced);
        assert_eq!(step_channel(Some(5.6), Some(1.0), Some(0.5)), Refuted);
        assert_eq!(step_channel(Some(1.0), Some(2.3), Some(0.5)), Refuted);
        assert_eq!(step_channel(Some(1.0), None, Some(0.5)), Refuted);
        assert_eq!(step_channel(Some(1.0), Some(30.0), Some(2.1)), NotReproducible);
        assert_eq!(step_channel(None, Some(1.0), None), Refuted);
        assert_eq!(yaw_realistic(Some(5.0), Some(2.0)), Reproduced);
        assert_eq!(yaw_realistic(Some(5.1), Some(2.0)), Refuted);
        assert_eq!(yaw_realistic(Some(1.0), Some(2.1)), Refuted);
        assert_eq!(sdsa_converges(10.0, 9.0), Reproduced);
        assert_eq!(sdsa_converges(10.0, 10.0), Refuted);
        assert_eq!(gf_tracks_step(4, 4, 0.49), Reproduced);
        assert_eq!(gf_tracks_step(3, 4, 0.1), Refuted);
        assert_eq!(gf_tracks_step(4, 3, 0.5), Refuted);
        assert_eq!(gf_spiral_closer(0.1, 0.2), Reproduced);
        assert_eq!(gf_spiral_closer(0.2, 0.2), Refuted);
        assert_eq!(gf_smoother([1.0, 1.0], [2.0, 2.0]), Reproduced);
        assert_eq!(gf_smoother([1.0, 3.0], [2.0, 2.0]), Refuted);
        assert_eq!(gf_best_when_lossy(3, 5), Reproduced);
        assert_eq!(gf_best_when_lossy(2, 4), Refuted);
        assert_eq!(gf_best_when_lossy(0, 0), Refuted);
        assert_eq!(payload_found(0.915, 0.92, Some(0.01), Some(0.5)), Reproduced);
        assert_eq!(payload_found(0.896, 0.92, Some(0.01), Some(0.5)), Refuted);
        assert_eq!(payload_found(0.92, 0.92, Some(0.5), Some(0.5)), Refuted);
        assert_eq!(payload_found(0.92, 0.92, None, Some(0.5)), Refuted);
        assert!(parameters_harmless(Some(-0.09), 0.81, 0.8));
        assert!(!parameters_harmless(Some(0.11), 0.8, 0.8));
        assert!(!parameters_harmless(Some(0.0), 0.817, 0.8));
        assert!(!parameters_harmless(None, 0.8, 0.8));
    }

    #[test]
    fn the_sweep_ranks_a_completed_flight_above_a_better_one_that_stopped() {
        let e = |estimator, stopped, attitude_rms| SweepEntry {
            estimator,
            stopped,
            attitude_rms,
        };
        let best = |v: &[SweepEntry<'static>]| sweep_best(v).map(|b| b.estimator);
        assert_eq!(
            best(&[e("PIDA", false, 0.3), e("PIDA-GF", false, 0.2)]),
            Some("PIDA-GF")
        );
        assert_eq!(
            best(&[e("PIDA", false, 0.3), e("PIDA-GF", true, 0.01)]),
            Some("PIDA")
        );
        assert_eq!(
            best(&[e("PIDA", false, 0.2), e("PIDA-EKF", false, 0.2)]),
            Some("PIDA")
        );
        assert_eq!(best(&[]), None);
    }
}
