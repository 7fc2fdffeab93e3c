//! An estimator's health: whether its normalised innovations stay in their band.
//!
//! Why: a filter that has lost the vehicle goes on producing numbers (a GF flew 592 m off in
//! altitude without a word). A consistent filter's normalised innovation squared (ν²/s per scalar
//! component) averages 1; one whose model or covariance is wrong sees it grow. The monitor keeps an
//! exponential average per component over a window, and raises the flag once the largest has
//! stayed above its limit for longer than a set time; it clears once it falls back under. The same
//! averages drive the filters' covariance inflation ([`HealthMonitor::inflate`]).

use crate::snapshot::{Reader, SnapshotError, Writer};

/// Averaging window of the normalised innovation squared, s.
pub const WINDOW: f64 = 0.2;
/// The band's upper edge for the windowed average (1 expected). Ours: a consistent filter's
/// windowed average over 0.2 s at 1 kHz (about 2,000 components) stays far below it; a filter
/// whose errors are 3× its stated σ sits at 9.
pub const LIMIT: f64 = 6.0;
/// How long the average must stay above [`LIMIT`] before the flag is raised, s.
pub const AFTER: f64 = 0.5;

/// What the monitor says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Health {
    /// Innovations in their band (or no estimator that watches them).
    #[default]
    Consistent,
    /// Innovations out of their band for longer than [`AFTER`]: the estimate is not to be trusted.
    Diverged,
}

impl Health {
    /// `consistent` or `diverged`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Consistent => "consistent",
            Self::Diverged => "diverged",
        }
    }
}

/// The most measurement components watched.
pub const MAX_COMPONENTS: usize = 16;

/// The windowed averages per measurement component and how long the largest has been out of band.
///
/// Per component, not pooled: a model error shows in one channel (a wrong mass in the altitude),
/// and pooled with nine healthy ones its excess would be diluted tenfold.
#[derive(Debug, Clone, PartialEq)]
pub struct HealthMonitor {
    h: f64,
    averages: [f64; MAX_COMPONENTS],
    seen: [bool; MAX_COMPONENTS],
    out_for: f64,
}

impl HealthMonitor {
    /// For a filter stepped at period `h`.
    pub fn new(h: f64) -> Self {
        Self {
            h,
            averages: [1.0; MAX_COMPONENTS],
            seen: [false; MAX_COMPONENTS],
            out_for: 0.0,
        }
    }

    /// The normalised innovation squared ν²/s of measurement component `i` (components beyond
    /// [`MAX_COMPONENTS`] are not watched).
    pub fn observe(&mut self, i: usize, nis: f64) {
        let Some(avg) = self.averages.get_mut(i) else {
            return;
        };
        let nis = if nis.is_finite() { nis } else { 1e12 };
        let alpha = (self.h / WINDOW).min(1.0);
        *avg = if self.seen[i] {
            *avg + alpha * (nis - *avg)
        } else {
            nis
        };
        self.seen[i] = true;
    }

    /// Ends a step's observations: the flag's clock advances while the largest average is out of
    /// band.
    pub fn end_step(&mut self) {
        if self.largest() > LIMIT {
            self.out_for += self.h;
        } else {
            self.out_for = 0.0;
        }
    }

    /// The period it was built for, s.
    pub fn period(&self) -> f64 {
        self.h
    }

    /// The largest windowed average over the components seen (1 for a consistent filter, a little
    /// more as the largest of several).
    pub fn largest(&self) -> f64 {
        self.averages
            .iter()
            .zip(&self.seen)
            .filter(|(_, s)| **s)
            .fold(0.0_f64, |m, (a, _)| m.max(*a))
    }

    /// The inflation factor `lambda` after one step: log λ integrates the excess of the largest
    /// windowed average over 1.5 (about what the largest of ten consistent channels reads), at
    /// `gain` per step and unit of excess, within [1, `max`].
    pub fn inflate(&self, lambda: f64, gain: f64, max: f64) -> f64 {
        (lambda * (gain * (self.largest() - 1.5)).exp()).clamp(1.0, max)
    }

    /// The flag.
    pub fn health(&self) -> Health {
        if self.out_for > AFTER {
            Health::Diverged
        } else {
            Health::Consistent
        }
    }

    /// Into a snapshot.
    pub fn save(&self, w: &mut Writer) {
        w.f64s(&self.averages);
        w.bools(&self.seen);
        w.f64s(&[self.out_for]);
    }

    /// From [`HealthMonitor::save`].
    pub fn load(&mut self, r: &mut Reader<'_>) -> Result<(), SnapshotError> {
        r.f64s("health averages", &mut self.averages)?;
        r.bools("health components", &mut self.seen)?;
        let mut v = [0.0; 1];
        r.f64s("health clock", &mut v)?;
        self.out_for = v[0];
        Ok(())
    }
}
