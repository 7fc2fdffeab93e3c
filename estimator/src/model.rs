//! Process and measurement models the filters run on.

/// A discrete-time model x_k = f(x_{k−1}, u, k) + w, z_k = h(x_k) + v, with diagonal Q and R.
pub trait Model {
    /// Number of states.
    fn state_dim(&self) -> usize;
    /// Number of measurement components.
    fn meas_dim(&self) -> usize;
    /// x ← f(x, u, k), noise-free.
    fn propagate(&self, k: u64, x: &mut [f64], u: &[f64]);
    /// z ← h(x), noise-free.
    fn measure(&self, x: &[f64], z: &mut [f64]);
    /// Standard deviation of the process noise of each state per step.
    fn q_std(&self) -> &[f64];
    /// Standard deviation of each measurement component.
    fn r_std(&self) -> &[f64];
    /// Writes what the model learns while it runs (none for a fixed model) into a filter's snapshot.
    fn save(&self, _w: &mut crate::snapshot::Writer) {}
    /// Reads what [`Model::save`] wrote.
    fn load(&mut self, _r: &mut crate::snapshot::Reader<'_>) -> Result<(), crate::snapshot::SnapshotError> {
        Ok(())
    }
}

/// One measurement: values and which components are present (a dropped sensor is `false`).
#[derive(Debug, Clone, Copy)]
pub struct Meas<'a> {
    /// Values (ignored where `present` is false).
    pub z: &'a [f64],
    /// Which components were measured.
    pub present: &'a [bool],
}

/// The univariate nonstationary growth model (UNGM), the standard nonlinear filtering benchmark:
/// x_k = 0.5 x + 25 x / (1 + x²) + 8 cos(1.2 k) + w, z = x² / 20 + v, Q = 10, R = 1.
#[derive(Debug, Clone)]
pub struct Ungm {
    q: [f64; 1],
    r: [f64; 1],
}

impl Default for Ungm {
    fn default() -> Self {
        Self {
            q: [10f64.sqrt()],
            r: [1.0],
        }
    }
}

impl Model for Ungm {
    fn state_dim(&self) -> usize {
        1
    }
    fn meas_dim(&self) -> usize {
        1
    }
    fn propagate(&self, k: u64, x: &mut [f64], _u: &[f64]) {
        let v = x[0];
        x[0] = 0.5 * v + 25.0 * v / (1.0 + v * v) + 8.0 * (1.2 * k as f64).cos();
    }
    fn measure(&self, x: &[f64], z: &mut [f64]) {
        z[0] = x[0] * x[0] / 20.0;
    }
    fn q_std(&self) -> &[f64] {
        &self.q
    }
    fn r_std(&self) -> &[f64] {
        &self.r
    }
}

/// A linear model x_k = F x + w, z = H x + v (for the Kalman filter and the tests).
#[derive(Debug, Clone)]
pub struct Linear {
    /// State transition, row-major n×n.
    pub f: Vec<f64>,
    /// Measurement matrix, row-major m×n.
    pub h: Vec<f64>,
    /// Process noise std per state.
    pub q: Vec<f64>,
    /// Measurement noise std per component.
    pub r: Vec<f64>,
}

impl Model for Linear {
    fn state_dim(&self) -> usize {
        self.q.len()
    }
    fn meas_dim(&self) -> usize {
        self.r.len()
    }
    fn propagate(&self, _k: u64, x: &mut [f64], _u: &[f64]) {
        let n = x.len();
        let old: Vec<f64> = x.to_vec();
        for (i, xi) in x.iter_mut().enumerate() {
            *xi = (0..n).map(|j| self.f[i * n + j] * old[j]).sum();
        }
    }
    fn measure(&self, x: &[f64], z: &mut [f64]) {
        let n = x.len();
        for (i, zi) in z.iter_mut().enumerate() {
            *zi = (0..n).map(|j| self.h[i * n + j] * x[j]).sum();
        }
    }
    fn q_std(&self) -> &[f64] {
        &self.q
    }
    fn r_std(&self) -> &[f64] {
        &self.r
    }
}
