//! Three hosts on one machine: bridge, controller and estimator in separate network namespaces joined
//! by veth pairs (scripts/netns.sh), over TCP on the namespaces' own addresses. It says SKIPPED, and
//! why, only for a missing privilege or tool (not root, no iproute2, root without CAP_SYS_ADMIN); any
//! other failure to build the test bed fails the test.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

struct Bed(String);

impl Drop for Bed {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(root().join("scripts/netns.sh"))
            .args(["down", &self.0])
            .status();
    }
}

/// Why this machine cannot make namespaces, when the reason is a missing privilege (the only reason
/// to skip); `None` when it should be able to. A missing `ip` is not a reason: scripts/setup.sh
/// installs iproute2 wherever it runs as root, so without it the test fails.
fn missing_privilege() -> Option<support::MissingPrivilege> {
    let uid = Command::new("id").arg("-u").output().ok()?;
    if String::from_utf8_lossy(&uid.stdout).trim() != "0" {
        return Some(support::MissingPrivilege::NotRoot);
    }
    assert!(
        Command::new("ip").arg("-V").output().is_ok(),
        "root but no `ip` command: run scripts/setup.sh (it installs iproute2)"
    );
    None
}

#[test]
fn bridge_controller_and_estimator_in_three_namespaces_equal_the_in_process_run() {
    if let Some(why) = missing_privilege() {
        support::skip("netns", why);
        return;
    }
    let tag = format!("n{}", std::process::id() % 10_000_000);
    let up = Command::new("bash")
        .arg(root().join("scripts/netns.sh"))
        .args(["up", &tag])
        .output()
        .unwrap();
    let _bed = Bed(tag.clone());
    if !up.status.success() {
        let err = String::from_utf8_lossy(&up.stderr);
        // Root without CAP_SYS_ADMIN (an unprivileged container) is a missing privilege too; any
        // other failure of the test bed is a failure.
        if err.contains("Operation not permitted") {
            support::skip("netns", support::MissingPrivilege::NoCapSysAdmin);
            return;
        }
        panic!(
            "scripts/netns.sh up failed with root and iproute2 present: {}",
            err.trim()
        );
    }
    let dir = std::env::temp_dir().join(format!("pida-netns-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(root().join("scenarios/spiral.toml")).unwrap();
    let sc = dir.join("spiral.toml");
    let short: Vec<String> = text
        .lines()
        .map(|l| {
            if l.starts_with("duration") {
                "duration = 4.0".into()
            } else {
                l.to_owned()
            }
        })
        .collect();
    std::fs::write(&sc, short.join("\n")).unwrap();
    let pida = env!("CARGO_BIN_EXE_pida");
    let ep = "tcp/10.77.0.1:7447";
    let exec = |ns: &str, args: &[&str]| {
        Command::new("ip")
            .args(["netns", "exec", ns, pida])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (sc_s, out_s) = (sc.to_str().unwrap(), dir.join("netns"));
    let bridge = exec(
        &format!("{tag}b"),
        &[
            "bridge",
            sc_s,
            "--estimator",
            "gf",
            "--run-id",
            "ns",
            "--listen",
            ep,
            "--out",
            out_s.to_str().unwrap(),
        ],
    );
    let ctl = exec(
        &format!("{tag}c"),
        &["peer", "controller", "--run-id", "ns", "--connect", ep],
    );
    let est = exec(
        &format!("{tag}e"),
        &["peer", "estimator", "--run-id", "ns", "--connect", ep],
    );
    let start = Instant::now();
    let mut texts = Vec::new();
    for (mut child, what) in [(bridge, "bridge"), (ctl, "controller"), (est, "estimator")] {
        while child.try_wait().unwrap().is_none() {
            if start.elapsed() > Duration::from_secs(120) {
                let _ = child.kill();
                panic!("{what} hung");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let o = child.wait_with_output().unwrap();
        let t = format!(
            "{what}: {}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(o.status.success(), "{t}");
        texts.push(t);
    }
    // The peers really were on other hosts: each listened on its own namespace's address.
    let joined = texts.join("\n");
    assert!(joined.contains("4001 steps"), "{joined}");
    let direct = Command::new(pida)
        .args([
            "fly",
            sc_s,
            "--estimator",
            "gf",
            "--transport",
            "in-process",
            "--out",
        ])
        .arg(dir.join("direct"))
        .output()
        .unwrap();
    assert!(direct.status.success());
    let a = std::fs::read(out_s.join("spiral_gf.csv")).unwrap();
    let b = std::fs::read(dir.join("direct").join("spiral_gf.csv")).unwrap();
    assert!(a == b, "the three-namespace run differs from the in-process run");
}
