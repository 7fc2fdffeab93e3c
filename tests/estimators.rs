//! Every estimator across the transports: the same CSV over zenoh as in process.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use support::{same_csv_over_both_transports, short, tempdir};

/// Every estimator of `pida bench estimators`, over zenoh, gives the in-process CSV byte for byte
/// (seed 1) on the bench's hard cases, shortened to 5 s: missing samples with 20 ms of latency
/// (`step_dropout`: the samples' stamps cross the protocol), the unmodelled payload (`step-payload`:
/// the parameter estimates cross it), and a controller other than PIDA (SE(3) on the payload).
#[test]
fn every_estimator_flies_over_zenoh_byte_identically_to_in_process() {
    let dir = tempdir("every-estimator");
    let dropout = short("step_dropout", 5.0, &dir);
    let payload = short("step-payload", 5.0, &dir);
    let (d, p) = (dropout.to_str().unwrap(), payload.to_str().unwrap());
    for est in ["kf", "ekf", "ekf-params", "ekf-classic", "pf", "gf", "gf-params"] {
        same_csv_over_both_transports(
            &format!("est-{est}"),
            &[d, p],
            &["--estimator", est, "--seed", "1"],
            &[
                &format!("step_dropout_{est}.csv"),
                &format!("step-payload_{est}.csv"),
            ],
        );
    }
    same_csv_over_both_transports(
        "est-se3",
        &[p],
        &["--controller", "se3", "--estimator", "ekf-params", "--seed", "1"],
        &["step-payload_se3_ekf-params.csv"],
    );
}
