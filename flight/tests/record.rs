//! A flight recorded through the library (`LockstepArgs::record`, what `pida fly --record` sets) and
//! replayed against both live components (`flight::peers::replay`, what `pida replay` runs):
//! identical; a changed gain is caught at the first step it can change; a recording of an earlier
//! build, an edited one, an MCAP one and a cut one each give the report they must.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;

use bridge::protocol::Encoding;
use flight::LockstepArgs;
use flight::peers::{PeerRole, ReplayArgs, Replayed, replay};
use sim::EstimatorKind;
use support::{Scratch, fly_default, root, short};

/// Flies `scenario` over zenoh into `out`, recording every message in `rec`.
fn record(scenario: &str, out: &Path, rec: &Path, estimator: EstimatorKind, encoding: Encoding, run: &str) {
    let lockstep = LockstepArgs {
        record: Some(rec.to_path_buf()),
        encoding,
        run_id: Some(run.to_owned()),
        ..Default::default()
    };
    fly_default(scenario, out, estimator, &lockstep);
}

fn replay_of(rec: &Path, component: PeerRole, gains: Option<PathBuf>) -> flight::Result<Replayed> {
    replay(&ReplayArgs {
        recording: rec.to_path_buf(),
        component,
        gains,
        estimator: None,
        external: false,
        run_id: None,
        timeout: 5.0,
        zenoh: Default::default(),
    })
}

/// The step that differed first (None: identical) and the number of steps replayed.
fn verdict(r: &Replayed) -> (Option<u64>, u64) {
    (r.report.first.as_ref().map(|d| d.k), r.report.steps)
}

#[test]
fn a_recorded_run_replays_identically_and_a_changed_gain_is_caught() {
    let dir = Scratch::new("record");
    let sc = short("step", 3.0, &dir.0);
    let rec = dir.join("run.pidarec");
    record(&sc, &dir.0, &rec, EstimatorKind::Ekf, Encoding::Json, "rec");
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
    for component in [PeerRole::Controller, PeerRole::Estimator] {
        let r = replay_of(&rec, component, None).unwrap();
        assert!(r.complete);
        assert_eq!(verdict(&r), (None, 3001), "{component:?}: {}", r.report);
    }
    // Roll kd changed. At step 0 the derivative term is zero whatever kd (its filter starts at the
    // first measurement), so the first step that can differ is step 1.
    let gains = std::fs::read_to_string(root().join("gains/paper.toml")).unwrap();
    assert!(gains.contains("kd = 6.5097"));
    let g2 = dir.join("changed.toml");
    std::fs::write(&g2, gains.replace("kd = 6.5097", "kd = 6.6")).unwrap();
    let r = replay_of(&rec, PeerRole::Controller, Some(g2)).unwrap();
    assert_eq!(verdict(&r).0, Some(1), "{}", r.report);
}

/// A recording made with protocol version 2 before the bridge redesign (issue 17), committed as a
/// fixture: `pida fly` of the step cut to 0.1 s (101 steps), GF estimator, seed 1. Regenerate it only
/// when a component's numbers change on purpose: `sed 's/duration = 40.0/duration = 0.1/'
/// scenarios/step.toml > /tmp/step.toml && pida fly /tmp/step.toml --estimator gf --record FILE`.
const FIXTURE: &str = "tests/fixtures/step-gf-protocol2.pidarec";

#[test]
fn a_recording_from_before_the_redesign_replays_identically_and_an_edited_one_does_not() {
    let fixture = root().join(FIXTURE);
    let r = replay_of(&fixture, PeerRole::Controller, None).unwrap();
    assert_eq!(verdict(&r), (None, 101), "controller: {}", r.report);
    // The GF of the recording is the carried-population GF, replaced on purpose by the consistent
    // one (issue 28): the recording keeps the old file's layout for the controller, and the
    // estimator's replay says where the new GF parts from it (from its first answer). A fresh
    // recording's estimator replays identically (`a_recorded_run_replays_identically…`).
    let r = replay_of(&fixture, PeerRole::Estimator, None).unwrap();
    assert_eq!(verdict(&r).0, Some(0), "estimator: {}", r.report);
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
    let dir = Scratch::new("record-fixture");
    let copy = dir.join("edited.pidarec");
    std::fs::write(&copy, lines.join("\n") + "\n").unwrap();
    let r = replay_of(&copy, PeerRole::Controller, None).unwrap();
    assert_eq!(verdict(&r).0, Some(60), "controller: {}", r.report);
}

/// A recording as MCAP (`record` ending in .mcap): the replay reads it like a `.pidarec` (both
/// components identical), the independent Python reader finds the four step channels with exactly the
/// `.pidarec`'s messages of the same run (flown again, with binary steps: recorded in their JSON
/// form) in the same order, and a cut file is refused with the reason.
#[test]
fn a_recording_in_mcap_holds_the_pidarecs_messages_and_replays_identically() {
    let dir = Scratch::new("record-mcap");
    let sc = short("step", 2.0, &dir.0);
    for (rec, encoding) in [("run.pidarec", Encoding::Json), ("run.mcap", Encoding::Binary)] {
        let out = dir.join(encoding.name());
        record(&sc, &out, &dir.join(rec), EstimatorKind::Gf, encoding, "recmcap");
    }
    let mcap = dir.join("run.mcap");
    for component in [PeerRole::Controller, PeerRole::Estimator] {
        let r = replay_of(&mcap, component, None).unwrap();
        assert_eq!(verdict(&r), (None, 2001), "{component:?}: {}", r.report);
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
    let o = Command::new(support::python())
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
    let err = replay_of(&cut, PeerRole::Controller, None).unwrap_err();
    assert!(err.to_string().contains("not a complete MCAP file"), "{err}");
}
