//! What the library's tests share: scratch folders that remove themselves, short scenarios, and
//! the same flight over both transports.
#![allow(dead_code, unused_imports, clippy::unwrap_used)] // each test binary uses part of it; a failed unwrap is a failed test

#[path = "../../../tests/support/children.rs"]
mod children;
pub use children::{ok, seen, viewer, wait};

use std::path::{Path, PathBuf};

use controller::ControllerGains;
use flight::results::{ResultsFolder, Who};
use flight::{LockstepArgs, Transport};
use sim::EstimatorKind;

/// The repository's root (scenarios/, gains/).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// A folder of its own under the system's temporary folder, removed when the test ends.
pub struct Scratch(pub PathBuf);

impl Scratch {
    pub fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!("pida-flight-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Self(d)
    }

    pub fn join(&self, p: impl AsRef<Path>) -> PathBuf {
        self.0.join(p)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A copy of a built-in scenario with another duration, as a file in `dir`.
pub fn short(name: &str, duration: f64, dir: &Path) -> String {
    let text = std::fs::read_to_string(root().join("scenarios").join(format!("{name}.toml"))).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with("duration") {
            out.push_str(&format!("duration = {duration}\n"));
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, out).unwrap();
    p.display().to_string()
}

/// A gains file of the repository (`gains/pida-tuned.toml`) with its label, as `pida fly --gains`.
pub fn gains_file(rel: &str) -> (ControllerGains, String) {
    flight::load_controller(None, Some(&root().join(rel))).unwrap()
}

/// What a flight flies with, as `pida fly`'s options say it.
pub struct Fly<'a> {
    pub gains: (ControllerGains, String),
    pub estimator: EstimatorKind,
    pub seed: Option<u64>,
    pub lockstep: &'a LockstepArgs,
}

impl Fly<'_> {
    /// Flies `scenarios` into `out` (a results folder) as `pida fly` does.
    pub fn fly_into(&self, scenarios: &[&str], out: &Path) {
        let folder = ResultsFolder::create(out, self.lockstep, None).unwrap();
        let names: Vec<String> = scenarios.iter().map(|s| (*s).to_owned()).collect();
        let who = Who::new(&self.gains.0, &self.gains.1);
        folder.fly(&names, who, self.seed, self.estimator, &[]).unwrap();
    }
}

/// Flies `scenarios` with `gains`, `estimator` and `seed` over zenoh (every component a peer of
/// this process, the plant the packaged FMU) and in process, and asserts that every file of `csvs`
/// is the same bytes (and a whole flight long); the zenoh folder also holds the run's lockstep
/// report, the in-process one none. Returns the zenoh run's folder.
pub fn same_csv_over_both_transports(
    tag: &str,
    scenarios: &[&str],
    gains: (ControllerGains, String),
    estimator: EstimatorKind,
    seed: Option<u64>,
    csvs: &[&str],
) -> Scratch {
    let (z, d) = (
        Scratch::new(&format!("{tag}-zenoh")),
        Scratch::new(&format!("{tag}-direct")),
    );
    for (dir, transport) in [(&z, Transport::Zenoh), (&d, Transport::InProcess)] {
        let lockstep = LockstepArgs {
            transport,
            ..Default::default()
        };
        let fly = Fly {
            gains: gains.clone(),
            estimator,
            seed,
            lockstep: &lockstep,
        };
        fly.fly_into(scenarios, &dir.0);
    }
    for name in csvs {
        let (a, b) = (
            std::fs::read(z.join(name)).unwrap(),
            std::fs::read(d.join(name)).unwrap(),
        );
        assert!(a.len() > 1_000_000, "{tag} {name}: {} bytes", a.len());
        assert!(a == b, "{tag}: {name} differs between zenoh and in-process");
        let report = format!("{}_lockstep.json", name.trim_end_matches(".csv"));
        assert!(z.join(&report).is_file(), "{tag}: no {report} over zenoh");
        assert!(!d.join(&report).exists(), "{tag}: {report} in process");
    }
    z
}

/// The shipped gains of `kind` with the label `pida fly --controller` gives them.
pub fn shipped(kind: controller::ControllerKind) -> (ControllerGains, String) {
    flight::load_controller(Some(kind), None).unwrap()
}

/// The project's venv Python (with `mcap`), which `scripts/setup.sh` creates.
pub fn python() -> PathBuf {
    let p = root().join(".venv").join("bin").join("python");
    assert!(
        p.is_file(),
        "{} missing: scripts/setup.sh creates it",
        p.display()
    );
    p
}

/// Flies `scenario` into the results folder `out` with the default controller (PIDA, the paper's
/// gains), `estimator` and the scenario's seed, over `lockstep`.
pub fn fly_default(scenario: &str, out: &Path, estimator: EstimatorKind, lockstep: &LockstepArgs) {
    Fly {
        gains: flight::load_controller(None, None).unwrap(),
        estimator,
        seed: None,
        lockstep,
    }
    .fly_into(&[scenario], out);
}
