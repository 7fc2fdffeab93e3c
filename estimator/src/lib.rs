//! # estimator: the Genetic Filter and its baselines
//!
//! Job: one [`Estimator`] trait (predict with the applied input, update with an optional
//! measurement, estimate, spread, reset; `Clone` is the snapshot), generic over a [`Model`] so the same
//! filters run on the quadcopter ([`quad`]) and on standard benchmarks ([`model::Ungm`],
//! [`model::Linear`]): the paper's Genetic Filter ([`Genetic`]), and the baselines a user compares it
//! with, the Kalman filter (linear KF / EKF, [`Kalman`]) and the bootstrap particle filter
//! ([`Particle`]). Plus [`PassThrough`], the "none" slot.
//!
//! May depend on: `plant`'s types and process model, nalgebra, and rand with an injected seed.
//! Never on zenoh, FFI or I/O.
#![forbid(unsafe_code)]

pub mod bench;
pub mod ekf;
mod filters;
pub mod gf;
pub mod health;
pub mod model;
pub mod parameters;
mod particle;
pub mod quad;
pub mod snapshot;

pub use ekf::{DelayedEkf, EkfConfig, SampleError};
pub use filters::{Estimator, Genetic, GfConfig, Kalman};
pub use gf::{GeneticConfig, GeneticFilter, Regeneration, Seed};
pub use health::{Health, HealthMonitor};
pub use model::{Meas, Model};
pub use particle::{PF_KERNEL, Particle};
pub use snapshot::SnapshotError;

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

    /// The held values as bytes (see [`snapshot`]).
    pub fn snapshot(&self) -> Vec<u8> {
        let mut w = snapshot::Writer::new("none");
        w.f64s(self.last.x.as_slice());
        w.finish()
    }

    /// Restores [`PassThrough::snapshot`].
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let mut r = snapshot::Reader::new(bytes, "none")?;
        r.f64s("held", self.last.x.as_mut_slice())?;
        r.finish()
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
