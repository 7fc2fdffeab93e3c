//! # controller: the PIDA law of the paper
//!
//! Job: the PIDA channel u = kp·e + ki·∫e + kd·sL(s)·e + ka·(sL(s))²·e with L(s) = 1/(1 + Tf·s)
//! (paper eqs. 21, 25), the MIMO attitude + altitude law with hover feed-forward, the mixer that
//! inverts the plant's eq. (7) with attitude-first saturation, an outer position loop for trajectories
//! (ours; the paper has none) and the reference signals of the scenarios.
//!
//! May depend on: `plant`'s types (parameters, state, mixer geometry) and pure maths crates. Never on
//! zenoh, FFI or I/O: the same code runs in the in-process loop, in the tuner's thousands of episodes
//! and behind a zenoh peer.
//!
//! Status: the crate exists so the workspace shows the architecture; the law lands with the
//! controller issue (issue 4).
#![forbid(unsafe_code)]
