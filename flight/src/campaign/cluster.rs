//! A campaign as the job of the cluster engine users already run: a Slurm job array
//! ([`slurm_script`]) or a Kubernetes Indexed Job ([`kubernetes_job`]), one task per shard, each
//! `pida campaign run --shard auto --resume`: a task killed, preempted or lost with its node is
//! resubmitted as it was and flies only what it had not finished.

use std::path::Path;

use super::plan::Plan;

/// What a cluster job of a campaign needs besides its plan.
#[derive(Debug, Clone)]
pub struct JobSpec {
    /// Tasks (shards) of the array.
    pub tasks: usize,
    /// CPUs per task: each task flies this many runs side by side.
    pub cpus_per_task: usize,
    /// The `pida` the tasks run (as the nodes see it).
    pub pida: String,
    /// The campaign file (as the nodes see it).
    pub campaign: String,
    /// The results folder (shared by the tasks, as the nodes see it).
    pub out: String,
    /// Slurm: the partition (default: the cluster's).
    pub partition: Option<String>,
    /// Slurm: the time limit per task (`HH:MM:SS`, default: the partition's).
    pub time: Option<String>,
}

/// A word for a shell script: quoted unless it is plainly safe.
fn sh(word: &str) -> String {
    if !word.is_empty()
        && word
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@%".contains(c))
    {
        word.to_owned()
    } else {
        format!("'{}'", word.replace('\'', r"'\''"))
    }
}

/// A job name from the campaign's name (letters, digits, `-`).
fn job_name(plan: &Plan) -> String {
    let n: String = plan
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    format!("pida-{}", n.trim_matches('-')).chars().take(63).collect()
}

/// The sbatch script of `plan` as a job array of `spec.tasks` tasks. Its log files go to
/// `<out>/slurm/` (the caller creates it: Slurm does not).
pub fn slurm_script(plan: &Plan, spec: &JobSpec) -> String {
    let mut s = String::from("#!/bin/bash\n");
    s.push_str(&format!(
        "# pida campaign `{}`: {} runs in {} shards, one task each (written by `pida campaign slurm`).\n\
         # Submit with `sbatch` this file. After a task failed, was cancelled or lost its node, submit it\n\
         # again as it is: every task resumes (a run whose result is in the results folder is skipped),\n\
         # so only the lost runs are flown again. `pida campaign status {}` says what is left;\n\
         # `pida campaign merge {} --out DIR` builds the table.\n",
        plan.name,
        plan.runs.len(),
        spec.tasks,
        sh(&spec.out),
        sh(&spec.out),
    ));
    s.push_str(&format!("#SBATCH --job-name={}\n", job_name(plan)));
    s.push_str(&format!("#SBATCH --array=0-{}\n", spec.tasks.saturating_sub(1)));
    s.push_str("#SBATCH --ntasks=1\n");
    s.push_str(&format!("#SBATCH --cpus-per-task={}\n", spec.cpus_per_task));
    s.push_str(&format!("#SBATCH --output={}/slurm/%A_%a.log\n", spec.out));
    if let Some(p) = &spec.partition {
        s.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    if let Some(t) = &spec.time {
        s.push_str(&format!("#SBATCH --time={t}\n"));
    }
    s.push_str("set -euo pipefail\n");
    // --shards: a task resubmitted alone (`sbatch --array=2`) sees SLURM_ARRAY_TASK_COUNT=1.
    s.push_str(&format!(
        "exec {} campaign run {} --out {} --shard auto --shards {} --resume --threads \"${{SLURM_CPUS_PER_TASK:-1}}\"\n",
        sh(&spec.pida),
        sh(&spec.campaign),
        sh(&spec.out),
        spec.tasks
    ));
    s
}

/// A Kubernetes Indexed Job of `plan` (JSON, which `kubectl apply -f` reads as it reads YAML):
/// `spec.tasks` completions, each running `image`'s `pida` on the campaign file mounted from a
/// ConfigMap, writing into the PersistentVolumeClaim `claim` (shared by the pods: ReadWriteMany).
/// A failed pod is retried by Kubernetes with the same index, which resumes.
pub fn kubernetes_job(plan: &Plan, spec: &JobSpec, image: &str, claim: &str, campaign_text: &str) -> String {
    let name = job_name(plan);
    let file = Path::new(&spec.campaign).file_name().map_or_else(
        || "campaign.toml".to_owned(),
        |f| f.to_string_lossy().into_owned(),
    );
    let config_map = serde_json::json!({
        "apiVersion": "v1",
        "kind": "ConfigMap",
        "metadata": { "name": name },
        "data": { file.clone(): campaign_text },
    });
    let job = serde_json::json!({
        "apiVersion": "batch/v1",
        "kind": "Job",
        "metadata": { "name": name },
        "spec": {
            "completionMode": "Indexed",
            "completions": spec.tasks,
            "parallelism": spec.tasks,
            // Each index is retried on its own (Kubernetes ≥ 1.29); a retry resumes.
            "backoffLimitPerIndex": 3,
            "template": {
                "spec": {
                    "restartPolicy": "Never",
                    "containers": [{
                        "name": "pida",
                        "image": image,
                        "command": [
                            spec.pida, "campaign", "run", format!("/campaign/{file}"),
                            "--out", "/results", "--shard", "auto", "--shards", spec.tasks.to_string(),
                            "--resume", "--threads", spec.cpus_per_task.to_string(),
                        ],
                        "resources": { "requests": { "cpu": spec.cpus_per_task.to_string() } },
                        "volumeMounts": [
                            { "name": "campaign", "mountPath": "/campaign", "readOnly": true },
                            { "name": "results", "mountPath": "/results" },
                        ],
                    }],
                    "volumes": [
                        { "name": "campaign", "configMap": { "name": name } },
                        { "name": "results", "persistentVolumeClaim": { "claimName": claim } },
                    ],
                },
            },
        },
    });
    let list = serde_json::json!({
        "apiVersion": "v1",
        "kind": "List",
        "items": [config_map, job],
    });
    let mut s = serde_json::to_string_pretty(&list).unwrap_or_default();
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_are_quoted_for_the_shell() {
        assert_eq!(sh("/opt/pida/bin/pida"), "/opt/pida/bin/pida");
        assert_eq!(sh("my campaign.toml"), "'my campaign.toml'");
        assert_eq!(sh("it's"), r"'it'\''s'");
        assert_eq!(sh(""), "''");
        assert_eq!(sh("$(rm -rf /)"), "'$(rm -rf /)'");
    }
}
