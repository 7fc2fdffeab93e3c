//! Campaigns: a grid of flights declared in a file (scenarios × controllers × estimators × seeds ×
//! plant perturbations), planned with stable ids, run anywhere, merged into one table.
//!
//! Work in progress (issue 31): the plan, and running a shard into one result file per run.

pub mod plan;
pub mod run;

pub use plan::{CampaignError, Plan, Run};
pub use run::{RunResult, Shard, read_result, run_shard};
