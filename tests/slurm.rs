//! A campaign on a real Slurm: Debian's slurm-wlm and munge on this machine (scripts/slurm.sh, as
//! root), the job array `pida campaign slurm` writes submitted with sbatch, one task cancelled
//! mid-way, the same script submitted again, and the merged table equal to the local run's byte for
//! byte. Skipped only when not root (installing and starting Slurm needs it), and then said so.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use support::{MissingPrivilege, ok, pida, root, skip, tempdir};

/// 2 × 2 × 2 × 6 = 48 runs of 3 s, ±10 % mass; the Genetic Filter's runs take long enough
/// (about 0.3 s each) for a task to be cancelled mid-way.
const CAMPAIGN: &str = r#"
name = "slurm-test"
duration = 3.0
scenarios = ["step", "spiral"]
controllers = ["pida", "cascade"]
estimators = ["gf", "ekf"]
seeds = { first = 1, count = 6 }
[perturb]
mass = { uniform = [-0.1, 0.1] }
"#;
const TASKS: usize = 4;
const LIMIT: Duration = Duration::from_secs(600);

/// The cluster, stopped when the test ends however it ends.
struct Cluster(PathBuf);

impl Cluster {
    fn cmd(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", self.0.join("slurm.conf"));
        c
    }

    /// Submits `script`; the job id.
    fn submit(&self, script: &Path) -> String {
        let o = ok(self.cmd("sbatch").arg("--parsable").arg(script).output().unwrap());
        o.trim().split(';').next().unwrap().to_owned()
    }

    /// The job's tasks still queued or running.
    fn queued(&self, job: &str) -> usize {
        let o = self
            .cmd("squeue")
            .args(["-h", "-r", "-j", job, "-o", "%i"])
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter(|l| !l.trim().is_empty())
            .count()
    }

    fn wait(&self, job: &str) {
        let start = Instant::now();
        // squeue may not list a job submitted a moment ago: wait for it to appear or end.
        std::thread::sleep(Duration::from_millis(500));
        while self.queued(job) > 0 {
            assert!(start.elapsed() < LIMIT, "job {job} still queued after {LIMIT:?}");
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(root().join("scripts/slurm.sh"))
            .arg("down")
            .arg(&self.0)
            .status();
    }
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

#[test]
fn a_job_array_with_a_task_killed_and_resubmitted_merges_to_the_local_table() {
    if !is_root() {
        skip("slurm", MissingPrivilege::NotRootForSlurm);
        return;
    }
    let d = tempdir("slurm");
    let file = d.join("campaign.toml");
    std::fs::write(&file, CAMPAIGN).unwrap();

    // The local run, on every core of this machine.
    let t = Instant::now();
    ok(pida()
        .args(["campaign", "run"])
        .arg(&file)
        .arg("--out")
        .arg(d.join("local"))
        .output()
        .unwrap());
    let local = t.elapsed();
    ok(pida()
        .args(["campaign", "merge"])
        .arg(d.join("local"))
        .arg("--out")
        .arg(d.join("merged-local"))
        .output()
        .unwrap());

    let up = Command::new("bash")
        .arg(root().join("scripts/slurm.sh"))
        .arg("up")
        .arg(d.join("cluster"))
        .output()
        .unwrap();
    let cluster = Cluster(d.join("cluster"));
    assert!(
        up.status.success(),
        "{}{}",
        String::from_utf8_lossy(&up.stdout),
        String::from_utf8_lossy(&up.stderr)
    );

    let shared = d.join("shared");
    ok(pida()
        .args(["campaign", "slurm"])
        .arg(&file)
        .args(["--tasks", &TASKS.to_string(), "--cpus-per-task", "1", "--out"])
        .arg(&shared)
        .output()
        .unwrap());
    let script = shared.join("campaign.sbatch");
    // Task 2's runs: plan positions 2, 6, 10, …
    let plan = ok(pida()
        .args(["campaign", "plan", "--ids"])
        .arg(&file)
        .output()
        .unwrap());
    let ids: Vec<String> = plan
        .lines()
        .filter(|l| l.len() > 17 && l.as_bytes()[16] == b' ')
        .map(|l| l[..16].to_owned())
        .collect();
    assert_eq!(ids.len(), 48);
    let task2: Vec<&String> = ids.iter().skip(2).step_by(TASKS).collect();
    let done2 = || {
        task2
            .iter()
            .filter(|id| shared.join("runs").join(format!("{id}.json")).exists())
            .count()
    };

    let t = Instant::now();
    let job = cluster.submit(&script);
    let start = Instant::now();
    while done2() < 2 {
        assert!(start.elapsed() < LIMIT, "task 2 wrote no results in {LIMIT:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
    ok(cluster.cmd("scancel").arg(format!("{job}_2")).output().unwrap());
    cluster.wait(&job);
    let first = t.elapsed();
    let lost = task2.len() - done2();
    assert!(lost > 0, "task 2 finished before it was cancelled");
    let status = pida()
        .args(["campaign", "status", "--check"])
        .arg(&shared)
        .output()
        .unwrap();
    assert!(!status.status.success(), "runs are missing after the cancel");

    // Submitted again as it is: every task resumes, and only task 2's lost runs are flown.
    let t = Instant::now();
    let again = cluster.submit(&script);
    cluster.wait(&again);
    let second = t.elapsed();
    ok(pida()
        .args(["campaign", "status", "--check"])
        .arg(&shared)
        .output()
        .unwrap());
    ok(pida()
        .args(["campaign", "merge"])
        .arg(&shared)
        .arg("--out")
        .arg(d.join("merged-slurm"))
        .output()
        .unwrap());
    for f in ["results.parquet", "results.csv", "summary.md"] {
        let a = std::fs::read(d.join("merged-local").join(f)).unwrap();
        let b = std::fs::read(d.join("merged-slurm").join(f)).unwrap();
        assert!(a == b, "{f}: the Slurm run's table differs from the local one");
    }
    // Every task logged where the script said.
    let logs: Vec<PathBuf> = std::fs::read_dir(shared.join("slurm"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert!(logs.len() >= TASKS, "{} task logs", logs.len());
    // A batch log shows the progress (no terminal there for a bar).
    let progress = logs.iter().any(|l| {
        std::fs::read_to_string(l)
            .unwrap_or_default()
            .contains("flown (of 12 in the shard)")
    });
    assert!(progress, "no progress line in the task logs");
    println!(
        "slurm: local {:.1} s; array with task 2 cancelled {:.1} s ({lost} runs lost), resubmitted {:.1} s",
        local.as_secs_f64(),
        first.as_secs_f64(),
        second.as_secs_f64()
    );
}
