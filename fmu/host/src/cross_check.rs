//! The FMU in the fmi-cross-check layout: what an exporting tool publishes so that importing tools
//! can check they run it right (`fmus/2.0/cs/linux64/<tool>/<version>/<model>/`, and the FMI 3
//! twin in `fmus/3.0/cs/x86_64-linux/…`: the FMU, an input
//! signal `_in.csv`, the reference result `_ref.csv`, the experiment `_ref.opt`, a README).
//!
//! The reference is produced by running the FMU itself through this crate's host with the input
//! signal (set at each communication point, the outputs read there, then one `fmi2DoStep` of
//! `StepSize`), noise-free and without the random roll disturbance, so that any conformant importer
//! that follows `_ref.opt` gets the same numbers. Numbers are written in their shortest round-trip
//! form: a reference read back is the exact f64 the FMU returned.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::package::FmiVersion;
use crate::{Fmu, HostError};

/// The exporting tool's name in the layout.
pub const TOOL: &str = "pida-cosim";
/// The model's name (the modelDescription's `modelName`, which names the folder and the archive).
pub const MODEL: &str = "quadcopter";
/// The communication step, the stop time and the relative tolerance of the experiment.
pub const STEP: f64 = 0.01;
/// Stop time, s.
pub const STOP: f64 = 10.0;
/// RelTol of `_ref.opt` (the FMU integrates with fixed steps; the importer's tolerance is unused).
pub const REL_TOL: f64 = 1e-6;
/// The outputs of `_ref.csv` (the rules allow at most 10).
pub const OUTPUTS: [&str; 10] = ["x", "y", "altitude", "u", "phi", "theta", "psi", "p", "q", "r"];

/// Why the layout could not be written.
#[derive(Debug, thiserror::Error)]
pub enum CrossCheckError {
    /// Packaging the FMU failed.
    #[error(transparent)]
    Package(#[from] crate::package::PackageError),
    /// Running it failed.
    #[error("running the FMU for its reference: {0}")]
    Host(#[from] HostError),
    /// The FMU lacks what the experiment needs (a start value of a thrust input).
    #[error("the FMU: {0}")]
    Model(String),
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// The rotor thrusts of the input signal at `t`, N: the trim, then in turn a differential of 2 % of
/// it on rotors 2 and 4, on rotors 1 and 3, and between the pairs (1, 3) and (2, 4), 0.5 s each, and a
/// 5 % collective climb from 7 s; piecewise constant on the communication grid, so an importer that
/// interpolates the CSV between rows sets the same values at the communication points.
pub fn thrust_at(t: f64, trim: [f64; 4]) -> [f64; 4] {
    let d = 0.02 * trim[0];
    let delta = if (1.0..1.5).contains(&t) {
        [0.0, -d, 0.0, d]
    } else if (3.0..3.5).contains(&t) {
        [-d, 0.0, d, 0.0]
    } else if (5.0..5.5).contains(&t) {
        [d, -d, d, -d]
    } else if t >= 7.0 {
        [0.05 * trim[0]; 4]
    } else {
        [0.0; 4]
    };
    std::array::from_fn(|i| trim[i] + delta[i])
}

fn write(path: &Path, text: &str) -> Result<(), CrossCheckError> {
    std::fs::write(path, text).map_err(|source| CrossCheckError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Writes the layouts of both FMI versions under `dir` for the FMUs built from `library`
/// (`fmus/2.0/cs/linux64/…` and `fmus/3.0/cs/x86_64-linux/…`); returns the two model folders.
pub fn write_layouts(library: &Path, dir: &Path) -> Result<[PathBuf; 2], CrossCheckError> {
    Ok([
        write_layout(library, dir, FmiVersion::Two)?,
        write_layout(library, dir, FmiVersion::Three)?,
    ])
}

/// Writes the layout of one FMI version under `dir`; returns the model folder.
pub fn write_layout(library: &Path, dir: &Path, fmi: FmiVersion) -> Result<PathBuf, CrossCheckError> {
    let version = env!("CARGO_PKG_VERSION");
    let (tree, standard) = match fmi {
        FmiVersion::Two => ("fmus/2.0/cs/linux64", "FMI 2.0 Co-Simulation, linux64"),
        FmiVersion::Three => ("fmus/3.0/cs/x86_64-linux", "FMI 3.0 Co-Simulation, x86_64-linux"),
    };
    let model_dir = dir.join(tree).join(TOOL).join(version).join(MODEL);
    std::fs::create_dir_all(&model_dir).map_err(|source| CrossCheckError::Io {
        path: model_dir.display().to_string(),
        source,
    })?;
    let fmu_path = model_dir.join(format!("{MODEL}.fmu"));
    crate::package::write_fmu_version(library, &fmu_path, fmi)?;
    let fmu = Fmu::open(&fmu_path)?;
    // The FMU's own start values of the thrusts are its hover trim.
    let mut trim = [0.0; 4];
    for (i, t) in trim.iter_mut().enumerate() {
        let name = format!("F{}", i + 1);
        *t = fmu
            .var(&name)?
            .start
            .as_deref()
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| CrossCheckError::Model(format!("input {name} has no numeric start value")))?;
    }
    let steps = (STOP / STEP).round() as usize;
    let time = |n: usize| n as f64 * STEP;

    // The input signal, one row per communication point.
    let mut input = String::from("\"time\",\"F1\",\"F2\",\"F3\",\"F4\",\"disturbance_enabled\"\n");
    for n in 0..=steps {
        let f = thrust_at(time(n), trim);
        let _ = writeln!(input, "{},{},{},{},{},0", time(n), f[0], f[1], f[2], f[3]);
    }

    // The reference: the FMU run with it.
    let inputs = ["F1", "F2", "F3", "F4"].map(|n| fmu.vr(n));
    let inputs: Vec<u32> = inputs.into_iter().collect::<Result<_, _>>()?;
    let outputs: Vec<u32> = OUTPUTS.iter().map(|n| fmu.vr(n)).collect::<Result<_, _>>()?;
    let switch = fmu.vr("disturbance_enabled")?;
    let mut inst = fmu.instantiate("cross-check")?;
    inst.initialize(0.0, Some(STOP), |i| i.set_boolean(&[switch], &[false]))?;
    let mut reference = String::from("\"time\"");
    for n in OUTPUTS {
        let _ = write!(reference, ",\"{n}\"");
    }
    reference.push('\n');
    let mut y = [0.0; OUTPUTS.len()];
    for n in 0..=steps {
        let t = time(n);
        inst.set_real(&inputs, &thrust_at(t, trim))?;
        inst.get_real(&outputs, &mut y)?;
        let _ = write!(reference, "{t}");
        for v in y {
            let _ = write!(reference, ",{v}");
        }
        reference.push('\n');
        if n < steps {
            inst.do_step(t, STEP)?;
        }
    }
    inst.terminate()?;

    write(&model_dir.join(format!("{MODEL}_in.csv")), &input)?;
    write(&model_dir.join(format!("{MODEL}_ref.csv")), &reference)?;
    write(
        &model_dir.join(format!("{MODEL}_ref.opt")),
        &format!("StepSize,{STEP}\nStartTime,0.0\nStopTime,{STOP}\nRelTol,{REL_TOL}\n"),
    )?;
    write(
        &model_dir.join("ReadMe.txt"),
        &format!(
            "quadcopter {version}: the 6-DOF quadcopter plant of pida-cosim ({standard}).\n\
             Inputs: rotor thrusts F1..F4 [N] and the roll disturbance switch (off here); outputs: the true\n\
             state (NED position, altitude, body velocities, Euler angles, body rates) and noisy sensors.\n\n\
             Experiment: {STOP} s, communication step {STEP} s (the plant integrates with RK4 on its own\n\
             1 ms sub-steps), inputs from {MODEL}_in.csv set at each communication point: hover trim, then\n\
             2 % roll, pitch and yaw differentials for 0.5 s each and a 5 % climb from 7 s.\n\
             The reference {MODEL}_ref.csv was produced by running this FMU with the FMI host of\n\
             pida-cosim (`pida fmu --cross-check DIR`), values in shortest round-trip form.\n"
        ),
    )?;
    Ok(model_dir)
}
