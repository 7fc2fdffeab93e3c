//! The shard runner's tests: sharding, resume, refusals, traces.

use super::*;

const FILE: &str = r#"
name = "t"
duration = 0.5
scenarios = ["step"]
controllers = ["pida", "cascade"]
estimators = ["none"]
seeds = { first = 1, count = 3 }
[perturb]
mass = { uniform = [-0.05, 0.05] }
"#;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pida-campaign-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn opts(s: &str, resume: bool, threads: usize) -> ShardOptions {
    ShardOptions {
        shard: Shard::parse_with(s, None, |_| None).unwrap(),
        limit: None,
        resume,
        threads,
        remote: None,
    }
}

#[test]
fn shards_write_the_runs_of_one_run_and_resume_skips_the_done() {
    let plan = Plan::from_toml_str(FILE, "t.toml").unwrap();
    let (one, three) = (tmp("one"), tmp("three"));
    let r = run_shard(&plan, &opts("0/1", false, 2), &one, &|| {}).unwrap();
    assert_eq!((r.runs, r.flown, r.skipped, r.failed.len()), (6, 6, 0, 0));
    for i in 0..3 {
        let r = run_shard(&plan, &opts(&format!("{i}/3"), false, 1), &three, &|| {}).unwrap();
        assert_eq!((r.flown, r.skipped), (2, 0));
    }
    for r in &plan.runs {
        let a = std::fs::read(result_path(&one, &r.id)).unwrap();
        let b = std::fs::read(result_path(&three, &r.id)).unwrap();
        assert_eq!(a, b, "run {} differs between 1 and 3 shards", r.id);
    }
    // A run lost (a killed shard) is the only one flown again on resume.
    std::fs::remove_file(result_path(&one, &plan.runs[4].id)).unwrap();
    std::fs::write(result_path(&one, &plan.runs[5].id), b"{not json").unwrap();
    let r = run_shard(&plan, &opts("0/1", true, 2), &one, &|| {}).unwrap();
    assert_eq!((r.flown, r.skipped), (2, 4));
    // A foreign file under a run's name is refused naming it.
    let foreign = one.join("runs").join("0000000000000000.json");
    std::fs::copy(result_path(&one, &plan.runs[0].id), &foreign).unwrap();
    let e = read_result(&foreign).unwrap_err().to_string();
    assert!(e.contains("0000000000000000.json"), "{e}");
    // Another plan into the same folder is refused.
    let other = Plan::from_toml_str(&FILE.replace("count = 3", "count = 2"), "t.toml").unwrap();
    let e = run_shard(&other, &opts("0/1", true, 1), &one, &|| {}).unwrap_err();
    assert!(e.to_string().contains("another plan"), "{e}");
    let _ = std::fs::remove_dir_all(&one);
    let _ = std::fs::remove_dir_all(&three);
}

#[test]
fn a_hidden_sensor_noise_makes_the_ekf_overconfident() {
    // The same flights with every sensor's σ doubled and the EKF told the nominal σ: its error
    // grows and its stated σ do not, so its NEES (12 when honest) grows, about fourfold.
    let text = r#"
name = "noise"
duration = 4.0
scenarios = ["step"]
controllers = ["cascade"]
estimators = ["ekf"]
seeds = { first = 1, count = 3 }
[perturb]
sensor_noise = { list = [0.0, 1.0] }
"#;
    let plan = Plan::from_toml_str(text, "t.toml").unwrap();
    let nees = |k: f64| -> f64 {
        let v: Vec<f64> = plan
            .runs
            .iter()
            .filter(|r| r.perturbation["sensor_noise"] == k)
            .map(|r| fly_run("noise", r).unwrap().estimator_nees.unwrap())
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (honest, hidden) = (nees(0.0), nees(1.0));
    assert!(honest < 24.0, "nominal NEES {honest}");
    assert!(
        hidden > 2.5 * honest,
        "doubled σ, told nominal: NEES {hidden} vs {honest}"
    );
}

#[test]
fn shards_parse_from_the_command_line_and_the_cluster() {
    let none = |_: &str| None;
    assert_eq!(
        Shard::parse_with("2/4", None, none),
        Ok(Shard { index: 2, count: 4 })
    );
    assert!(Shard::parse_with("4/4", None, none).is_err());
    assert!(Shard::parse_with("1", None, none).is_err());
    assert!(Shard::parse_with("auto", None, none).is_err());
    assert!(Shard::parse_with("1/4", Some(3), none).is_err());
    let slurm = |k: &str| match k {
        "SLURM_ARRAY_TASK_ID" => Some("3".to_owned()),
        "SLURM_ARRAY_TASK_COUNT" => Some("4".to_owned()),
        _ => None,
    };
    assert_eq!(
        Shard::parse_with("auto", None, slurm),
        Ok(Shard { index: 3, count: 4 })
    );
    // A task resubmitted alone (`sbatch --array=3`) sees a count of 1: --shards says 4.
    let alone = |k: &str| match k {
        "SLURM_ARRAY_TASK_ID" => Some("3".to_owned()),
        "SLURM_ARRAY_TASK_COUNT" => Some("1".to_owned()),
        _ => None,
    };
    assert!(Shard::parse_with("auto", None, alone).is_err());
    assert_eq!(
        Shard::parse_with("auto", Some(4), alone),
        Ok(Shard { index: 3, count: 4 })
    );
    let k8s = |k: &str| (k == "JOB_COMPLETION_INDEX").then(|| "1".to_owned());
    assert_eq!(
        Shard::parse_with("auto/2", None, k8s),
        Ok(Shard { index: 1, count: 2 })
    );
}

/// A campaign with `traces` keeps each run's CSV every N steps beside its result: the columns and
/// rows `pida fly --csv-every N` writes of the same flight (flown again here, apart), and a
/// missing trace is flown again by `--resume`.
#[test]
fn traces_are_the_flights_csv_every_n_steps_and_resume_restores_a_lost_one() {
    use std::io::Read as _;
    // A TOML key of the top level comes before the first table.
    let text = FILE.replacen("name = \"t\"", "name = \"t\"\ntraces = { every = 100 }", 1);
    let plan = Plan::from_toml_str(&text, "t.toml").unwrap();
    assert_eq!(plan.traces, Some(100));
    let out = tmp("traces");
    let r = run_shard(&plan, &opts("0/1", false, 2), &out, &|| {}).unwrap();
    assert_eq!(r.flown, 6);
    for run in &plan.runs {
        let mut csv = String::new();
        flate2::read::GzDecoder::new(std::fs::File::open(trace_path(&out, &run.id)).unwrap())
            .read_to_string(&mut csv)
            .unwrap();
        // 0.5 s at 1 kHz: steps 0, 100, …, 500, and the header.
        assert_eq!(csv.lines().count(), 7, "{csv}");
        let mut episode = sim::Episode::flying(&run.scenario, &run.gains, run.seed, run.estimator).unwrap();
        let mut samples = Vec::new();
        episode.run(|s| samples.push(*s));
        let fly_csv = out.join(format!("{}-fly.csv", run.id));
        let files = crate::output::Files {
            every: 100,
            gzip: false,
            mcap_per_flight: false,
        };
        crate::fly::write_csv(&fly_csv, &samples, files).unwrap();
        assert_eq!(csv, std::fs::read_to_string(&fly_csv).unwrap(), "run {}", run.id);
    }
    std::fs::remove_file(trace_path(&out, &plan.runs[4].id)).unwrap();
    let r = run_shard(&plan, &opts("0/1", true, 1), &out, &|| {}).unwrap();
    assert_eq!((r.flown, r.skipped), (1, 5));
    assert!(trace_path(&out, &plan.runs[4].id).is_file());
    let _ = std::fs::remove_dir_all(&out);
    // A trace too long for one run, and none at all, are refused naming the key.
    let err = |t: &str| Plan::from_toml_str(t, "t.toml").unwrap_err().to_string();
    let e = err(&text.replace("every = 100", "every = 0"));
    assert!(e.contains("`traces.every`"), "{e}");
    let long = text
        .replace("duration = 0.5", "duration = 100.0")
        .replace("every = 100", "every = 1");
    let e = err(&long);
    assert!(e.contains("`traces.every`") && e.contains("100001 rows"), "{e}");
}
