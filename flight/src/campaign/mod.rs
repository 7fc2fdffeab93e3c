//! Campaigns: a grid of flights declared in a file (scenarios × controllers × estimators × seeds ×
//! plant perturbations), planned with stable ids ([`plan`]), run as shards anywhere, locally, on a
//! Slurm array or a Kubernetes Indexed Job ([`run`], [`cluster`]), checked ([`status`]) and merged
//! into one table that does not depend on where the runs were flown ([`merge`]), and drawn
//! ([`report`]).
//!
//! The file format, the results folder and the cluster recipes are in docs/campaign.md.

pub mod cluster;
pub mod merge;
mod perturb;
pub mod plan;
pub mod remote;
pub mod report;
pub mod run;
pub mod status;

pub use cluster::{JobSpec, kubernetes_job, slurm_script};
pub use merge::{Merged, merge};
pub use perturb::PERTURBABLE;
pub use plan::{CampaignError, Plan, Run};
pub use report::report;
pub use run::{Manifest, RunResult, Shard, ShardOptions, ShardReport, read_result, run_shard};
pub use status::{Status, status};
