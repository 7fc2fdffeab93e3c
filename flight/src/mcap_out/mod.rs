//! `--mcap FILE`: a flight as an MCAP file, the container Foxglove, PlotJuggler and ROS 2 tools open;
//! and the messages and schemas the live view (`--live`, [`crate::live`]) serves, which are the same.
//!
//! Why the `mcap` crate (Foxglove's own, the reference writer): chunking, zstd compression, the
//! summary and indexes a viewer seeks with are the format's details, not ours. (The `foxglove` SDK
//! that serves the live view writes MCAP through this same crate.)
//!
//! One channel per signal group, JSON messages with a JSON Schema each: `/pose` as Foxglove's
//! well-known `foxglove.PoseInFrame` (NED position, body-to-NED quaternion, so the 3D panel shows
//! the vehicle), `/truth` and `/estimate` (`pida.State`: the 12 states by name), `/setpoint`,
//! `/measurement` (a dropped sensor group is `null`), `/thrust` (commanded rotor thrusts, the channel
//! demands and whether the mixer cut) and `/disturbance`. Log and publish time = simulation time
//! (t_k = k·h, in ns), so a viewer's timeline is the flight's. The run's setup (scenario, seed,
//! controller, estimator, and the FMU's GUID over zenoh) is a metadata record; the GUID is also an
//! attachment (`fmu-guid.txt`), where tools that list a recording's provenance look. Every f64 is
//! written in its shortest exact form, so the values equal the CSV's bit for bit.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::{Context, Result};
use bridge::protocol::TelemetryMsg;
use controller::Setpoint;
use plant::Measurement;
use serde_json::json;
use sim::Sample;

mod file;
pub use file::{McapOut, Shape, write};

/// The 12 states in the order of `plant::State`.
const STATE_NAMES: [&str; 12] = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"];

/// The channels, in the order [`Frame::messages`] gives their messages.
pub const TOPICS: [&str; 7] = [
    "/pose",
    "/truth",
    "/estimate",
    "/setpoint",
    "/measurement",
    "/thrust",
    "/disturbance",
];

/// What one step shows, from a whole [`Sample`] (a flight of this process) or from a telemetry
/// record (an observer's; a coordinator from before telemetry carried the measurement and the
/// controller's record leaves those out).
#[derive(Debug, Clone, Copy)]
pub struct Frame {
    /// Step index.
    pub k: u64,
    /// t_k, s.
    pub t: f64,
    /// The true state.
    pub truth: [f64; 12],
    /// x̂_k.
    pub estimate: [f64; 12],
    /// r_k.
    pub setpoint: Setpoint,
    /// y_k (not in telemetry of older coordinators).
    pub measurement: Option<Measurement>,
    /// Commanded rotor thrusts, N.
    pub thrust: [f64; 4],
    /// Channel demands before the mixer (none without a controller's record).
    pub wrench: Option<[f64; 4]>,
    /// Whether the mixer cut, when the controller says.
    pub saturated: Option<bool>,
    /// Roll disturbance, rad/s².
    pub disturbance: f64,
    /// σ of x̂_k, when the estimator states it.
    pub sigma: Option<[f64; 12]>,
    /// Whether the estimator's health flag says diverged, when it watches its innovations.
    pub diverged: Option<bool>,
}

impl Frame {
    /// Everything of a sample.
    pub fn of(s: &Sample) -> Self {
        let arr = |x: &plant::State| {
            let mut a = [0.0; 12];
            a.copy_from_slice(x.x.as_slice());
            a
        };
        Self {
            k: s.k,
            t: s.t,
            truth: arr(&s.truth),
            estimate: arr(&s.estimate),
            setpoint: s.setpoint,
            measurement: Some(s.measurement),
            thrust: s.thrust,
            wrench: s.command.map(|c| c.wrench),
            saturated: s.command.map(|c| c.saturated),
            disturbance: s.disturbance,
            sigma: s.sigma,
            diverged: s.health.map(|h| h == sim::Health::Diverged),
        }
    }

    /// A telemetry step record's frame (`None` for an `end` record or one missing a field).
    pub fn of_telemetry(m: &TelemetryMsg) -> Option<Self> {
        Some(Self {
            k: m.k,
            t: m.t,
            truth: m.truth?,
            estimate: m.estimate?,
            setpoint: m.setpoint?,
            measurement: m.measurement,
            thrust: m.thrust?,
            wrench: m.command.map(|c| c.wrench),
            saturated: m.saturated.or(m.command.map(|c| c.saturated)),
            disturbance: m.disturbance?,
            sigma: m.sigma,
            diverged: m.health.map(|h| h == sim::Health::Diverged),
        })
    }

    /// Simulation time in ns for a step `period` s long.
    pub fn ns(&self, period: f64) -> u64 {
        self.k.saturating_mul((period * 1e9).round() as u64)
    }

    /// One JSON message per channel of [`TOPICS`] (`None` for the measurement a telemetry frame
    /// lacks), `ns` being the frame's time.
    pub fn messages(&self, ns: u64) -> Result<[Option<Vec<u8>>; 7]> {
        // Typed messages serialised straight to bytes: no JSON tree per message (that tree was a
        // third of the time a 60 s flight's MCAP took to write).
        let x = &self.truth;
        let q = quaternion(x[6], x[7], x[8]);
        let t = self.t;
        let pose = PoseMsg {
            timestamp: Stamp {
                sec: ns / 1_000_000_000,
                nsec: ns % 1_000_000_000,
            },
            frame_id: "ned",
            pose: Pose {
                position: Xyz {
                    x: x[0],
                    y: x[1],
                    z: x[2],
                },
                orientation: Xyzw {
                    x: q[0],
                    y: q[1],
                    z: q[2],
                    w: q[3],
                },
            },
        };
        let thrust = ThrustMsg {
            t,
            commanded: self.thrust,
            wrench: self.wrench,
            saturated: self.saturated,
        };
        Ok([
            Some(serde_json::to_vec(&pose)?),
            Some(serde_json::to_vec(&StateMsg::of(t, &self.truth))?),
            Some(serde_json::to_vec(&EstimateMsg {
                state: StateMsg::of(t, &self.estimate),
                sigma: self.sigma.as_ref().map(States::of),
                diverged: self.diverged,
            })?),
            Some(serde_json::to_vec(&WithT {
                t,
                inner: &self.setpoint,
            })?),
            self.measurement
                .as_ref()
                .map(|m| serde_json::to_vec(&WithT { t, inner: m }))
                .transpose()?,
            Some(serde_json::to_vec(&thrust)?),
            Some(serde_json::to_vec(&DisturbanceMsg {
                t,
                value: self.disturbance,
            })?),
        ])
    }
}

#[derive(serde::Serialize)]
struct Stamp {
    sec: u64,
    nsec: u64,
}

#[derive(serde::Serialize)]
struct Xyz {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(serde::Serialize)]
struct Xyzw {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(serde::Serialize)]
struct Pose {
    position: Xyz,
    orientation: Xyzw,
}

/// `foxglove.PoseInFrame`.
#[derive(serde::Serialize)]
struct PoseMsg {
    timestamp: Stamp,
    frame_id: &'static str,
    pose: Pose,
}

/// `pida.Estimate`: the estimate as a `pida.State`, with the σ of each state and the health flag
/// when the estimator states them.
#[derive(serde::Serialize)]
struct EstimateMsg {
    #[serde(flatten)]
    state: StateMsg,
    #[serde(skip_serializing_if = "Option::is_none")]
    sigma: Option<States>,
    #[serde(skip_serializing_if = "Option::is_none")]
    diverged: Option<bool>,
}

/// The 12 states by name (the names of [`STATE_NAMES`]): a state, or the σ of each.
#[derive(serde::Serialize)]
struct States {
    x: f64,
    y: f64,
    z: f64,
    u: f64,
    v: f64,
    w: f64,
    phi: f64,
    theta: f64,
    psi: f64,
    p: f64,
    q: f64,
    r: f64,
}

impl States {
    fn of(s: &[f64; 12]) -> Self {
        let [x, y, z, u, v, w, phi, theta, psi, p, q, r] = *s;
        Self {
            x,
            y,
            z,
            u,
            v,
            w,
            phi,
            theta,
            psi,
            p,
            q,
            r,
        }
    }
}

/// `pida.State`: the time and the 12 states by name.
#[derive(serde::Serialize)]
struct StateMsg {
    t: f64,
    #[serde(flatten)]
    states: States,
}

impl StateMsg {
    fn of(t: f64, s: &[f64; 12]) -> Self {
        Self {
            t,
            states: States::of(s),
        }
    }
}

/// A record of the flight stack with the step's time beside its own fields.
#[derive(serde::Serialize)]
struct WithT<'a, T: serde::Serialize> {
    t: f64,
    #[serde(flatten)]
    inner: &'a T,
}

/// `pida.Thrust`.
#[derive(serde::Serialize)]
struct ThrustMsg {
    t: f64,
    commanded: [f64; 4],
    wrench: Option<[f64; 4]>,
    saturated: Option<bool>,
}

/// `pida.Disturbance`.
#[derive(serde::Serialize)]
struct DisturbanceMsg {
    t: f64,
    value: f64,
}

fn object_schema(title: &str, props: serde_json::Value) -> Vec<u8> {
    json!({"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, "type": "object", "properties": props})
        .to_string()
        .into_bytes()
}

/// A number property with its meaning and unit.
fn num(description: &str) -> serde_json::Value {
    json!({"type": "number", "description": description})
}

/// A fixed-length array of numbers, or null where the flight has none.
fn arr(n: usize, description: &str) -> serde_json::Value {
    json!({"type": ["array", "null"], "items": {"type": "number"}, "minItems": n, "maxItems": n,
           "description": description})
}

const T: &str = "simulation time t_k = k·h, s";

/// The schema (name, JSON Schema) of each channel of [`TOPICS`]; every field says its unit
/// (docs/mcap.md lists them too).
pub fn schemas() -> [(&'static str, Vec<u8>); 7] {
    let units = [
        "m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s",
    ];
    let what = [
        "north position (NED)",
        "east position",
        "down position (altitude = -z)",
        "body velocity u (forward)",
        "body velocity v (right)",
        "body velocity w (down)",
        "roll φ",
        "pitch θ",
        "yaw ψ",
        "body roll rate p",
        "body pitch rate q",
        "body yaw rate r",
    ];
    let mut state_props = serde_json::Map::new();
    state_props.insert("t".into(), num(T));
    for ((name, unit), w) in STATE_NAMES.iter().zip(units).zip(what) {
        state_props.insert((*name).to_owned(), num(&format!("{w}, {unit}")));
    }
    let state_schema = object_schema("pida.State", serde_json::Value::Object(state_props.clone()));
    let mut sigma_props = serde_json::Map::new();
    for ((name, unit), w) in STATE_NAMES.iter().zip(units).zip(what) {
        sigma_props.insert(
            (*name).to_owned(),
            num(&format!("standard deviation of the estimate of {w}, {unit}")),
        );
    }
    let mut estimate_props = state_props;
    estimate_props.insert(
        "sigma".into(),
        json!({"type": "object", "description": "the estimator's stated standard deviation per state (absent: it states none)", "properties": serde_json::Value::Object(sigma_props)}),
    );
    estimate_props.insert(
        "diverged".into(),
        json!({"type": "boolean", "description": "the estimator's health flag: its normalised innovations out of their band for longer than 0.5 s (absent: it watches none)"}),
    );
    let estimate_schema = object_schema("pida.Estimate", serde_json::Value::Object(estimate_props));
    let vec3 = json!({"type": "object", "properties": {"x": num("north, m"), "y": num("east, m"), "z": num("down, m")}});
    let quat = json!({"type": "object", "description": "body-to-NED rotation",
        "properties": {"x": num("x"), "y": num("y"), "z": num("z"), "w": num("w")}});
    [
        (
            "foxglove.PoseInFrame",
            object_schema(
                "foxglove.PoseInFrame",
                json!({
                    "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
                    "frame_id": {"type": "string"},
                    "pose": {"type": "object", "properties": {"position": vec3, "orientation": quat}}
                }),
            ),
        ),
        ("pida.State", state_schema.clone()),
        ("pida.Estimate", estimate_schema),
        (
            "pida.Setpoint",
            object_schema(
                "pida.Setpoint",
                json!({"t": num(T), "attitude": arr(3, "roll, pitch, yaw references, rad"),
                       "altitude": num("altitude reference, m"),
                       "position": arr(2, "north, east position reference, m"),
                       "acceleration": arr(2, "north, east acceleration of the trajectory, m/s²"),
                       "velocity": arr(3, "north, east, climb velocity of the trajectory, m/s")}),
            ),
        ),
        (
            "pida.Measurement",
            object_schema(
                "pida.Measurement",
                json!({"t": num(T), "attitude": arr(3, "measured roll, pitch, yaw, rad (null: dropped)"),
                       "rates": arr(3, "measured p, q, r, rad/s (null: dropped)"),
                       "altitude": {"type": ["number", "null"], "description": "measured altitude, m (null: dropped)"},
                       "position": arr(3, "measured NED position, m (null: dropped)"),
                       "taken": num("when the sample was taken (its stamp), s: t minus the latency (absent: nothing delivered)")}),
            ),
        ),
        (
            "pida.Thrust",
            object_schema(
                "pida.Thrust",
                json!({"t": num(T), "commanded": arr(4, "rotor thrusts F1..F4 commanded, N (the plant clamps to [0, F_max])"),
                       "wrench": arr(4, "channel demands u_φ, u_θ, u_ψ (N·m) and u_T (N) before the mixer"),
                       "saturated": {"type": ["boolean", "null"], "description": "whether the mixer cut anything"}}),
            ),
        ),
        (
            "pida.Disturbance",
            object_schema(
                "pida.Disturbance",
                json!({"t": num(T), "value": num("roll disturbance over the previous period, rad/s²")}),
            ),
        ),
    ]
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
