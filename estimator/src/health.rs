//! An estimator's health: whether its normalised innovations stay in their band.
//!
//! Why: a filter that has lost the vehicle goes on producing numbers (a GF flew 592 m off in
//! altitude without a word). A consistent filter's normalised innovation squared (ν²/s per scalar
//! component) averages 1; one whose model or covariance is wrong sees it grow. The monitor keeps an
//! exponential average of the per-step mean over a window, and raises the flag once the average has
//! stayed above its limit for longer than a set time; it clears once the average falls back under.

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

/// The windowed average and how long it has been out of band.
#[derive(Debug, Clone, PartialEq)]
pub struct HealthMonitor {
    h: f64,
    average: f64,
    out_for: f64,
    seen: bool,
}

impl HealthMonitor {
    /// For a filter stepped at period `h`.
    pub fn new(h: f64) -> Self {
        Self {
            h,
            average: 1.0,
            out_for: 0.0,
            seen: false,
        }
    }

    /// One update's mean normalised innovation squared over its components.
    pub fn observe(&mut self, nis: f64) {
        let nis = if nis.is_finite() { nis } else { 1e12 };
        let alpha = (self.h / WINDOW).min(1.0);
        self.average = if self.seen {
            self.average + alpha * (nis - self.average)
        } else {
            nis
        };
        self.seen = true;
        if self.average > LIMIT {
            self.out_for += self.h;
        } else {
            self.out_for = 0.0;
        }
    }

    /// The period it was built for, s.
    pub fn period(&self) -> f64 {
        self.h
    }

    /// The windowed average (1 for a consistent filter).
    pub fn average(&self) -> f64 {
        self.average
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
        w.f64s(&[self.average, self.out_for, if self.seen { 1.0 } else { 0.0 }]);
    }

    /// From [`HealthMonitor::save`].
    pub fn load(&mut self, r: &mut Reader<'_>) -> Result<(), SnapshotError> {
        let mut v = [0.0; 3];
        r.f64s("health", &mut v)?;
        self.average = v[0];
        self.out_for = v[1];
        self.seen = v[2] == 1.0;
        Ok(())
    }
}
