//! The traced rows of `pida bench lockstep --trace`: the three processes' marks read back into
//! the medians of each segment of a step, and their table.

use std::path::Path;

use flight::{Result, bail};
use serde::Serialize;

use super::stats;

/// The medians of a step's segments over a traced run, µs (`bridge::trace`'s marks of the three
/// processes on one clock). The segments follow the chain; their sum is close to the median
/// step, not equal to it (medians do not add).
#[derive(Debug, Clone, Serialize)]
pub(super) struct Hops {
    /// y_k handed to zenoh → the estimator's callback has it (the put, the transport, the wake-up).
    y: f64,
    /// The estimator peer: y_k in → x̂_k handed to zenoh (decode, estimate, encode).
    estimator: f64,
    /// x̂_k handed to zenoh → the controller's callback has it.
    estimate: f64,
    /// The controller peer: x̂_k in → u_k handed to zenoh.
    controller: f64,
    /// u_k handed to zenoh → the coordinator's callback has it.
    control: f64,
    /// The coordinator's callback has u_k → its stepping thread takes it (the hand-off).
    wake_up: f64,
    /// The coordinator: u_k taken → y_{k+1} handed to zenoh (the FMU step, the sample and its
    /// record, the outputs read, the encoding).
    coordinator: f64,
    /// The median step (y_k handed to zenoh → y_{k+1}).
    step: f64,
    /// Steps with every mark.
    steps: usize,
}

/// Reads the three processes' trace files in `dir` into [`Hops`].
pub(super) fn hops(dir: &Path) -> Result<Hops> {
    use bridge::trace::Mark;
    let mut marks: std::collections::BTreeMap<u64, [Option<u64>; 7]> = Default::default();
    for name in ["coordinator", "estimator", "controller"] {
        let path = dir.join(format!("{name}.csv"));
        let text = std::fs::read_to_string(&path)
            .map_err(|e| flight::Error::msg(format!("reading {}: {e}", path.display())))?;
        for line in text.lines().skip(1) {
            let mut f = line.split(',');
            let (Some(k), Some(m), Some(ns)) = (f.next(), f.next(), f.next()) else {
                bail!("{}: a line without k, mark and ns: {line:?}", path.display());
            };
            let (k, m, ns): (u64, u8, u64) = match (k.parse(), m.parse(), ns.parse()) {
                (Ok(k), Ok(m), Ok(ns)) => (k, m, ns),
                _ => bail!("{}: not numbers: {line:?}", path.display()),
            };
            let Some(mark) = Mark::from_number(m) else {
                bail!("{}: unknown mark {m}", path.display());
            };
            marks.entry(k).or_default()[mark as usize] = Some(ns);
        }
    }
    let mut seg: [Vec<f64>; 8] = Default::default();
    for (k, m) in &marks {
        let Some(next) = marks.get(&(k + 1)).and_then(|n| n[Mark::YSent as usize]) else {
            continue;
        };
        let Some(all) = m.iter().copied().collect::<Option<Vec<u64>>>() else {
            continue;
        };
        let us = |a: u64, b: u64| (b as f64 - a as f64) / 1e3;
        for i in 0..6 {
            seg[i].push(us(all[i], all[i + 1]));
        }
        seg[6].push(us(all[6], next));
        seg[7].push(us(all[0], next));
    }
    let steps = seg[7].len();
    if steps == 0 {
        bail!("{}: no step has every mark", dir.display());
    }
    let m = seg.map(|v| stats(v).1);
    Ok(Hops {
        y: m[0],
        estimator: m[1],
        estimate: m[2],
        controller: m[3],
        control: m[4],
        wake_up: m[5],
        coordinator: m[6],
        step: m[7],
        steps,
    })
}

/// Prints the segments of every traced row (none: nothing).
pub(super) fn print<'a>(rows: impl Iterator<Item = (&'a str, &'a Hops)>) {
    let rows: Vec<(&str, &Hops)> = rows.collect();
    if rows.is_empty() {
        return;
    }
    println!(
        "\nWhere a step's time went (medians, µs; bridge::trace's marks of the three processes on one clock):\n"
    );
    println!(
        "| placement | y → estimator | estimator | x̂ → controller | controller | u → coordinator | wake-up | coordinator | step |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (placement, h) in rows {
        println!(
            "| {placement} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |",
            h.y, h.estimator, h.estimate, h.controller, h.control, h.wake_up, h.coordinator, h.step
        );
    }
}
