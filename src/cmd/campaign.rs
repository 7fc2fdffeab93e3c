//! `pida campaign`: plan, run, check and merge a campaign; write its Slurm or Kubernetes job.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use flight::campaign::{self, JobSpec, Plan, Shard, ShardOptions};

/// `pida campaign`'s verbs.
#[derive(clap::Subcommand)]
pub enum CampaignCommand {
    /// Plan a campaign file: how many runs, along which axes, and their ids (`--ids`: every one).
    Plan(PlanArgs),
    /// Fly a shard of a campaign (all of it by default) across the cores, one result file per run
    /// in `--out/runs/`, written atomically: a killed run loses only the runs it had in flight.
    Run(RunArgs),
    /// What a results folder holds of its plan: done, failed (and why), corrupt, missing.
    Status(StatusArgs),
    /// Merge results folders (the shards' own, or one they shared) into results.parquet,
    /// results.csv and summary.md, byte-identical whatever the shards, their order or where they ran.
    Merge(MergeArgs),
    /// Draw a merged campaign's comparison figures: per scenario and metric, a box per controller
    /// and estimator over the seeds and perturbations.
    Report(ReportArgs),
    /// Write the sbatch script of the campaign as a Slurm job array (one task per shard, each
    /// resuming), and create its log folder.
    Slurm(SlurmArgs),
    /// Write the campaign as a Kubernetes Indexed Job (JSON for `kubectl apply -f`): a ConfigMap
    /// with the campaign file and the Job, one completion index per shard, results on a shared claim.
    Kubernetes(KubernetesArgs),
}

/// `pida campaign plan`.
#[derive(clap::Args)]
pub struct PlanArgs {
    /// The campaign file (TOML; see docs/campaign.md).
    pub file: PathBuf,
    /// Print every run's id and axes, one per line, in plan order.
    #[arg(long)]
    pub ids: bool,
}

/// `pida campaign run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// The campaign file.
    pub file: PathBuf,
    /// The results folder (shared by every shard of the campaign).
    #[arg(long)]
    pub out: PathBuf,
    /// `I/N`: plan positions I, I+N, I+2N, … (0 <= I < N); `auto`: I from SLURM_ARRAY_TASK_ID or
    /// JOB_COMPLETION_INDEX, N from --shards or SLURM_ARRAY_TASK_COUNT.
    #[arg(long, default_value = "0/1")]
    pub shard: String,
    /// The shard count, for `--shard auto`.
    #[arg(long)]
    pub shards: Option<usize>,
    /// The plan's first K runs only (a quick look before the whole campaign).
    #[arg(long)]
    pub limit: Option<usize>,
    /// Skip the runs whose valid result is already in --out (after a kill or a lost node).
    #[arg(long)]
    pub resume: bool,
    /// Runs flown side by side on this machine (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Fly runs on the `pida worker`s of the zenoh network too, beside this machine's threads:
    /// `auto` (whoever is present when the shard starts) or N (wait for N first). The results are
    /// byte-identical to a local run; a worker that dies or falls silent has its runs flown again
    /// elsewhere.
    #[arg(long)]
    pub workers: Option<bridge::workers::Workers>,
    /// Longest wait for one run flown by a worker before it is given to someone else, s.
    #[arg(long, default_value_t = 600.0, value_name = "S")]
    pub worker_timeout: f64,
    /// zenoh configuration (with --workers).
    #[command(flatten)]
    pub zenoh: flight::lockstep::ZenohArgs,
}

/// `pida campaign status`.
#[derive(clap::Args)]
pub struct StatusArgs {
    /// The results folder.
    pub dir: PathBuf,
    /// Exit with code 1 unless every run is done (for scripts).
    #[arg(long)]
    pub check: bool,
}

/// `pida campaign merge`.
#[derive(clap::Args)]
pub struct MergeArgs {
    /// Results folders of one campaign.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Where results.parquet, results.csv and summary.md go.
    #[arg(long)]
    pub out: PathBuf,
    /// Merge although some runs have no result (they are counted in summary.md).
    #[arg(long)]
    pub partial: bool,
}

/// `pida campaign report`.
#[derive(clap::Args)]
pub struct ReportArgs {
    /// A merged campaign (the --out of `pida campaign merge`).
    pub merged: PathBuf,
    /// Where figures/ goes (default: the merged folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// What both cluster jobs take.
#[derive(clap::Args)]
pub struct JobArgs {
    /// The campaign file.
    pub file: PathBuf,
    /// Tasks (shards) of the job.
    #[arg(long)]
    pub tasks: usize,
    /// CPUs per task (each task flies this many runs side by side).
    #[arg(long, default_value_t = 1)]
    pub cpus_per_task: usize,
}

/// `pida campaign slurm`.
#[derive(clap::Args)]
pub struct SlurmArgs {
    #[command(flatten)]
    pub job: JobArgs,
    /// The results folder, on a file system every node sees.
    #[arg(long)]
    pub out: PathBuf,
    /// The `pida` the nodes run (default: this one).
    #[arg(long)]
    pub pida: Option<PathBuf>,
    /// The partition (default: the cluster's).
    #[arg(long)]
    pub partition: Option<String>,
    /// Time limit per task, e.g. 02:00:00 (default: the partition's).
    #[arg(long)]
    pub time: Option<String>,
    /// Where the script goes (default: <out>/campaign.sbatch).
    #[arg(long)]
    pub script: Option<PathBuf>,
}

/// `pida campaign kubernetes`.
#[derive(clap::Args)]
pub struct KubernetesArgs {
    #[command(flatten)]
    pub job: JobArgs,
    /// The container image with `pida` on its PATH (and any scenario or gains file the campaign
    /// names, at the same relative path).
    #[arg(long)]
    pub image: String,
    /// The PersistentVolumeClaim (ReadWriteMany) the results go to, mounted at /results.
    #[arg(long)]
    pub claim: String,
    /// Where the manifest goes (default: standard output).
    #[arg(long)]
    pub manifest: Option<PathBuf>,
}

/// Runs one campaign verb.
pub fn run(c: CampaignCommand) -> Result<()> {
    match c {
        CampaignCommand::Plan(a) => plan(&a),
        CampaignCommand::Run(a) => fly(&a),
        CampaignCommand::Status(a) => status(&a),
        CampaignCommand::Merge(a) => merge(&a),
        CampaignCommand::Report(a) => {
            let files = campaign::report(&a.merged, a.out.as_deref().unwrap_or(&a.merged))?;
            println!(
                "{} figures -> {}",
                files.len(),
                a.out.as_deref().unwrap_or(&a.merged).join("figures").display()
            );
            Ok(())
        }
        CampaignCommand::Slurm(a) => slurm(&a),
        CampaignCommand::Kubernetes(a) => kubernetes(&a),
    }
}

fn load(file: &Path) -> Result<Plan> {
    Ok(Plan::from_path(file)?)
}

fn plan(a: &PlanArgs) -> Result<()> {
    let p = load(&a.file)?;
    let mut axes: [std::collections::BTreeSet<String>; 4] = Default::default();
    for r in &p.runs {
        axes[0].insert(r.scenario.name.clone());
        axes[1].insert(r.gains.kind().name().to_owned());
        axes[2].insert(r.estimator.name().to_owned());
        axes[3].insert(r.seed.to_string());
    }
    println!("campaign `{}`: {} runs", p.name, p.runs.len());
    for (name, set) in ["scenarios", "controllers", "estimators"].iter().zip(&axes) {
        println!("  {name}: {}", set.iter().cloned().collect::<Vec<_>>().join(", "));
    }
    println!("  seeds: {}", axes[3].len());
    if let Some(r) = p.runs.first()
        && !r.perturbation.is_empty()
    {
        println!(
            "  perturbed: {}",
            r.perturbation.keys().cloned().collect::<Vec<_>>().join(", ")
        );
    }
    if a.ids {
        use std::io::Write as _;
        let mut w = std::io::BufWriter::new(std::io::stdout().lock());
        for r in &p.runs {
            let perturbation: Vec<String> = r.perturbation.iter().map(|(k, v)| format!("{k}={v}")).collect();
            let line = writeln!(
                w,
                "{} {} {} {} seed={} {}",
                r.id,
                r.scenario.name,
                r.gains.kind().name(),
                r.estimator.name(),
                r.seed,
                perturbation.join(" ")
            );
            // A reader that stopped (`| head`) ends the listing, not the process with a panic.
            if let Err(e) = line {
                return if e.kind() == std::io::ErrorKind::BrokenPipe {
                    Ok(())
                } else {
                    Err(e.into())
                };
            }
        }
        if let Err(e) = w.flush()
            && e.kind() != std::io::ErrorKind::BrokenPipe
        {
            return Err(e.into());
        }
    }
    Ok(())
}

fn fly(a: &RunArgs) -> Result<()> {
    let p = load(&a.file)?;
    let shard = Shard::parse(&a.shard, a.shards).map_err(anyhow::Error::msg)?;
    let threads = a
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let remote = match a.workers {
        None => None,
        Some(workers) => Some(campaign::run::Remote {
            zenoh: a.zenoh.options(),
            workers,
            timeout: std::time::Duration::try_from_secs_f64(a.worker_timeout)
                .ok()
                .filter(|t| !t.is_zero())
                .ok_or_else(|| anyhow::anyhow!("--worker-timeout must be a positive number of seconds"))?,
        }),
    };
    let o = ShardOptions {
        shard,
        limit: a.limit,
        resume: a.resume,
        threads,
        remote,
    };
    let total = p.runs.len().min(a.limit.unwrap_or(usize::MAX));
    let mine = (total + shard.count - 1 - shard.index) / shard.count;
    let bar = indicatif::ProgressBar::new(mine as u64)
        .with_message(format!("shard {}/{}", shard.index, shard.count));
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} runs, {eta} left")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let start = std::time::Instant::now();
    // In a batch job's log (no terminal: the bar draws nothing) a line at every tenth instead.
    let logged = !std::io::IsTerminal::is_terminal(&std::io::stderr());
    let done = std::sync::atomic::AtomicUsize::new(0);
    let on_done = || {
        bar.inc(1);
        let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        if logged && mine > 0 && (k * 10 / mine) > ((k - 1) * 10 / mine) {
            eprintln!(
                "campaign `{}` shard {}/{}: {k} flown (of {mine} in the shard) in {:.0} s",
                p.name,
                shard.index,
                shard.count,
                start.elapsed().as_secs_f64()
            );
        }
    };
    let r = campaign::run_shard(&p, &o, &a.out, &on_done)?;
    bar.finish_and_clear();
    println!(
        "campaign `{}` shard {}/{}: {} runs, {} flown, {} already done, {} failed, in {:.1} s on {threads} threads -> {}",
        p.name,
        shard.index,
        shard.count,
        r.runs,
        r.flown,
        r.skipped,
        r.failed.len(),
        start.elapsed().as_secs_f64(),
        a.out.display()
    );
    if let Some((present, remote, redispatched)) = &r.workers {
        println!(
            "  workers present: {present:?}; {remote} runs flown by workers, {redispatched} given back to the queue"
        );
    }
    for (id, why) in &r.failed {
        eprintln!("  failed {id}: {why}");
    }
    if !r.failed.is_empty() {
        bail!(
            "{} runs could not be flown (written down in {}/runs/<id>.failed)",
            r.failed.len(),
            a.out.display()
        );
    }
    Ok(())
}

fn status(a: &StatusArgs) -> Result<()> {
    let s = campaign::status(&a.dir)?;
    let n = s.manifest.runs.len();
    println!(
        "campaign `{}` in {}: {} of {n} runs done, {} failed, {} corrupt, {} missing{}",
        s.manifest.campaign,
        a.dir.display(),
        s.done,
        s.failed.len(),
        s.corrupt.len(),
        s.missing.len(),
        if s.complete() { " (complete)" } else { "" }
    );
    for (id, why) in &s.failed {
        println!("  failed {id}: {why}");
    }
    for (p, why) in &s.corrupt {
        println!("  corrupt {}: {why}", p.display());
    }
    for id in s.missing.iter().take(20) {
        println!("  missing {id}");
    }
    if s.missing.len() > 20 {
        println!("  … and {} more missing", s.missing.len() - 20);
    }
    for p in &s.foreign {
        println!("  not of this plan: {}", p.display());
    }
    if a.check && !s.complete() {
        bail!("{} of {n} runs are not done", n - s.done);
    }
    Ok(())
}

fn merge(a: &MergeArgs) -> Result<()> {
    let m = campaign::merge(&a.dirs, &a.out, a.partial)?;
    println!(
        "merged {} runs{} -> {}",
        m.rows,
        if m.missing > 0 {
            format!(" ({} missing)", m.missing)
        } else {
            String::new()
        },
        m.files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

/// A path as the nodes see it: absolute (the job does not run where it was written).
fn absolute(p: &Path) -> Result<String> {
    let abs = std::path::absolute(p).with_context(|| format!("resolving {}", p.display()))?;
    Ok(abs.display().to_string())
}

fn spec(j: &JobArgs, out: &str, pida: String) -> Result<JobSpec> {
    if j.tasks == 0 || j.tasks > 1_000_000 {
        bail!("--tasks {}: between 1 and 1000000", j.tasks);
    }
    if j.cpus_per_task == 0 {
        bail!("--cpus-per-task 0: at least 1");
    }
    Ok(JobSpec {
        tasks: j.tasks,
        cpus_per_task: j.cpus_per_task,
        pida,
        campaign: absolute(&j.file)?,
        out: out.to_owned(),
        partition: None,
        time: None,
    })
}

fn slurm(a: &SlurmArgs) -> Result<()> {
    let p = load(&a.job.file)?;
    let pida = match &a.pida {
        Some(p) => absolute(p)?,
        None => std::env::current_exe()
            .context("finding this pida")?
            .display()
            .to_string(),
    };
    let out = absolute(&a.out)?;
    let mut s = spec(&a.job, &out, pida)?;
    s.partition = a.partition.clone();
    s.time = a.time.clone();
    let logs = a.out.join("slurm");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let script = a.script.clone().unwrap_or_else(|| a.out.join("campaign.sbatch"));
    flight::write_atomic(&script, campaign::slurm_script(&p, &s))?;
    println!(
        "{}: {} runs in {} tasks; submit with `sbatch {}` (again, as it is, to resume)",
        script.display(),
        p.runs.len(),
        s.tasks,
        script.display()
    );
    Ok(())
}

fn kubernetes(a: &KubernetesArgs) -> Result<()> {
    let p = load(&a.job.file)?;
    let text =
        std::fs::read_to_string(&a.job.file).with_context(|| format!("reading {}", a.job.file.display()))?;
    let s = spec(&a.job, "/results", "pida".to_owned())?;
    let manifest = campaign::kubernetes_job(&p, &s, &a.image, &a.claim, &text);
    match &a.manifest {
        Some(path) => {
            flight::write_atomic(path, manifest)?;
            eprintln!(
                "{}: apply with `kubectl apply -f {}`",
                path.display(),
                path.display()
            );
        }
        None => print!("{manifest}"),
    }
    Ok(())
}
