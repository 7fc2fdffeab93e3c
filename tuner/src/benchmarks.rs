//! Standard test functions on boxes, for the optimiser tests and `pida bench tuners`.

use crate::sdsa::Objective;

/// A named test function in `n` dimensions on a symmetric box.
#[derive(Debug, Clone, Copy)]
pub struct TestFunction {
    /// Which one.
    pub kind: Kind,
    /// Dimensions.
    pub n: usize,
}

/// The functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Σ x², minimum 0 at 0, box ±5.12.
    Sphere,
    /// Σ 100 (x_{i+1} − x_i²)² + (1 − x_i)², minimum 0 at 1, box ±5.
    Rosenbrock,
    /// 10 n + Σ x² − 10 cos 2πx, minimum 0 at 0, box ±5.12.
    Rastrigin,
    /// Ackley's function, minimum 0 at 0, box ±32.768.
    Ackley,
}

impl Kind {
    /// All four.
    pub const ALL: [Kind; 4] = [Kind::Sphere, Kind::Rosenbrock, Kind::Rastrigin, Kind::Ackley];
    /// Name.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Sphere => "sphere",
            Kind::Rosenbrock => "rosenbrock",
            Kind::Rastrigin => "rastrigin",
            Kind::Ackley => "ackley",
        }
    }
    fn half_width(self) -> f64 {
        match self {
            Kind::Sphere | Kind::Rastrigin => 5.12,
            Kind::Rosenbrock => 5.0,
            Kind::Ackley => 32.768,
        }
    }
}

impl TestFunction {
    /// The value at x.
    pub fn value(&self, x: &[f64]) -> f64 {
        use std::f64::consts::{E, PI};
        match self.kind {
            Kind::Sphere => x.iter().map(|v| v * v).sum(),
            Kind::Rosenbrock => x
                .windows(2)
                .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
                .sum(),
            Kind::Rastrigin => {
                10.0 * x.len() as f64 + x.iter().map(|v| v * v - 10.0 * (2.0 * PI * v).cos()).sum::<f64>()
            }
            Kind::Ackley => {
                let n = x.len() as f64;
                let s2 = x.iter().map(|v| v * v).sum::<f64>() / n;
                let sc = x.iter().map(|v| (2.0 * PI * v).cos()).sum::<f64>() / n;
                // Clamp the rounding below zero at the optimum.
                (-20.0 * (-0.2 * s2.sqrt()).exp() - sc.exp() + 20.0 + E).max(0.0)
            }
        }
    }
}

impl Objective for TestFunction {
    fn dim(&self) -> usize {
        self.n
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let h = self.kind.half_width();
        (vec![-h; self.n], vec![h; self.n])
    }
    fn eval(&self, x: &[f64], _seed: u64) -> f64 {
        self.value(x)
    }
}
