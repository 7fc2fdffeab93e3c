//! # estimator: the Genetic Filter and its baselines
//!
//! Job: an `Estimator` trait (predict with the applied input, update with an optional measurement,
//! estimate, reset, snapshot), the paper's Genetic Filter (Algorithm 2) with a negative log-posterior
//! cost, and the baselines a user compares it with: linear Kalman filter, EKF, bootstrap particle
//! filter.
//!
//! May depend on: `plant`'s types and process model, pure maths crates, and an injected seeded RNG.
//! Never on zenoh, FFI or I/O.
//!
//! Status: the "none" estimator ([`PassThrough`]) is here, because the closed loop needs its slot
//! filled; the filters land with the estimator issue.
#![forbid(unsafe_code)]

use plant::state::{P, PHI, X, Z};
use plant::{Measurement, State};

/// The estimator slot's "none": the controller sees the raw measurements. A sensor group that drops
/// out keeps its last value (zero-order hold); states no sensor measures (body velocity) read 0.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PassThrough {
    last: State,
}

impl PassThrough {
    /// Starts from `initial` (what is held until the first sample of each sensor group arrives).
    pub fn new(initial: State) -> Self {
        let mut last = initial;
        for k in 0..3 {
            last.x[plant::state::U + k] = 0.0;
        }
        Self { last }
    }

    /// The "estimate" for one measurement.
    pub fn update(&mut self, m: &Measurement) -> State {
        let x = &mut self.last.x;
        if let Some(a) = m.attitude {
            x.as_mut_slice()[PHI..PHI + 3].copy_from_slice(&a);
        }
        if let Some(r) = m.rates {
            x.as_mut_slice()[P..P + 3].copy_from_slice(&r);
        }
        if let Some(p) = m.position {
            x.as_mut_slice()[X..X + 3].copy_from_slice(&p);
        }
        // Altitude is its own sensor (a barometer); it overrides the position sensor's z.
        if let Some(h) = m.altitude {
            x[Z] = -h;
        }
        self.last
    }
}
