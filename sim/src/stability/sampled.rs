//! The sampled closed loop of any controller of the line-up, linearised by central differences over
//! the plant's states and the controller's snapshot.

use super::*;

/// The sampled closed loop of any controller, linearised numerically: the state is the plant's 12
/// states and every number of the controller's memory (its snapshot), the map is one control period
/// (measure without noise → control → hold the thrust over h → RK4), and the Jacobian is taken by
/// central differences. Why numeric: the cascade and SE(3) laws have shaping, limits and rotations
/// that an analytic linearisation would have to repeat by hand; the discrete map is what flies.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SampledLoop {
    /// The controller's name.
    pub controller: String,
    /// States analysed: the 12 plant states and the controller memory that reaches them.
    pub dimension: usize,
    /// Numbers of the controller's memory left out because they never reach the plant.
    pub dropped: usize,
    /// Largest |z| of the one-period map (< 1: asymptotically stable).
    pub spectral_radius: f64,
    /// Every eigenvalue z, mapped to s = ln(z)/h, sorted by real part (rightmost first).
    pub poles: Vec<Pole>,
    /// The step of the central differences, relative.
    pub epsilon: f64,
}

/// Every number in a JSON value, in document order.
fn numbers(v: &serde_json::Value, out: &mut Vec<f64>) {
    match v {
        serde_json::Value::Number(n) => out.push(n.as_f64().unwrap_or(0.0)),
        serde_json::Value::Array(a) => a.iter().for_each(|x| numbers(x, out)),
        serde_json::Value::Object(o) => o.values().for_each(|x| numbers(x, out)),
        _ => {}
    }
}

/// `v` with its numbers replaced, in document order, by `x`.
fn set_numbers(v: &mut serde_json::Value, x: &mut impl Iterator<Item = f64>) {
    match v {
        serde_json::Value::Number(n) => {
            if let Some(f) = x.next().and_then(serde_json::Number::from_f64) {
                *n = f;
            }
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(|e| set_numbers(e, x)),
        serde_json::Value::Object(o) => o.values_mut().for_each(|e| set_numbers(e, x)),
        _ => {}
    }
}

/// Linearises the sampled closed loop of `gains` about `at` (a hover point: the setpoint holds its
/// position, altitude and heading) with period `h`.
pub fn sampled_loop(
    params: &Params,
    gains: &controller::ControllerGains,
    at: &State,
    h: f64,
) -> Result<SampledLoop, StabilityError> {
    use controller::{FlightController, FlightState, Setpoint};
    params
        .validate()
        .map_err(|e| StabilityError::Invalid(e.to_string()))?;
    let setpoint = Setpoint {
        attitude: [0.0, 0.0, at.x[PSI]],
        altitude: at.altitude(),
        position: Some([at.x[X], at.x[Y]]),
        acceleration: Some([0.0; 2]),
        velocity: Some([0.0; 3]),
    };
    // Full-state estimate: the linearisation is about the perfectly measured loop.
    let mut law = FlightController::new(gains, params, true);
    // Settle the memory at the point first (filters started, observers on the point).
    for _ in 0..5000 {
        law.step(&setpoint, at, h);
    }
    let memory = serde_json::to_value(law.snapshot()).map_err(|e| StabilityError::Invalid(e.to_string()))?;
    let mut c0 = Vec::new();
    numbers(&memory, &mut c0);
    let n = 12 + c0.len();
    let step = |z: &[f64]| -> Vec<f64> {
        let mut x = *at;
        for (xi, zi) in x.x.iter_mut().zip(z) {
            *xi = *zi;
        }
        let mut mem = memory.clone();
        set_numbers(&mut mem, &mut z[12..].iter().copied());
        let mut law = law.clone();
        if let Ok(s) = serde_json::from_value::<FlightState>(mem) {
            let _ = law.restore(&s);
        }
        let cmd = law.step(&setpoint, &x, h);
        let f = plant::saturate(params, &cmd.thrust);
        let sub = (h / params.max_internal_step).ceil().max(1.0);
        let mut xv = x.x;
        for _ in 0..sub as usize {
            xv = plant::rk4_step(params, &xv, &f, 0.0, h / sub);
        }
        let mut out: Vec<f64> = xv.iter().copied().collect();
        let mut after = Vec::new();
        numbers(
            &serde_json::to_value(law.snapshot()).unwrap_or_default(),
            &mut after,
        );
        out.extend(after);
        out
    };
    let mut z0: Vec<f64> = at.x.iter().copied().collect();
    z0.extend(&c0);
    let eps = 1e-6;
    let mut a = DMatrix::zeros(n, n);
    for j in 0..n {
        let d = eps * z0[j].abs().max(1e-3);
        let (mut zp, mut zm) = (z0.clone(), z0.clone());
        zp[j] += d;
        zm[j] -= d;
        let (fp, fm) = (step(&zp), step(&zm));
        for i in 0..n.min(fp.len()).min(fm.len()) {
            a[(i, j)] = (fp[i] - fm[i]) / (2.0 * d);
        }
    }
    // Memory that never reaches the plant (an observer the law does not read, the integral of a
    // zero-gain term) has eigenvalue 1 of its own and no effect on the flight: keep only the
    // states that influence the plant's, directly or through other kept states. The dropped block
    // does not feed the kept one, so the kept block's eigenvalues are the flight's.
    let mut keep: Vec<bool> = (0..n).map(|i| i < 12).collect();
    loop {
        let mut changed = false;
        for j in 12..n {
            if !keep[j] && (0..n).any(|i| keep[i] && a[(i, j)] != 0.0) {
                keep[j] = true;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    let idx: Vec<usize> = (0..n).filter(|&i| keep[i]).collect();
    let a = DMatrix::from_fn(idx.len(), idx.len(), |r, c| a[(idx[r], idx[c])]);
    let dropped = n - idx.len();
    let n = idx.len();
    let z = a.complex_eigenvalues();
    let spectral_radius = z.iter().map(|l| l.norm()).fold(0.0_f64, f64::max);
    let mut poles: Vec<Pole> = z
        .iter()
        .map(|l| {
            let s = l.ln() / h;
            Pole::at(s.re, s.im)
        })
        .collect();
    poles.sort_by(|a, b| b.re.total_cmp(&a.re));
    Ok(SampledLoop {
        controller: gains.kind().name().to_owned(),
        dimension: n,
        dropped,
        spectral_radius,
        poles,
        epsilon: eps,
    })
}
