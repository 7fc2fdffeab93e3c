//! `pida campaign` as a user runs it: the plan's ids do not depend on where it is planned, the
//! merged table does not depend on how the runs were sharded or in which order they were flown, a
//! killed shard resumes flying only what it lost, and bad input is refused naming what is wrong.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::{Duration, Instant};

use support::{ok, pida, python, root, tempdir};

/// 2 scenarios (one of them a file beside the campaign) × 2 controllers × 2 estimators × 3 seeds ×
/// 2 roll-inertia values = 48 runs of 1 s, the mass drawn per run.
const CAMPAIGN: &str = r#"
name = "test"
duration = 1.0
scenarios = ["my-step.toml", "spiral"]
controllers = ["pida", "cascade"]
estimators = ["none", "ekf"]
seeds = { first = 1, count = 3 }
[perturb]
mass = { uniform = [-0.1, 0.1] }
ixx = { list = [-0.05, 0.05] }
"#;
const RUNS: usize = 2 * 2 * 2 * 3 * 2;

/// The campaign and its scenario file in `dir`; returns the campaign file.
fn campaign_in(dir: &Path, text: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let step = std::fs::read_to_string(root().join("scenarios/step.toml")).unwrap();
    std::fs::write(dir.join("my-step.toml"), step).unwrap();
    let f = dir.join("campaign.toml");
    std::fs::write(&f, text).unwrap();
    f
}

fn run(args: &[&str], file: &Path, out: &Path) -> String {
    ok(pida()
        .args(["campaign", "run"])
        .arg(file)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap())
}

fn merge(dirs: &[&Path], out: &Path) -> Output {
    pida()
        .args(["campaign", "merge"])
        .args(dirs)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn tables(dir: &Path) -> Vec<Vec<u8>> {
    ["results.parquet", "results.csv", "summary.md"]
        .iter()
        .map(|f| std::fs::read(dir.join(f)).unwrap())
        .collect()
}

fn plan_ids(file: &Path, cwd: &Path) -> Vec<String> {
    let o = ok(pida()
        .current_dir(cwd)
        .args(["campaign", "plan", "--ids"])
        .arg(file)
        .output()
        .unwrap());
    o.lines()
        .filter(|l| {
            l.len() > 17 && l.as_bytes()[16] == b' ' && l[..16].bytes().all(|b| b.is_ascii_hexdigit())
        })
        .map(|l| l.to_owned())
        .collect()
}

#[test]
fn a_plan_is_the_same_from_any_folder_and_its_ids_are_distinct() {
    let d = tempdir("campaign-plan");
    let a = campaign_in(&d.join("a"), CAMPAIGN);
    let b = campaign_in(&d.join("elsewhere/b"), CAMPAIGN);
    let here = plan_ids(&a, &d.join("a"));
    assert_eq!(here.len(), RUNS, "the grid's product");
    assert_eq!(
        here,
        plan_ids(&a, Path::new("/")),
        "planned from another working directory"
    );
    assert_eq!(here, plan_ids(&b, &d), "a copy of the campaign folder elsewhere");
    let ids: std::collections::BTreeSet<&str> = here.iter().map(|l| &l[..16]).collect();
    assert_eq!(ids.len(), RUNS, "distinct ids");
    // What is flown decides the ids, not the file's bytes: a comment changes none; another step
    // size changes every run of that scenario and none of the built-in spiral's.
    let step = d.join("a/my-step.toml");
    let text = std::fs::read_to_string(&step).unwrap();
    std::fs::write(&step, format!("{text}\n# a comment\n")).unwrap();
    assert_eq!(plan_ids(&a, &d), here);
    std::fs::write(&step, text.replace("roll_deg = -5.0", "roll_deg = -6.0")).unwrap();
    let after = plan_ids(&a, &d);
    let of = |v: &[String], sc: &str| -> Vec<String> {
        v.iter()
            .filter(|l| l.contains(&format!(" {sc} ")))
            .map(|l| l[..16].to_owned())
            .collect()
    };
    assert_eq!(of(&after, "spiral"), of(&here, "spiral"));
    let (old, new) = (of(&here, "step"), of(&after, "step"));
    assert_eq!(new.len(), RUNS / 2);
    assert!(
        new.iter().all(|id| !old.contains(id)),
        "every step run changed id"
    );
}

#[test]
fn merged_tables_are_byte_identical_whatever_the_shards_their_order_and_folders() {
    let d = tempdir("campaign-merge");
    let file = campaign_in(&d.join("c"), CAMPAIGN);
    // One shard.
    run(&["--threads", "2"], &file, &d.join("one"));
    assert!(merge(&[&d.join("one")], &d.join("m1")).status.success());
    // Three shards, each into its own folder (three machines), merged in two orders.
    let three: Vec<PathBuf> = (0..3).map(|i| d.join(format!("three-{i}"))).collect();
    for (i, dir) in three.iter().enumerate() {
        run(&["--shard", &format!("{i}/3"), "--threads", "1"], &file, dir);
    }
    let refs: Vec<&Path> = three.iter().map(PathBuf::as_path).collect();
    ok(merge(&refs, &d.join("m3")));
    ok(merge(&[refs[2], refs[0], refs[1]], &d.join("m3b")));
    // Seven shards into one shared folder, the last first, through the cluster's task index.
    for i in (0..7).rev() {
        ok(pida()
            .args(["campaign", "run"])
            .arg(&file)
            .arg("--out")
            .arg(d.join("seven"))
            .args(["--shard", "auto", "--shards", "7", "--threads", "2"])
            .env("SLURM_ARRAY_TASK_ID", i.to_string())
            .output()
            .unwrap());
    }
    ok(merge(&[&d.join("seven")], &d.join("m7")));
    let want = tables(&d.join("m1"));
    for m in ["m3", "m3b", "m7"] {
        let got = tables(&d.join(m));
        for (k, name) in ["results.parquet", "results.csv", "summary.md"]
            .iter()
            .enumerate()
        {
            assert!(got[k] == want[k], "{m}/{name} differs from the one-shard merge");
        }
    }
    // The rows are the plan's runs in plan order.
    let csv = String::from_utf8(want[1].clone()).unwrap();
    let ids: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap())
        .collect();
    let planned: Vec<String> = plan_ids(&file, &d).iter().map(|l| l[..16].to_owned()).collect();
    assert_eq!(ids, planned);
    // Read by an independent reader: pyarrow's table is the CSV, and the summary's medians are
    // numpy's percentiles of the CSV's columns.
    let check = ok(std::process::Command::new(python())
        .arg(root().join("tests/support/campaign_check.py"))
        .arg(d.join("m1"))
        .output()
        .unwrap());
    assert!(check.contains("checked"), "{check}");
}

#[test]
fn a_killed_shard_resumes_flying_only_the_runs_it_lost() {
    let d = tempdir("campaign-kill");
    // Longer runs (the Genetic Filter is the slowest estimator), one at a time, so the kill lands
    // mid-campaign.
    let file = campaign_in(
        &d.join("c"),
        &CAMPAIGN
            .replace("duration = 1.0", "duration = 4.0")
            .replace(r#"["none", "ekf"]"#, r#"["gf", "ekf"]"#),
    );
    let out = d.join("out");
    let mut child = support::spawn(
        pida()
            .args(["campaign", "run"])
            .arg(&file)
            .arg("--out")
            .arg(&out)
            .args(["--threads", "1"]),
    );
    let results = |dir: &Path| -> Vec<(PathBuf, std::time::SystemTime)> {
        let mut v: Vec<_> = std::fs::read_dir(dir.join("runs"))
            .map(|r| {
                r.filter_map(|e| e.ok())
                    .map(|e| e.path())
                    .filter(|p| p.extension().is_some_and(|x| x == "json"))
                    .map(|p| {
                        let t = std::fs::metadata(&p).unwrap().modified().unwrap();
                        (p, t)
                    })
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    };
    let start = Instant::now();
    while results(&out).len() < 3 {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "no results after 300 s"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it was killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = results(&out);
    assert!(before.len() < RUNS, "killed mid-way");
    let status = ok(pida().args(["campaign", "status"]).arg(&out).output().unwrap());
    assert!(
        status.contains(&format!("{} of {RUNS} runs done", before.len())),
        "{status}"
    );
    let check = pida()
        .args(["campaign", "status", "--check"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!check.status.success(), "an incomplete campaign fails --check");
    // Resumed: the runs done before the kill are not flown again (their files untouched), and the
    // campaign ends as a clean run ends.
    run(&["--resume", "--threads", "2"], &file, &out);
    let after = results(&out);
    assert_eq!(after.len(), RUNS);
    for (p, t) in &before {
        assert!(
            after.contains(&(p.clone(), *t)),
            "{} was flown again",
            p.display()
        );
    }
    ok(pida()
        .args(["campaign", "status", "--check"])
        .arg(&out)
        .output()
        .unwrap());
    run(&["--threads", "2"], &file, &d.join("clean"));
    ok(merge(&[&out], &d.join("m-resumed")));
    ok(merge(&[&d.join("clean")], &d.join("m-clean")));
    assert!(tables(&d.join("m-resumed")) == tables(&d.join("m-clean")));
}

#[test]
fn merge_refuses_a_corrupt_a_foreign_or_a_missing_result_naming_it() {
    let d = tempdir("campaign-bad-results");
    let file = campaign_in(&d.join("c"), &CAMPAIGN.replace("count = 3", "count = 1"));
    let out = d.join("out");
    // A quick look at the first runs, then the whole campaign into the same folder.
    run(&["--limit", "3"], &file, &out);
    assert_eq!(std::fs::read_dir(out.join("runs")).unwrap().count(), 3);
    run(&["--threads", "2", "--resume"], &file, &out);
    let mut ids: Vec<PathBuf> = std::fs::read_dir(out.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    ids.sort();
    let (a, b) = (&ids[0], &ids[1]);
    let good = std::fs::read(a).unwrap();
    // Corrupt: half a file.
    std::fs::write(a, &good[..good.len() / 2]).unwrap();
    let m = merge(&[&out], &d.join("m"));
    let err = String::from_utf8_lossy(&m.stderr).into_owned();
    assert!(
        !m.status.success() && err.contains(&a.display().to_string()),
        "{err}"
    );
    let status = ok(pida().args(["campaign", "status"]).arg(&out).output().unwrap());
    assert!(
        status.contains("corrupt") && status.contains(&a.display().to_string()),
        "{status}"
    );
    // Foreign: another run's result under this run's name.
    std::fs::copy(b, a).unwrap();
    let m = merge(&[&out], &d.join("m"));
    let err = String::from_utf8_lossy(&m.stderr).into_owned();
    assert!(
        !m.status.success() && err.contains(&a.display().to_string()),
        "{err}"
    );
    // Missing: refused unless --partial, which says how many.
    std::fs::remove_file(a).unwrap();
    let m = merge(&[&out], &d.join("m"));
    assert!(!m.status.success() && String::from_utf8_lossy(&m.stderr).contains("1 of"));
    ok(pida()
        .args(["campaign", "merge", "--partial"])
        .arg(&out)
        .arg("--out")
        .arg(d.join("m"))
        .output()
        .unwrap());
    let md = std::fs::read_to_string(d.join("m/summary.md")).unwrap();
    assert!(md.contains("(1 missing)"), "{md}");
    // A failed merge left nothing half-written, and did not destroy the earlier good one.
    assert!(
        std::fs::read_dir(d.join("m")).unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .contains(".tmp-"))
    );
    // Another campaign into the same folder is refused.
    let other = campaign_in(
        &d.join("c2"),
        &CAMPAIGN.replace("name = \"test\"", "name = \"other\""),
    );
    let o = pida()
        .args(["campaign", "run"])
        .arg(&other)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("another plan"));
}

#[test]
fn bad_campaign_files_are_refused_naming_the_key() {
    let d = tempdir("campaign-bad-files");
    for (edit, key) in [
        (CAMPAIGN.replace("seeds =", "sedes ="), "sedes"),
        (CAMPAIGN.replace(r#"["none", "ekf"]"#, "[]"), "`estimators`"),
        (
            CAMPAIGN.replace(r#""spiral""#, r#""spiral-typo""#),
            "`scenarios[1]`",
        ),
        (CAMPAIGN.replace("[-0.1, 0.1]", "[3.0, 3.0]"), "hover"),
        (CAMPAIGN.replace("ixx = {", "colour = {"), "`perturb.colour`"),
        (
            CAMPAIGN.replace("count = 3", "count = 100000000"),
            "`seeds.count`",
        ),
    ] {
        let f = campaign_in(&d.join(key.replace('`', "")), &edit);
        let o = pida().args(["campaign", "plan"]).arg(&f).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(!o.status.success() && err.contains(key), "{key}: {err}");
    }
}

#[test]
fn the_cluster_jobs_run_every_shard_with_resume() {
    let d = tempdir("campaign-jobs");
    let file = campaign_in(&d.join("c"), CAMPAIGN);
    let out = d.join("out");
    ok(pida()
        .args(["campaign", "slurm"])
        .arg(&file)
        .args(["--tasks", "4", "--cpus-per-task", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap());
    let script = std::fs::read_to_string(out.join("campaign.sbatch")).unwrap();
    assert!(out.join("slurm").is_dir(), "Slurm does not create its log folder");
    assert!(script.contains("#SBATCH --array=0-3") && script.contains("--cpus-per-task=2"));
    assert!(script.contains("--shard auto --shards 4 --resume"), "{script}");
    let k8s = ok(pida()
        .args(["campaign", "kubernetes"])
        .arg(&file)
        .args([
            "--tasks",
            "5",
            "--image",
            "registry.example/pida:1",
            "--claim",
            "results",
        ])
        .output()
        .unwrap());
    let v: serde_json::Value = serde_json::from_str(&k8s).unwrap();
    let job = &v["items"][1];
    assert_eq!(job["kind"], "Job");
    assert_eq!(job["spec"]["completionMode"], "Indexed");
    assert_eq!(job["spec"]["completions"], 5);
    let cmd: Vec<&str> = job["spec"]["template"]["spec"]["containers"][0]["command"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap())
        .collect();
    assert!(
        cmd.windows(4).any(|w| w == ["--shard", "auto", "--shards", "5"]),
        "{cmd:?}"
    );
    // The ConfigMap carries the campaign file as it is.
    assert_eq!(v["items"][0]["data"]["campaign.toml"], CAMPAIGN);
    // A Kubernetes task is its completion index: shard 4 of 5 flies plan positions 4, 9, …
    ok(pida()
        .args(["campaign", "run"])
        .arg(&file)
        .arg("--out")
        .arg(d.join("k8s"))
        .args(["--shard", "auto", "--shards", "5"])
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env("JOB_COMPLETION_INDEX", "4")
        .output()
        .unwrap());
    let n = std::fs::read_dir(d.join("k8s/runs")).unwrap().count();
    assert_eq!(n, (RUNS - 4).div_ceil(5));
}

/// The row of a Markdown summary under `heading` (up to the next heading of that level) whose
/// first two cells are `controller` and `estimator`, as (column, cell) pairs.
fn row(summary: &str, heading: &str, controller: &str, estimator: &str) -> Option<Vec<(String, String)>> {
    let level = heading.split(' ').next().unwrap_or_default();
    let section: Vec<&str> = summary
        .lines()
        .skip_while(|l| *l != heading)
        .skip(1)
        .take_while(|l| !(l.starts_with(level) && l.as_bytes().get(level.len()) == Some(&b' ')))
        .collect();
    let cells = |l: &str| -> Vec<String> {
        l.trim()
            .trim_matches('|')
            .split('|')
            .map(|c| c.trim().to_owned())
            .collect()
    };
    let header = cells(
        section
            .iter()
            .find(|l| l.starts_with("| controller | estimator |"))?,
    );
    let prefix = format!("| {controller} | {estimator} |");
    let row = cells(section.iter().find(|l| l.starts_with(&prefix))?);
    Some(header.into_iter().zip(row).collect())
}

#[test]
fn the_shipped_lineup_report_is_what_its_runs_give_when_flown_again() {
    // docs/campaign.md holds the merged summary of campaigns/lineup.toml. Its first 40 runs are the
    // step flown by PIDA without an estimator and with the KF over the 20 seeds: flown again here,
    // their rows are the committed ones, digit for digit.
    let d = tempdir("campaign-lineup");
    let file = root().join("campaigns/lineup.toml");
    run(&["--limit", "40"], &file, &d.join("out"));
    ok(pida()
        .args(["campaign", "merge", "--partial"])
        .arg(d.join("out"))
        .arg("--out")
        .arg(d.join("m"))
        .output()
        .unwrap());
    let mine = std::fs::read_to_string(d.join("m/summary.md")).unwrap();
    let doc = std::fs::read_to_string(root().join("docs/campaign.md")).unwrap();
    for estimator in ["none", "kf"] {
        let here = row(&mine, "## step", "pida", estimator).unwrap();
        assert_eq!(here[2], ("runs".to_owned(), "20".to_owned()));
        let committed = row(&doc, "### step", "pida", estimator)
            .unwrap_or_else(|| panic!("docs/campaign.md has no step row for pida / {estimator}"));
        // The committed table has the columns of every estimator (NEES): these runs' are a subset.
        for cell in &here {
            assert!(
                committed.contains(cell),
                "pida / {estimator} on the step: {cell:?} vs {committed:?}"
            );
        }
        assert!(here.len() >= 8, "{here:?}");
    }
}
