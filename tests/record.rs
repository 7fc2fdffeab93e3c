//! `pida fly --record` then `pida replay` against both live components: identical; and a changed gain
//! is caught at the first step it can change.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::path::Path;
use std::process::Command;

fn pida() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pida"))
}

/// A fresh folder, and in it the step cut to `duration` s.
fn short_step(tag: &str, duration: f64) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = std::env::temp_dir().join(format!("pida-{tag}-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("scenarios/step.toml")).unwrap();
    let sc = dir.join("step.toml");
    std::fs::write(
        &sc,
        text.replace("duration = 40.0", &format!("duration = {duration:?}")),
    )
    .unwrap();
    (dir, sc)
}

#[test]
fn a_recorded_run_replays_identically_and_a_changed_gain_is_caught() {
    let (dir, sc) = short_step("record", 3.0);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let rec = dir.join("run.pidarec");
    let o = pida()
        .arg("fly")
        .arg(&sc)
        .args(["--estimator", "ekf", "--record"])
        .arg(&rec)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let first = std::fs::read_to_string(&rec).unwrap();
    let header = first.lines().next().unwrap();
    for field in [
        "\"format\":\"pidarec\"",
        "\"version\":1",
        "\"fmu_guid\":\"{",
        "\"gains\"",
        "\"seed\":1",
    ] {
        assert!(header.contains(field), "{field} not in the header");
    }
    assert!(first.lines().last().unwrap().contains("\"completed\""));
    for component in ["controller", "estimator"] {
        let o = pida()
            .arg("replay")
            .arg(&rec)
            .args(["--component", component])
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{component}: {out}{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(out.contains("identical, 3001 steps"), "{component}: {out}");
    }
    // Roll kd changed. At step 0 the derivative term is zero whatever kd (its filter starts at the
    // first measurement), so the first step that can differ is step 1.
    let gains = std::fs::read_to_string(root.join("gains/paper.toml")).unwrap();
    assert!(gains.contains("kd = 6.5097"));
    let g2 = dir.join("changed.toml");
    std::fs::write(&g2, gains.replace("kd = 6.5097", "kd = 6.6")).unwrap();
    let o = pida()
        .arg("replay")
        .arg(&rec)
        .args(["--component", "controller", "--gains"])
        .arg(&g2)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(!o.status.success(), "{out}");
    assert!(out.contains("differs first at step 1 "), "{out}");
}

/// A recording made with protocol version 2 before the bridge redesign (issue 17), committed as a
/// fixture: `pida fly` of the step cut to 0.1 s (101 steps), GF estimator, seed 1. Regenerate it only
/// when a component's numbers change on purpose: `sed 's/duration = 40.0/duration = 0.1/'
/// scenarios/step.toml > /tmp/step.toml && pida fly /tmp/step.toml --estimator gf --record FILE`.
const FIXTURE: &str = "tests/fixtures/step-gf-protocol2.pidarec";

fn replay(rec: &Path, component: &str) -> (bool, String) {
    let o = pida()
        .arg("replay")
        .arg(rec)
        .args(["--component", component])
        .output()
        .unwrap();
    let out = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.success(), out)
}

#[test]
fn a_recording_from_before_the_redesign_replays_identically_and_an_edited_one_does_not() {
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join(FIXTURE);
    let (ok, out) = replay(&fixture, "controller");
    assert!(ok && out.contains("identical, 101 steps"), "controller: {out}");
    // The GF of the recording is the carried-population GF, replaced on purpose by the consistent
    // one (issue 28): the recording keeps the old file's layout for the controller, and the
    // estimator's replay says where the new GF parts from it (from its first answer). A fresh
    // recording's estimator replays identically (`a_recorded_run_replays_identically…`).
    let (ok, out) = replay(&fixture, "estimator");
    assert!(
        !ok && out.contains("differs first at step 0 "),
        "estimator: {out}"
    );
    // The recorded roll estimate of step 60 moved by 1 µrad: the controller, fed the edited x̂,
    // answers differently there (the step flies no position loop, so an edit of x would not reach u).
    let text = std::fs::read_to_string(&fixture).unwrap();
    let mut edited = 0;
    let lines: Vec<String> = text
        .lines()
        .map(|l| {
            if l.starts_with("{\"k\":60,\"key\":\"xhat\"") {
                edited += 1;
                let at = l.find("\"estimate\":[").unwrap() + "\"estimate\":[".len();
                let (head, rest) = l.split_at(at);
                let end = rest.find(']').unwrap();
                let mut x: Vec<f64> = rest[..end].split(',').map(|v| v.parse().unwrap()).collect();
                x[6] += 1e-6;
                let x: Vec<String> = x.iter().map(|v| format!("{v:?}")).collect();
                format!("{head}{}{}", x.join(","), &rest[end..])
            } else {
                l.to_owned()
            }
        })
        .collect();
    assert_eq!(edited, 1);
    let dir = std::env::temp_dir().join(format!("pida-record-fixture-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let copy = dir.join("edited.pidarec");
    std::fs::write(&copy, lines.join("\n") + "\n").unwrap();
    let (ok, out) = replay(&copy, "controller");
    assert!(
        !ok && out.contains("differs first at step 60 "),
        "controller: {out}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--record FILE.mcap`: the same recording as MCAP. `pida replay` reads it like a `.pidarec` (both
/// components identical), the independent Python reader finds the four step channels with exactly the
/// `.pidarec`'s messages of the same run (flown again, with binary steps: recorded in their JSON
/// form) in the same order, and a cut file is refused with the reason.
#[test]
fn a_recording_in_mcap_holds_the_pidarecs_messages_and_replays_identically() {
    let (dir, sc) = short_step("record-mcap", 2.0);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (rec, encoding) in [("run.pidarec", "json"), ("run.mcap", "binary")] {
        let o = pida()
            .arg("fly")
            .arg(&sc)
            .args([
                "--estimator",
                "gf",
                "--encoding",
                encoding,
                "--run-id",
                "recmcap",
                "--record",
            ])
            .arg(dir.join(rec))
            .arg("--out")
            .arg(dir.join(encoding))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let mcap = dir.join("run.mcap");
    for component in ["controller", "estimator"] {
        let (good, out) = replay(&mcap, component);
        assert!(
            good && out.contains("identical, 2001 steps"),
            "{component}: {out}"
        );
    }
    let script = r#"
import json, sys
from mcap.reader import make_reader
def same(m):
    m.pop("nonce", None)  # each run's session nonce is its own
    return json.dumps(m, sort_keys=True)
lines = open(sys.argv[2]).read().splitlines()
want = {}
for l in lines[1:]:
    m = json.loads(l)
    if "key" in m:
        want.setdefault("pida/recmcap-step/" + m["key"], []).append(same(m["msg"]))
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    meta = {m.name: json.loads(m.metadata["json"]) for m in r.iter_metadata()}
    assert meta["pidarec.header"]["format"] == "pidarec", meta
    assert meta["pidarec.end"]["status"] == "completed", meta
    got = {}
    for _, c, m in r.iter_messages(log_time_order=False):
        got.setdefault(c.topic, []).append(same(json.loads(m.data)))
assert sorted(got) == sorted(want), (sorted(got), sorted(want))
for k in want:
    assert got[k] == want[k], k
print("same", sum(len(v) for v in got.values()))
"#;
    let python = root.join(".venv").join("bin").join("python");
    let o = Command::new(python)
        .args(["-c", script])
        .arg(&mcap)
        .arg(dir.join("run.pidarec"))
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{said}{}", String::from_utf8_lossy(&o.stderr));
    assert!(said.starts_with("same "), "{said}");
    // Cut in half: refused, saying why.
    let bytes = std::fs::read(&mcap).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let (good, out) = replay(&cut, "controller");
    assert!(!good && out.contains("not a complete MCAP file"), "{out}");
}
