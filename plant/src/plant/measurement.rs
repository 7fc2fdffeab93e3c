//! One sensor sample and its flat layout (the FMU's `meas.*`).

use serde::{Deserialize, Serialize};

use crate::state::State;

/// One sample of every sensor; `None` where the sensor group dropped out.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// Measured Euler angles (φ, θ, ψ), rad.
    pub attitude: Option<[f64; 3]>,
    /// Measured body rates (p, q, r), rad/s.
    pub rates: Option<[f64; 3]>,
    /// Measured altitude h, m.
    pub altitude: Option<f64>,
    /// Measured NED position (x, y, z), m.
    pub position: Option<[f64; 3]>,
    /// When the sample was taken, s (simulation time): a latency delays the sample's arrival, not
    /// its stamp, so a filter can fuse it at its own time. `None` where no sample arrived, or where
    /// the source does not say (a host that reads an FMU without the stamp output).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub taken: Option<f64>,
}

/// The sensor outputs in one flat order, as the FMU publishes them (`meas.*`) and hosts read them:
/// φ, θ, ψ, p, q, r, altitude, x, y, z; the validity flags in the order attitude, rates, altitude,
/// position. One place for that layout.
impl Measurement {
    /// Number of flat sensor values.
    pub const FLAT: usize = 10;

    /// What a noiseless, complete sample of `state` reads.
    pub fn noiseless(state: &State) -> Self {
        let x = &state.x;
        Self {
            attitude: Some([x[6], x[7], x[8]]),
            rates: Some([x[9], x[10], x[11]]),
            altitude: Some(-x[2]),
            position: Some([x[0], x[1], x[2]]),
            taken: None,
        }
    }

    /// The same sample stamped with the time it was taken.
    pub fn taken_at(mut self, taken: Option<f64>) -> Self {
        self.taken = taken;
        self
    }

    /// Whether any sensor group delivered.
    pub fn any(&self) -> bool {
        self.validity().iter().any(|v| *v)
    }

    /// Which groups delivered: attitude, rates, altitude, position.
    pub fn validity(&self) -> [bool; 4] {
        [
            self.attitude.is_some(),
            self.rates.is_some(),
            self.altitude.is_some(),
            self.position.is_some(),
        ]
    }

    /// Writes the groups that delivered into `flat`; a missing group keeps its earlier values (the
    /// FMU holds the last reading of a sensor that dropped out).
    pub fn store_into(&self, flat: &mut [f64; Self::FLAT]) {
        if let Some(a) = self.attitude {
            flat[0..3].copy_from_slice(&a);
        }
        if let Some(r) = self.rates {
            flat[3..6].copy_from_slice(&r);
        }
        if let Some(h) = self.altitude {
            flat[6] = h;
        }
        if let Some(p) = self.position {
            flat[7..10].copy_from_slice(&p);
        }
    }

    /// The sample from flat values and validity flags (a group whose flag is false is missing).
    pub fn from_flat(flat: &[f64], valid: [bool; 4]) -> Self {
        let three = |i: usize| [flat[i], flat[i + 1], flat[i + 2]];
        Self {
            attitude: valid[0].then(|| three(0)),
            rates: valid[1].then(|| three(3)),
            altitude: valid[2].then_some(flat[6]),
            position: valid[3].then(|| three(7)),
            taken: None,
        }
    }
}
