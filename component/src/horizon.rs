//! The fusion horizon of the filters that know no latency: samples fused at their stamps, the
//! estimate brought forward through the buffered thrusts (see [`Horizon`]).

use estimator::quad::{MEAS_DIM, QuadModel, to_vector};
use estimator::snapshot::{Reader, Writer};
use estimator::{Estimator, Meas};
use plant::Measurement;

use crate::RestoreError;

/// The fusion horizon of a filter that knows no latency (PF, GF, the classic EKF): the filter is
/// kept at the time of the last sample it fused, with the thrusts applied since; each sample is
/// fused at its stamp (the filter predicted up to it with the buffered thrusts), and the estimate
/// handed on is the filter's mean brought forward through the buffer by the model (the delayed
/// EKF's output predictor, for any filter). Without latency the buffer is empty after every
/// sample and this is the filter's own estimate.
#[derive(Debug, Clone)]
pub(crate) struct Horizon {
    pub(crate) model: QuadModel,
    /// Thrusts applied over the periods since the filter's step, oldest first.
    inputs: std::collections::VecDeque<[f64; 4]>,
    /// The filter's step, and the last step fused.
    at: u64,
    fused: Option<u64>,
    /// The thrust of the period before the filter's step (what a parameter window takes with it).
    pub(crate) before: [f64; 4],
    /// The present: the mean brought forward and σ grown by the process noise of the lag.
    pub(crate) now: [f64; 12],
    pub(crate) sigma: [f64; 12],
    /// Samples refused (stamp in the future, going backwards or older than the buffer).
    rejected: u64,
}

/// The most periods a sample may be late for the filters behind a [`Horizon`].
const HORIZON: usize = 256;

impl Horizon {
    pub(crate) fn new(model: QuadModel) -> Self {
        Self {
            model,
            inputs: std::collections::VecDeque::with_capacity(HORIZON + 1),
            at: 0,
            fused: None,
            before: [0.0; 4],
            now: [0.0; 12],
            sigma: [0.0; 12],
            rejected: 0,
        }
    }

    /// Step `k` of filter `f`: the thrust in, the sample fused at its stamp, the present brought
    /// forward. Returns whether a sample was fused (then `z`, `present` hold it).
    pub(crate) fn step(
        &mut self,
        f: &mut dyn Estimator,
        k: u64,
        u: &[f64; 4],
        m: &Measurement,
        z: &mut [f64; MEAS_DIM],
        present: &mut [bool; MEAS_DIM],
    ) -> bool {
        use estimator::model::Model;
        if k > 0 {
            self.inputs.push_back(*u);
        }
        let h = self.model.period();
        let at = m
            .any()
            .then(|| m.taken.map_or(Some(k), |t| stamp_step(t, h, k)))
            .flatten();
        let fused = match at {
            Some(j) if j >= self.at && self.fused.is_none_or(|f| j > f) && (k - j) as usize <= HORIZON => {
                while self.at < j {
                    let v = self.inputs.pop_front().unwrap_or(*u);
                    f.predict(&v);
                    self.before = v;
                    self.at += 1;
                }
                to_vector(m, z, present);
                f.update(Some(Meas { z, present }));
                self.fused = Some(j);
                true
            }
            Some(_) => {
                self.rejected += 1;
                false
            }
            None => {
                if m.any() {
                    self.rejected += 1;
                }
                false
            }
        };
        while self.inputs.len() > HORIZON {
            let v = self.inputs.pop_front().unwrap_or(*u);
            f.predict(&v);
            self.before = v;
            self.at += 1;
        }
        self.now.copy_from_slice(f.estimate());
        for (i, v) in self.inputs.iter().enumerate() {
            self.model.propagate(self.at + i as u64 + 1, &mut self.now, v);
        }
        f.spread_into(&mut self.sigma);
        let lag = self.inputs.len() as f64;
        for (s, q) in self.sigma.iter_mut().zip(self.model.q_std()) {
            *s = (*s * *s + lag * q * q).sqrt();
        }
        fused
    }

    pub(crate) fn save(&self, w: &mut Writer) {
        use estimator::model::Model;
        w.u64(self.at);
        w.u64(self.fused.map_or(0, |f| f + 1));
        w.f64s(&self.before);
        w.f64s(&self.now);
        w.f64s(&self.sigma);
        w.u64(self.rejected);
        w.u64(self.inputs.len() as u64);
        for u in &self.inputs {
            w.f64s(u);
        }
        self.model.save(w);
    }

    pub(crate) fn load(&mut self, r: &mut Reader<'_>) -> Result<(), RestoreError> {
        use estimator::model::Model;
        self.at = r.u64()?;
        self.fused = r.u64()?.checked_sub(1);
        r.f64s("horizon thrust", &mut self.before)?;
        r.f64s("horizon estimate", &mut self.now)?;
        r.f64s("horizon sigma", &mut self.sigma)?;
        self.rejected = r.u64()?;
        let n = r.u64()? as usize;
        if n > HORIZON + 1 {
            return Err(RestoreError::Mismatch(format!(
                "{n} buffered thrusts, at most {}",
                HORIZON + 1
            )));
        }
        self.inputs.clear();
        for _ in 0..n {
            let mut u = [0.0; 4];
            r.f64s("buffered thrust", &mut u)?;
            self.inputs.push_back(u);
        }
        self.model.load(r)?;
        Ok(())
    }
}

/// The step a sample stamped `taken` was taken at, if it is not after step `k` (period `h`).
fn stamp_step(taken: f64, h: f64, k: u64) -> Option<u64> {
    let j = (taken / h).round();
    (taken.is_finite() && j <= k as f64).then_some(j.max(0.0) as u64)
}
