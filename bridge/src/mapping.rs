//! Which FMU variables carry which protocol signals. The defaults are our `quadcopter.fmu`'s names,
//! so it needs no mapping; another FMI 2.0 CS plant gets a run config (TOML) naming its variables.

use serde::{Deserialize, Serialize};

use crate::BridgeError;

/// The run config's `[fmu]` table: FMU variable names for each signal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Mapping {
    /// The `.fmu` archive or an unpacked directory; in a run config, relative to the file. None: the
    /// packaged `quadcopter.fmu`.
    pub path: Option<std::path::PathBuf>,
    /// Rotor thrust inputs F1..F4 (Real, causality input).
    pub thrust: [String; 4],
    /// Measured φ, θ, ψ, p, q, r, altitude, x, y, z (Real outputs).
    pub measurement: [String; 10],
    /// Validity flags of the attitude, rates, altitude and position groups (Boolean outputs); empty:
    /// every sample is valid.
    pub valid: Vec<String>,
    /// The true state x, y, z, u, v, w, φ, θ, ψ, p, q, r (Real outputs), for the record; empty:
    /// recorded as NaN.
    pub truth: Vec<String>,
    /// Thrust the plant applied over the last step (Real outputs); empty: the commanded thrust.
    pub applied_thrust: Vec<String>,
    /// Roll disturbance (Real output), for the record; empty: recorded as 0.
    pub disturbance: Option<String>,
    /// When the sample was taken, s (Real output): the stamp the estimator fuses the sample at;
    /// none: the sample is stamped with the communication time (a plant without latency).
    pub taken: Option<String>,
    /// Integer parameter that seeds the FMU's random draws; none: the FMU's own seeding. Alone, it
    /// takes seeds up to i32::MAX.
    pub seed: Option<String>,
    /// Integer parameter with the seed's high 32 bits (then `seed` holds the low 32, both read as
    /// unsigned): every u64 seed, as in process. Needs `seed`.
    pub seed_high: Option<String>,
    /// Prefix of the plant-parameter variables: each field `f` of the scenario's effective plant
    /// parameters is set on `<prefix>f` (all must exist); none: the FMU's own parameters.
    pub parameter_prefix: Option<String>,
    /// Initial-state parameters: north, east, altitude, φ, θ, ψ, u, v, w, p, q, r; empty: the FMU's own.
    pub initial: Vec<String>,
    /// Boolean input that switches the roll disturbance; none: not set.
    pub disturbance_enabled: Option<String>,
}

fn names<const N: usize>(v: [&str; N]) -> [String; N] {
    v.map(str::to_owned)
}

fn list(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| (*s).to_owned()).collect()
}

impl Default for Mapping {
    fn default() -> Self {
        Self {
            path: None,
            thrust: names(["F1", "F2", "F3", "F4"]),
            measurement: names([
                "meas.phi",
                "meas.theta",
                "meas.psi",
                "meas.p",
                "meas.q",
                "meas.r",
                "meas.altitude",
                "meas.x",
                "meas.y",
                "meas.z",
            ]),
            valid: list(&[
                "meas.attitude_valid",
                "meas.rates_valid",
                "meas.altitude_valid",
                "meas.position_valid",
            ]),
            truth: list(&["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"]),
            applied_thrust: list(&["applied.F1", "applied.F2", "applied.F3", "applied.F4"]),
            disturbance: Some("roll_disturbance".into()),
            taken: Some("meas.taken".into()),
            seed: Some("param.seed".into()),
            seed_high: Some("param.seed_high".into()),
            parameter_prefix: Some("param.".into()),
            initial: list(&[
                "initial.north",
                "initial.east",
                "initial.altitude",
                "initial.phi",
                "initial.theta",
                "initial.psi",
                "initial.u",
                "initial.v",
                "initial.w",
                "initial.p",
                "initial.q",
                "initial.r",
            ]),
            disturbance_enabled: None,
        }
    }
}

/// A run config file: an `[fmu]` table holding `path` and the mapping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The FMU and its mapping.
    pub fmu: Mapping,
}

impl RunConfig {
    /// Reads a run config; a relative FMU path is taken relative to the file.
    pub fn load(path: &std::path::Path) -> Result<Self, BridgeError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| BridgeError::Config(format!("reading {}: {e}", path.display())))?;
        let mut c: RunConfig =
            toml::from_str(&text).map_err(|e| BridgeError::Config(format!("{}: {e}", path.display())))?;
        if let (Some(p), Some(dir)) = (&c.fmu.path, path.parent())
            && p.is_relative()
        {
            c.fmu.path = Some(dir.join(p));
        }
        c.fmu.check()?;
        Ok(c)
    }
}

impl Mapping {
    /// Lengths the signals need.
    pub fn check(&self) -> Result<(), BridgeError> {
        let bad = |what: &str, n: usize, want: &str| {
            Err(BridgeError::Config(format!(
                "mapping `{what}` has {n} names; it needs {want}"
            )))
        };
        if !(self.valid.is_empty() || self.valid.len() == 4) {
            return bad("valid", self.valid.len(), "0 or 4");
        }
        if !(self.truth.is_empty() || self.truth.len() == 12) {
            return bad("truth", self.truth.len(), "0 or 12");
        }
        if !(self.applied_thrust.is_empty() || self.applied_thrust.len() == 4) {
            return bad("applied_thrust", self.applied_thrust.len(), "0 or 4");
        }
        if !(self.initial.is_empty() || self.initial.len() == 12) {
            return bad("initial", self.initial.len(), "0 or 12");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_run_config_names_any_fmu_and_bad_ones_are_refused() {
        let dir = std::env::temp_dir().join(format!("pida-map-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("run.toml");
        std::fs::write(
            &p,
            "[fmu]\npath = \"other.fmu\"\nthrust = [\"a\", \"b\", \"c\", \"d\"]\ntruth = []\nseed = \"s\"\n",
        )
        .unwrap();
        let c = RunConfig::load(&p).unwrap();
        assert_eq!(c.fmu.path, Some(dir.join("other.fmu")));
        assert_eq!(c.fmu.thrust[2], "c");
        assert!(c.fmu.truth.is_empty());
        assert_eq!(c.fmu.measurement[0], "meas.phi");
        std::fs::write(&p, "[fmu]\npath = \"x.fmu\"\ntruth = [\"x\"]\n").unwrap();
        assert!(RunConfig::load(&p).unwrap_err().to_string().contains("truth"));
        std::fs::write(&p, "[fmu]\npath = \"x.fmu\"\nthrusts = []\n").unwrap();
        assert!(RunConfig::load(&p).unwrap_err().to_string().contains("thrusts"));
    }
}
