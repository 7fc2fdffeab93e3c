//! `pida bench handover`: what hot swap costs. (1) The checkpoints' share of a step: the 60 s
//! spiral with the GF, all peers in this process over zenoh (binary steps, so the step is as short
//! as it gets and the share as large), checkpoints every 1,000 steps against never, alternated three
//! times; the ratio of the medians. (2) The pause of a handover: `--kills` three-process runs of a
//! 20 s spiral, the controller killed (SIGKILL) at a different time in each and a new `pida peer
//! controller` started at once; the pause is the bridge's, from the death seen to the run going on,
//! and every run's CSV is checked against the in-process run (a handover that changed a bit fails
//! the benchmark).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use bridge::protocol::Encoding;
use controller::{ControllerGains, PidaGains};
use flight::{Result, bail};
use scenario::Scenario;
use sim::EstimatorKind;
use sim::lineup::median;

use flight::lockstep::{LockstepArgs, fly_zenoh};

/// Runs the benchmark, prints it, writes `<out>/bench_handover.json`.
pub fn run(out: &Path, kills: usize) -> Result<()> {
    if kills == 0 {
        bail!("--kills must be at least 1");
    }
    std::fs::create_dir_all(out)?;
    let sc = Scenario::load("spiral")?;
    let gains = ControllerGains::Pida(PidaGains::paper());
    let (mut on, mut off) = (Vec::new(), Vec::new());
    for _ in 0..3 {
        for (every, into) in [(bridge::peer::DEFAULT_CHECKPOINT_EVERY, &mut on), (0, &mut off)] {
            let args = LockstepArgs {
                encoding: Encoding::Binary,
                checkpoint_every: every,
                ..Default::default()
            };
            let (r, _) = fly_zenoh(&sc, &gains, sc.seed, EstimatorKind::Gf, &args, |_| {})?;
            into.push(r.wall.as_secs_f64() * 1e6 / r.samples as f64);
        }
    }
    let (us_on, us_off) = (median(on.clone()), median(off.clone()));
    let overhead = us_on / us_off - 1.0;

    let exe = std::env::current_exe()?;
    let work = std::env::temp_dir().join(format!("pida-bench-handover-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work)?;
    let mut short = sc.clone();
    short.duration = 20.0;
    let sc_path = work.join("spiral.toml");
    std::fs::write(&sc_path, toml::to_string(&short)?)?;
    let direct = work.join("direct");
    let o = Command::new(&exe)
        .arg("fly")
        .arg(&sc_path)
        .args(["--estimator", "gf", "--transport", "in-process", "--out"])
        .arg(&direct)
        .output()?;
    if !o.status.success() {
        bail!(
            "the in-process reference failed: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let reference = std::fs::read(direct.join("spiral_gf.csv"))?;
    let mut pauses = Vec::new();
    let mut outages = Vec::new();
    let mut rows = Vec::new();
    for i in 0..kills {
        let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
        let ep = format!("tcp/127.0.0.1:{port}");
        let run = format!("bench-handover-{i}");
        let dir = work.join(&run);
        let quiet = |c: &mut Command| {
            c.stdout(Stdio::null()).stderr(Stdio::null());
        };
        let mut b = Command::new(&exe);
        b.arg("bridge")
            .arg(&sc_path)
            .args(["--estimator", "gf", "--run-id", &run, "--listen", &ep, "--out"])
            .arg(&dir);
        quiet(&mut b);
        let mut bridge = b.spawn()?;
        let peer = |role: &str| -> Result<std::process::Child> {
            let mut c = Command::new(&exe);
            c.args(["peer", role, "--run-id", &run, "--connect", &ep]);
            quiet(&mut c);
            Ok(c.spawn()?)
        };
        let mut est = peer("estimator")?;
        let mut ctl = peer("controller")?;
        std::thread::sleep(Duration::from_millis(1500 + 137 * i as u64));
        let killed = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)?
            .as_secs_f64();
        ctl.kill()?;
        let _ = ctl.wait();
        let mut next = peer("controller")?;
        let status = bridge.wait()?;
        let _ = est.wait();
        let _ = next.wait();
        if !status.success() {
            bail!("run {run}: the bridge failed after the kill");
        }
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("spiral_gf_lockstep.json"))?)?;
        let Some(h) = summary["handovers"].get(0).cloned() else {
            bail!("run {run}: no handover (the kill came after the end?)");
        };
        let identical = std::fs::read(dir.join("spiral_gf.csv"))? == reference;
        if !identical {
            bail!("run {run}: the CSV after the handover differs from the in-process run");
        }
        let pause = h["pause_s"].as_f64().unwrap_or(f64::NAN);
        let outage = h["resumed_unix_s"].as_f64().unwrap_or(f64::NAN) - killed;
        pauses.push(pause);
        outages.push(outage);
        println!(
            "kill {i}: handover at step {}, {} inputs replayed, paused {pause:.3} s after the death was seen, \
             {outage:.3} s after the kill (replacement start-up included), CSV identical",
            h["k"], h["replayed"]
        );
        rows.push(h);
    }
    let _ = std::fs::remove_dir_all(&work);
    let pause_med = median(pauses.clone());
    let outage_med = median(outages.clone());
    println!(
        "checkpoints every {} steps: {us_on:.2} µs/step against {us_off:.2} without ({:+.1} %; runs {on:.2?} / {off:.2?})",
        bridge::peer::DEFAULT_CHECKPOINT_EVERY,
        overhead * 100.0
    );
    println!(
        "handover pause over {kills} kills: median {pause_med:.3} s (min {:.3}, max {:.3})",
        pauses.iter().copied().fold(f64::INFINITY, f64::min),
        pauses.iter().copied().fold(0.0, f64::max)
    );
    println!(
        "from the kill to the run going on (a new `pida peer` process started at the kill): median {outage_med:.3} s \
         (min {:.3}, max {:.3})",
        outages.iter().copied().fold(f64::INFINITY, f64::min),
        outages.iter().copied().fold(0.0, f64::max)
    );
    let json = serde_json::json!({
        "checkpoint_every": bridge::peer::DEFAULT_CHECKPOINT_EVERY,
        "us_per_step_with_checkpoints": on,
        "us_per_step_without": off,
        "checkpoint_overhead": overhead,
        "handovers": rows,
        "pause_median_s": pause_med,
        "kill_to_resume_s": outages,
        "kill_to_resume_median_s": outage_med,
    });
    let path = out.join("bench_handover.json");
    flight::write_atomic(&path, serde_json::to_string_pretty(&json)?)?;
    println!("wrote {}", path.display());
    Ok(())
}
