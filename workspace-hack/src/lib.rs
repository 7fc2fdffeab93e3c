//! No code: see this crate's `Cargo.toml` for why it exists (one feature resolution for the binary's
//! build and the workspace's tests, so they share one build).
