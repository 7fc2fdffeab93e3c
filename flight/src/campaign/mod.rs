//! Campaigns: a grid of flights declared in a file (scenarios × controllers × estimators × seeds ×
//! plant perturbations), planned with stable ids, run anywhere, merged into one table.
//!
//! Work in progress (issue 31): the plan.

pub mod plan;

pub use plan::{CampaignError, Plan, Run};
