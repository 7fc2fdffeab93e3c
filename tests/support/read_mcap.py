"""Test helper: reads an MCAP written by `pida ... --mcap` with the independent Python `mcap` reader
and checks it against the flight's CSV: the channels and their schemas, one message per CSV row on
every channel in step order with log time = t, and every value of the truth, the estimate, the
measurement (a dropped group null where the CSV is empty), the commanded thrusts, the channel demands,
the saturation flag, the disturbance and the setpoint equal to the CSV's, the pose's orientation the
quaternion of the CSV's Euler angles
(both are shortest round-trip decimal forms of the same f64, so equal floats mean equal bits).

    python read_mcap.py FILE.mcap FILE.csv
Prints `mcap: ok, N messages per channel` or fails with the first difference. An observer's file
(`pida observe`: a `pida.observed` metadata record) starts at its `first_step`: it is checked against
the CSV rows from there, and its marking printed (`observed: partial=…, first=…, last=…`).
"""
import csv
import json
import math
import sys

from mcap.reader import make_reader



def zyx_quaternion(phi, theta, psi):
    """(x, y, z, w) of the rotation Rz(psi) Ry(theta) Rx(phi), body to NED."""
    cf, sf = math.cos(phi / 2), math.sin(phi / 2)
    ct, st = math.cos(theta / 2), math.sin(theta / 2)
    cp, sp = math.cos(psi / 2), math.sin(psi / 2)
    return [
        sf * ct * cp - cf * st * sp,
        cf * st * cp + sf * ct * sp,
        cf * ct * sp - sf * st * cp,
        cf * ct * cp + sf * st * sp,
    ]


path, csv_path = sys.argv[1], sys.argv[2]
rows = list(csv.DictReader(open(csv_path, newline="")))
STATES = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"]
UNITS = ["m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s"]
TOPICS = {
    "/pose": "foxglove.PoseInFrame",
    "/truth": "pida.State",
    "/estimate": "pida.Estimate",
    "/setpoint": "pida.Setpoint",
    "/measurement": "pida.Measurement",
    "/thrust": "pida.Thrust",
    "/disturbance": "pida.Disturbance",
}
with open(path, "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    meta = {m.name: m.metadata for m in reader.iter_metadata()}
    observed = meta.get("pida.observed")
    offset = 0
    if observed is not None:
        offset = int(observed["first_step"])
        print(f"observed: partial={observed['partial']}, first={observed['first_step']}, last={observed['last_step']}, missing={observed['steps_missing']}")
    seen = {t: 0 for t in TOPICS}
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert topics == TOPICS, topics
    for c in summary.channels.values():
        assert c.message_encoding == "json", c
        assert summary.schemas[c.schema_id].encoding == "jsonschema"
        json.loads(summary.schemas[c.schema_id].data)
    assert "scenario" in meta["pida.setup"] or observed is not None, meta
    # Each message is matched to the CSV row of its log time (t in ns, ±1 ns for the rounding of t):
    # an observer's telemetry is best effort, so it may lack steps, which it must then count.
    by_ns = {round(float(r["t [s]"]) * 1e9): n for n, r in enumerate(rows)}
    steps = {t: [] for t in TOPICS}
    for schema, channel, message in reader.iter_messages(log_time_order=True):
        topic = channel.topic
        i = seen[topic]
        seen[topic] += 1
        k = next((by_ns[n] for n in (message.log_time, message.log_time - 1, message.log_time + 1) if n in by_ns), None)
        assert k is not None, (topic, i, message.log_time, "no CSV row at this time")
        steps[topic].append(k)
        row = rows[k]
        m = json.loads(message.data)
        t = float(row["t [s]"])
        if topic in ("/truth", "/estimate"):
            prefix = "true" if topic == "/truth" else "est"
            assert m["t"] == t, (topic, i)
            for s, u in zip(STATES, UNITS):
                assert m[s] == float(row[f"{prefix} {s} [{u}]"]), (topic, i, s, m[s], row[f"{prefix} {s} [{u}]"])
            if topic == "/estimate":
                # σ and the health flag where the CSV has them, absent where it is empty.
                if row["sigma x [m]"] == "":
                    assert "sigma" not in m, (i, m)
                else:
                    for s, u in zip(STATES, UNITS):
                        assert m["sigma"][s] == float(row[f"sigma {s} [{u}]"]), (i, s)
                flag = row["estimator diverged [0/1]"]
                assert m.get("diverged") == (None if flag == "" else flag == "1"), (i, m.get("diverged"), flag)
        elif topic == "/thrust":
            for j in range(4):
                assert m["commanded"][j] == float(row[f"F{j + 1} [N]"]), (i, j)
            for j, name in enumerate(["u_phi [N*m]", "u_theta [N*m]", "u_psi [N*m]", "u_T [N]"]):
                assert m["wrench"][j] == float(row[name]), (i, name)
            assert int(m["saturated"]) == int(float(row["mixer saturated [0/1]"])), i
        elif topic == "/measurement":
            groups = [("attitude", ["meas phi [rad]", "meas theta [rad]", "meas psi [rad]"]),
                      ("rates", ["meas p [rad/s]", "meas q [rad/s]", "meas r [rad/s]"]),
                      ("position", ["meas x [m]", "meas y [m]", "meas z [m]"])]
            for group, cols in groups:
                want = None if row[cols[0]] == "" else [float(row[c]) for c in cols]
                assert m[group] == want, (i, group, m[group], want)
            want = None if row["meas altitude [m]"] == "" else float(row["meas altitude [m]"])
            assert m["altitude"] == want, (i, "altitude", m["altitude"], want)
        elif topic == "/disturbance":
            assert m["value"] == float(row["roll disturbance [rad/s^2]"]), i
        elif topic == "/pose":
            p = m["pose"]["position"]
            assert [p["x"], p["y"], p["z"]] == [float(row[f"true {a} [m]"]) for a in "xyz"], i
            q = m["pose"]["orientation"]
            assert abs(q["x"] ** 2 + q["y"] ** 2 + q["z"] ** 2 + q["w"] ** 2 - 1) < 1e-12, i
            # The body-to-NED quaternion of the CSV's ZYX Euler angles, computed here (q and -q are
            # the same rotation).
            want = zyx_quaternion(*(float(row[f"true {a} [rad]"]) for a in ("phi", "theta", "psi")))
            got = [q["x"], q["y"], q["z"], q["w"]]
            sign = 1.0 if sum(g * w for g, w in zip(got, want)) >= 0 else -1.0
            assert max(abs(g - sign * w) for g, w in zip(got, want)) < 1e-12, (i, got, want)
        elif topic == "/setpoint":
            assert m["t"] == t, (topic, i)
            assert m["altitude"] == float(row["ref altitude [m]"]), (i, m["altitude"], row["ref altitude [m]"])
            want = None if row["ref x [m]"] == "" else [float(row["ref x [m]"]), float(row["ref y [m]"])]
            assert m.get("position") == want, (i, m.get("position"), want)
            # The CSV's attitude reference is the law's (its position loop's output) when a command
            # was made, the setpoint's otherwise: compared where it is the setpoint's.
            if row["u_phi [N*m]"] == "":
                want = [float(row[f"ref {a} [rad]"]) for a in ("phi", "theta", "psi")]
                assert m["attitude"] == want, (i, m["attitude"], want)
first = steps["/truth"][0]
assert all(s == steps["/truth"] for s in steps.values()), "the channels hold different steps"
seq = steps["/truth"]
assert all(b > a for a, b in zip(seq, seq[1:])), "steps out of order or repeated"
if observed is None:
    assert steps["/truth"] == list(range(len(rows))), "a step is missing or repeated"
else:
    # The marking is honest: first and last as seen, every gap counted.
    last = steps["/truth"][-1]
    assert first == offset and last == int(observed["last_step"]), (first, last, observed)
    assert len(steps["/truth"]) == last - first + 1 - int(observed["steps_missing"]), observed
expected = len(steps["/truth"])
print(f"mcap: ok, {expected} messages per channel")
