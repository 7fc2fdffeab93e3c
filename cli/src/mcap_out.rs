//! `--mcap FILE`: a flight as an MCAP file, the container Foxglove, PlotJuggler and ROS 2 tools open.
//!
//! Why the `mcap` crate (Foxglove's own, the reference writer): chunking, zstd compression, the
//! summary and indexes a viewer seeks with are the format's details, not ours. The `foxglove` SDK
//! would add a WebSocket server and protobuf schemas we do not need for a file.
//!
//! One channel per signal group, JSON messages with a JSON Schema each: `/pose` as Foxglove's
//! well-known `foxglove.PoseInFrame` (NED position, body-to-NED quaternion, so the 3D panel shows
//! the vehicle), `/truth` and `/estimate` (`pida.State`: the 12 states by name), `/setpoint`,
//! `/measurement` (a dropped sensor group is `null`), `/thrust` (commanded rotor thrusts, the channel
//! demands and whether the mixer cut) and `/disturbance`. Log and publish time = simulation time
//! (t_k = k·h, in ns), so a viewer's timeline is the flight's. The run's setup (scenario, seed,
//! controller, estimator, and the FMU's GUID over zenoh) is a metadata record. Every f64 is written
//! in its shortest exact form, so the values equal the CSV's bit for bit.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use anyhow::{Context, Result};
use serde_json::json;
use sim::Sample;

/// The 12 states in the order of `plant::State`.
const STATE_NAMES: [&str; 12] = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"];

fn object_schema(title: &str, props: serde_json::Value) -> Vec<u8> {
    json!({"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, "type": "object", "properties": props})
        .to_string()
        .into_bytes()
}

fn numbers(names: &[&str]) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    for n in names {
        m.insert((*n).to_owned(), json!({"type": "number"}));
    }
    serde_json::Value::Object(m)
}

/// Body-to-NED quaternion (x, y, z, w) of ZYX Euler angles.
fn quaternion(phi: f64, theta: f64, psi: f64) -> [f64; 4] {
    let (sr, cr) = (phi / 2.0).sin_cos();
    let (sp, cp) = (theta / 2.0).sin_cos();
    let (sy, cy) = (psi / 2.0).sin_cos();
    [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]
}

fn state(t: f64, x: &plant::State) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    m.insert("t".into(), json!(t));
    for (name, v) in STATE_NAMES.iter().zip(x.x.iter()) {
        m.insert((*name).to_owned(), json!(v));
    }
    serde_json::Value::Object(m)
}

/// Writes `samples` (steps 0..=N of one flight, `period` apart) to `path` (a temporary name, renamed
/// when complete), with `setup` as the run's metadata.
pub fn write(path: &Path, samples: &[Sample], period: f64, setup: &BTreeMap<String, String>) -> Result<()> {
    let bytes = encode(samples, period, setup).with_context(|| format!("writing MCAP {}", path.display()))?;
    crate::write_atomic(path, bytes)
}

fn encode(samples: &[Sample], period: f64, setup: &BTreeMap<String, String>) -> Result<Vec<u8>> {
    let opts = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library(concat!("pida-cosim ", env!("CARGO_PKG_VERSION")));
    let mut w = opts.create(Cursor::new(Vec::new()))?;
    let none = BTreeMap::new();
    let mut state_props = numbers(&STATE_NAMES);
    state_props["t"] = json!({"type": "number"});
    let state_schema = w.add_schema(
        "pida.State",
        "jsonschema",
        &object_schema("pida.State", state_props),
    )?;
    let vec3 = json!({"type": "object", "properties": numbers(&["x", "y", "z"])});
    let pose_schema = w.add_schema(
        "foxglove.PoseInFrame",
        "jsonschema",
        &object_schema(
            "foxglove.PoseInFrame",
            json!({
                "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
                "frame_id": {"type": "string"},
                "pose": {"type": "object", "properties": {
                    "position": vec3,
                    "orientation": {"type": "object", "properties": numbers(&["x", "y", "z", "w"])}
                }}
            }),
        ),
    )?;
    let array = |n: usize| json!({"type": ["array", "null"], "items": {"type": "number"}, "minItems": n, "maxItems": n});
    let setpoint_schema = w.add_schema(
        "pida.Setpoint",
        "jsonschema",
        &object_schema(
            "pida.Setpoint",
            json!({"t": {"type": "number"}, "attitude": array(3), "altitude": {"type": "number"},
                   "position": array(2), "acceleration": array(2), "velocity": array(3)}),
        ),
    )?;
    let measurement_schema = w.add_schema(
        "pida.Measurement",
        "jsonschema",
        &object_schema(
            "pida.Measurement",
            json!({"t": {"type": "number"}, "attitude": array(3), "rates": array(3),
                   "altitude": {"type": ["number", "null"]}, "position": array(3)}),
        ),
    )?;
    let thrust_schema = w.add_schema(
        "pida.Thrust",
        "jsonschema",
        &object_schema(
            "pida.Thrust",
            json!({"t": {"type": "number"}, "commanded": array(4), "wrench": array(4),
                   "saturated": {"type": ["boolean", "null"]}}),
        ),
    )?;
    let scalar_schema = w.add_schema(
        "pida.Disturbance",
        "jsonschema",
        &object_schema("pida.Disturbance", numbers(&["t", "value"])),
    )?;
    let channels = [
        w.add_channel(pose_schema, "/pose", "json", &none)?,
        w.add_channel(state_schema, "/truth", "json", &none)?,
        w.add_channel(state_schema, "/estimate", "json", &none)?,
        w.add_channel(setpoint_schema, "/setpoint", "json", &none)?,
        w.add_channel(measurement_schema, "/measurement", "json", &none)?,
        w.add_channel(thrust_schema, "/thrust", "json", &none)?,
        w.add_channel(scalar_schema, "/disturbance", "json", &none)?,
    ];
    w.write_metadata(&mcap::records::Metadata {
        name: "pida.setup".into(),
        metadata: setup.clone(),
    })?;
    let period_ns = (period * 1e9).round() as u64;
    for (seq, s) in samples.iter().enumerate() {
        let ns = s.k * period_ns;
        let x = &s.truth.x;
        let q = quaternion(x[6], x[7], x[8]);
        let messages = [
            json!({"timestamp": {"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000}, "frame_id": "ned",
                   "pose": {"position": {"x": x[0], "y": x[1], "z": x[2]},
                            "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}}}),
            state(s.t, &s.truth),
            state(s.t, &s.estimate),
            {
                let mut v = serde_json::to_value(s.setpoint)?;
                v["t"] = json!(s.t);
                v
            },
            {
                let mut v = serde_json::to_value(s.measurement)?;
                v["t"] = json!(s.t);
                v
            },
            json!({"t": s.t, "commanded": s.thrust, "wrench": s.command.map(|c| c.wrench),
                   "saturated": s.command.map(|c| c.saturated)}),
            json!({"t": s.t, "value": s.disturbance}),
        ];
        for (id, m) in channels.iter().zip(messages) {
            let header = mcap::records::MessageHeader {
                channel_id: *id,
                sequence: u32::try_from(seq).unwrap_or(u32::MAX),
                log_time: ns,
                publish_time: ns,
            };
            w.write_to_known_channel(&header, &serde_json::to_vec(&m)?)?;
        }
    }
    w.finish()?;
    Ok(w.into_inner().into_inner())
}
