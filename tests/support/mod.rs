//! Helpers the CLI's process-level tests share: the built `pida`, the repository root, temporary
//! folders, free ports, short scenario copies, and children waited for with a limit.
// Each test binary uses its own subset of these.
#![allow(dead_code, unused_imports, clippy::unwrap_used)]

mod children;
pub use children::{ok, seen, viewer, wait};

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;

pub fn pida() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pida"))
}

pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

/// A test's own folder under the system's temporary directory, removed when the test passes and kept
/// when it fails (the files a failure wrote are what one reads next). Without the removal every run
/// left a few hundred megabytes of flights behind on the machine.
pub struct TempDir(PathBuf);

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for TempDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for TempDir {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A new empty [`TempDir`] named after `tag` and this process.
pub fn tempdir(tag: &str) -> TempDir {
    let d = std::env::temp_dir().join(format!("pida-process-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    TempDir(d)
}

pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A copy of a built-in scenario with another duration, as a file.
pub fn short(name: &str, duration: f64, dir: &Path) -> PathBuf {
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
    p
}

pub fn spawn(cmd: &mut Command) -> Child {
    cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap()
}

/// `pida fly <scenario> <args> --transport in-process --out <out>` (asserting success) and the
/// bytes of `<out>/<csv>`: the reference a distributed run must equal.
pub fn fly_in_process(scenario: &Path, args: &[&str], out: &Path, csv: &str) -> Vec<u8> {
    ok(pida()
        .arg("fly")
        .arg(scenario)
        .args(args)
        .args(["--transport", "in-process", "--out"])
        .arg(out)
        .output()
        .unwrap());
    std::fs::read(out.join(csv)).unwrap()
}

/// Waits at most 120 s for a run's bridge, estimator and controller and returns their output,
/// asserting all three succeeded (`what` names the run in the message).
pub fn wait_three(bridge: Child, est: Child, ctl: Child, what: &str) -> (String, String, String) {
    let limit = Duration::from_secs(120);
    let (b_ok, b) = wait(bridge, limit, "bridge");
    let (e_ok, e) = wait(est, limit, "estimator");
    let (c_ok, c) = wait(ctl, limit, "controller");
    assert!(
        b_ok && e_ok && c_ok,
        "{what}: bridge: {b}\nestimator: {e}\ncontroller: {c}"
    );
    (b, e, c)
}

/// `pida bridge <scenario>` listening on `ep` with `bridge_args`, and `pida peer estimator` and
/// `pida peer controller` (with `controller_args`) joining run `run` from other processes; waits for
/// all three at most 120 s and returns (bridge, estimator, controller) output, asserting success.
pub fn bridge_and_peers(
    scenario: &Path,
    run: &str,
    ep: &str,
    bridge_args: &[&str],
    controller_args: &[&str],
    out: &Path,
) -> (String, String, String) {
    let bridge = spawn(
        pida()
            .arg("bridge")
            .arg(scenario)
            .args(["--run-id", run])
            .args(bridge_args)
            .arg("--out")
            .arg(out),
    );
    let est = spawn(pida().args(["peer", "estimator", "--run-id", run, "--connect", ep]));
    let ctl = spawn(pida().args(["peer", "controller"]).args(controller_args).args([
        "--run-id",
        run,
        "--connect",
        ep,
    ]));
    wait_three(bridge, est, ctl, run)
}

/// Where skipped tests leave their reason, one file per test; `scripts/test.sh` empties it before
/// the tests and counts it, by reason, after them.
pub fn skip_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("skips")
}

/// The only reasons a test may skip: a privilege this machine does not grant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissingPrivilege {
    /// Network namespaces need root.
    NotRoot,
    /// Root in an unprivileged container: `ip netns add` is not permitted.
    NoCapSysAdmin,
    /// Installing and starting Slurm's daemons (apt-get, slurmd running jobs) needs root.
    NotRootForSlurm,
}

impl MissingPrivilege {
    fn reason(self) -> &'static str {
        match self {
            Self::NotRoot => "not root (network namespaces need root)",
            Self::NoCapSysAdmin => "root lacks CAP_SYS_ADMIN here (`ip netns add`: Operation not permitted)",
            Self::NotRootForSlurm => "not root (installing and starting Slurm needs root)",
        }
    }
}

/// Records that `test` is skipped for a missing privilege (the type admits no other reason): on
/// the process's stdout directly, which the test harness does not capture (it captures only
/// `print!`), so the CI log shows it for a passing test; and in [`skip_dir`], for the count.
pub fn skip(test: &str, why: MissingPrivilege) {
    use std::io::Write as _;
    let reason = why.reason();
    let _ = writeln!(std::io::stdout(), "SKIPPED {test}: {reason}");
    let dir = skip_dir();
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(dir.join(test), format!("{reason}\n"));
}

/// The project venv's Python (scripts/setup.sh makes it; a missing one fails the test).
pub fn python() -> PathBuf {
    let p = root().join(".venv").join("bin").join("python");
    assert!(p.is_file(), "{} missing: scripts/test.sh creates it", p.display());
    p
}

/// Returns once run `run`'s telemetry on `ep` shows step `k` (`support/wait_step.py`), so that a
/// test acts mid-run on a machine of any speed instead of after a fixed sleep.
pub fn wait_step(run: &str, ep: &str, k: u64, limit: Duration) {
    let w = spawn(
        Command::new(python())
            .arg(root().join("tests/support/wait_step.py"))
            .args([run, ep, &k.to_string(), &limit.as_secs().to_string()]),
    );
    let (ok, out) = wait(w, limit + Duration::from_secs(10), "wait_step");
    assert!(ok, "{out}");
}
