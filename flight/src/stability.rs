//! `pida stability`: tables and JSON of the linear analysis.

use std::fmt::Write as _;
use std::path::Path;

use crate::{Context, Result};
use controller::ControllerGains;
use plant::{Params, State};
use sim::stability::{NoCertificate, Pole, analyse};

fn state_at(at: &str) -> Result<State> {
    if at == "hover" {
        return Ok(State::hover(0.0, 0.0, 50.0, 0.0));
    }
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct File {
        initial: scenario::Initial,
    }
    let text = std::fs::read_to_string(at).with_context(|| format!("reading {at}"))?;
    let f: File = toml::from_str(&text).with_context(|| format!("{at}: expected an [initial] table"))?;
    let s = f.initial.to_state();
    crate::ensure!(s.is_finite(), "{at}: the state is not finite");
    Ok(s)
}

fn pole_rows(s: &mut String, poles: &[Pole]) {
    s.push_str("| re [1/s] | im [rad/s] | damping | natural frequency [rad/s] |\n|---|---|---|---|\n");
    for p in poles {
        let _ = writeln!(
            s,
            "| {:.6e} | {:.6e} | {:.4} | {:.6e} |",
            p.re, p.im, p.damping, p.natural_frequency
        );
    }
}

/// What `stability.json` holds, as a value (the Python package's `pida.stability`): for PIDA the
/// continuous analysis with the sampled loop under `sampled`, for the other laws the sampled loop.
/// `at` is `hover` or a file with an `[initial]` table; `state` overrides it.
pub fn analysis(gains: &ControllerGains, at: &str, state: Option<State>) -> Result<serde_json::Value> {
    let params = Params::default();
    let state = match state {
        Some(s) => s,
        None => state_at(at)?,
    };
    let sampled = sim::stability::sampled_loop(&params, gains, &state, 1e-3)?;
    let v = match gains {
        ControllerGains::Pida(g) => {
            let r = analyse(&params, g, &state)?;
            let mut v = serde_json::to_value(&r)?;
            if let Some(o) = v.as_object_mut() {
                o.insert("sampled".into(), serde_json::to_value(&sampled)?);
            }
            v
        }
        _ => serde_json::to_value(&sampled)?,
    };
    Ok(v)
}

/// Runs the analysis, prints the tables and writes `<out>/stability.json`.
pub fn run(gains: &ControllerGains, at: &str, out: &Path) -> Result<()> {
    let params = Params::default();
    let state = state_at(at)?;
    let pida = match gains {
        ControllerGains::Pida(g) => g,
        other => return run_sampled(other, &params, &state, at, out),
    };
    let sampled = sim::stability::sampled_loop(&params, gains, &state, 1e-3)?;
    let gains = pida;
    let r = analyse(&params, gains, &state)?;
    let mut s = String::new();
    let _ = writeln!(s, "# Stability at {at}\n");
    if r.equilibrium_residual > 1e-9 {
        let _ = writeln!(
            s,
            "Note: this point is not an equilibrium (|f| = {:.3e}); the eigenvalues describe the local linearisation only.\n",
            r.equilibrium_residual
        );
    }
    for n in &r.notes {
        let _ = writeln!(s, "Note: {n}.");
    }
    let _ = writeln!(
        s,
        "\n## Closed loop ({} states): {}\n",
        r.states.len(),
        if r.closed_loop_stable {
            "stable (every eigenvalue in the left half-plane)"
        } else {
            "UNSTABLE"
        }
    );
    pole_rows(&mut s, &r.closed_loop_poles);
    s.push_str("\n## Lyapunov certificate, closed loop (A^T P + P A = -I)\n\n");
    match &r.certificate {
        Ok(c) if c.positive_definite => {
            let _ = writeln!(
                s,
                "P is symmetric positive definite: eigenvalues in [{:.4e}, {:.4e}], condition number {:.3e}, backward error {:.3e}, asymmetry {:.3e}.",
                c.eigen_range.0, c.eigen_range.1, c.condition, c.relative_residual, c.asymmetry
            );
        }
        Ok(c) => {
            let _ = writeln!(s, "P is NOT positive definite (eigenvalues in [{:.4e}, {:.4e}]): no Lyapunov certificate; the closed loop is not asymptotically stable.", c.eigen_range.0, c.eigen_range.1);
        }
        Err(NoCertificate::Singular) => s.push_str("The Lyapunov operator is singular (two eigenvalues sum to zero): no unique solution, no certificate.\n"),
    }
    s.push_str("\n## Open loop (the plant alone at hover trim)\n\n");
    pole_rows(&mut s, &r.open_loop_poles);
    if let Err(NoCertificate::Singular) = r.open_loop_certificate {
        s.push_str("\nEvery open-loop eigenvalue is 0, so A^T P + P A = -Q has no solution at all, let alone a positive definite one: the Lyapunov argument only applies to the closed loop.\n");
    }
    s.push_str("\n## Margins (each channel alone at hover, loop broken at the actuator)\n\n| channel | gain crossovers: phase margin | with the 1 ms sample-and-hold | phase crossovers: gain margin |\n|---|---|---|---|\n");
    for m in &r.margins {
        let pm: Vec<String> = m
            .phase_margins
            .iter()
            .map(|(w, p)| format!("{p:.1}° at {w:.3} rad/s"))
            .collect();
        let gm: Vec<String> = m
            .gain_margins
            .iter()
            .map(|(w, g)| format!("{g:.1} dB at {w:.4} rad/s"))
            .collect();
        let pz: Vec<String> = m
            .phase_margins_with_zoh
            .iter()
            .map(|(_, p)| format!("{p:.1}°"))
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            m.channel,
            pm.join(", "),
            pz.join(", "),
            gm.join(", ")
        );
    }
    s.push_str("\n(A negative gain margin at a low-frequency phase crossover means the loop goes unstable if its gain falls by that much: the conditionally stable low end of a PIDA around a double integrator.)\n");
    let _ = writeln!(
        s,
        "\n## The law sampled at h = 1 ms (the one-period map, {} states)\n\nSpectral radius {:.9}: {}. Fastest poles, s = ln(z)/h:\n",
        sampled.dimension,
        sampled.spectral_radius,
        if sampled.spectral_radius < 1.0 {
            "stable as flown"
        } else {
            "UNSTABLE as flown at 1 kHz, whatever the continuous analysis above says (a mode beyond what a 1 ms zero-order hold carries)"
        }
    );
    pole_rows(&mut s, &sampled.poles[..sampled.poles.len().min(4)]);
    println!("{s}");
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let json = out.join("stability.json");
    #[derive(serde::Serialize)]
    struct Both<'a> {
        #[serde(flatten)]
        continuous: &'a sim::stability::Report,
        sampled: &'a sim::stability::SampledLoop,
    }
    crate::write_atomic(
        &json,
        serde_json::to_string_pretty(&Both {
            continuous: &r,
            sampled: &sampled,
        })?,
    )?;
    println!("written: {}", json.display());
    Ok(())
}

/// The sampled-loop analysis of any controller (the cascade and SE(3) laws have no analytic
/// linearisation here): eigenvalues of the one-period map, as s = ln(z)/h.
fn run_sampled(gains: &ControllerGains, params: &Params, state: &State, at: &str, out: &Path) -> Result<()> {
    let h = 1e-3;
    let r = sim::stability::sampled_loop(params, gains, state, h)?;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Stability of the {} controller at {at} (sampled loop, h = {h} s, {} states; {} numbers of the controller's memory never reach the plant and are left out)\n",
        r.controller, r.dimension, r.dropped
    );
    let _ = writeln!(
        s,
        "Spectral radius of the one-period map: {:.9} ({}).\n",
        r.spectral_radius,
        if r.spectral_radius < 1.0 {
            "stable: every eigenvalue inside the unit circle"
        } else {
            "NOT asymptotically stable"
        }
    );
    s.push_str("## Closed-loop poles, s = ln(z)/h\n\n");
    pole_rows(&mut s, &r.poles);
    print!("{s}");
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let f = out.join("stability.json");
    crate::write_atomic(&f, serde_json::to_string_pretty(&r)?)?;
    Ok(())
}
