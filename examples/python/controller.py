"""A Python controller peer: cascaded PD (position -> tilt -> attitude, and altitude) with its own
mixer, built from the plant parameters the run's setup carries. Its gains are its own (not the run's),
and tunable: it serves pida/<run>/params, so `pida tune --transport zenoh --external-controller` tunes
them (attitude and yaw as natural frequency and damping, altitude as PD gains).

    python examples/python/controller.py --run-id RUN --connect tcp/127.0.0.1:7447 [--gains '{"att_wn": 8}']
"""
import json
import math
import threading

from pida_peer import Peer, arguments

parser = arguments(__doc__)
parser.add_argument("--gains", default="{}", help="JSON object overriding some of the default gains")
args = parser.parse_args()
# name: (default, lo, hi)
TUNABLE = {
    "att_wn": (15.0, 2.0, 40.0),
    "att_zeta": (0.8, 0.2, 2.0),
    "yaw_wn": (2.0, 0.2, 8.0),
    "yaw_zeta": (0.9, 0.2, 2.0),
    "alt_kp": (4.0, 0.2, 20.0),
    "alt_kd": (3.0, 0.2, 20.0),
}
G = {name: spec[0] for name, spec in TUNABLE.items()}
pending = dict(G)


def set_values(values, target):
    for name, v in values.items():
        if name not in TUNABLE:
            raise ValueError(f"no parameter {name!r} (this controller has {', '.join(TUNABLE)})")
        lo, hi = TUNABLE[name][1:]
        if not (isinstance(v, (int, float)) and lo <= v <= hi):
            raise ValueError(f"{name} = {v} is outside [{lo}, {hi}]")
    target.update(values)


set_values(json.loads(args.gains), G)
pending.update(G)
peer = Peer(args, "controller")
P, h = peer.setup["params"], peer.setup["period"]
m, g, l, c, fmax = P["mass"], P["gravity"], P["arm_length"], P["yaw_coefficient"], P["max_thrust"]
lock, inbox, state = threading.Lock(), {}, {"d": {}, "last": {}}


def rate(name, value, tf):
    """Filtered derivative (time constant tf) of a signal sampled every h."""
    last = state["last"].get(name, value)
    state["last"][name] = value
    d = state["d"].get(name, 0.0) + (h / (tf + h)) * ((value - last) / h - state["d"].get(name, 0.0))
    state["d"][name] = d
    return d


def control(r, x):
    n_e, e_e, alt = x[0], x[1], -x[2]
    phi, theta, psi, p, q, rr = x[6:12]
    att = list(r["attitude"])
    if r.get("position") is not None:
        ff = r.get("acceleration") or [0.0, 0.0]
        err_n, err_e = r["position"][0] - n_e, r["position"][1] - e_e
        a_n = 1.0 * err_n + 1.6 * rate("n", err_n, 0.5) + ff[0]
        a_e = 1.0 * err_e + 1.6 * rate("e", err_e, 0.5) + ff[1]
        fwd, right = a_n * math.cos(psi) + a_e * math.sin(psi), -a_n * math.sin(psi) + a_e * math.cos(psi)
        lim = math.radians(20)
        att[1] = max(-lim, min(lim, math.atan(-fwd / g)))
        att[0] = max(-lim, min(lim, math.atan(right / g)))
    wrap = math.atan2(math.sin(att[2] - psi), math.cos(att[2] - psi))
    wn, z, ywn, yz = G["att_wn"], G["att_zeta"], G["yaw_wn"], G["yaw_zeta"]
    t_phi = P["ixx"] * (wn**2 * (att[0] - phi) - 2 * z * wn * p)
    t_theta = P["iyy"] * (wn**2 * (att[1] - theta) - 2 * z * wn * q)
    t_psi = P["izz"] * (ywn**2 * wrap - 2 * yz * ywn * rr)
    climb = rate("h", alt, 0.2)
    tilt = max(0.5, math.cos(phi) * math.cos(theta))
    total = m * (g + G["alt_kp"] * (r["altitude"] - alt) - G["alt_kd"] * climb) / tilt
    f = [
        total / 4 - t_theta / (2 * l) - t_psi / (4 * c),
        total / 4 + t_phi / (2 * l) + t_psi / (4 * c),
        total / 4 + t_theta / (2 * l) - t_psi / (4 * c),
        total / 4 - t_phi / (2 * l) + t_psi / (4 * c),
    ]
    clipped = [max(0.0, min(fmax, fi)) for fi in f]
    record = {"wrench": [t_phi, t_theta, t_psi, total], "attitude_ref": att, "saturated": clipped != f}
    return clipped, record


def describe():
    with lock:
        return [{"name": n, "value": pending[n], "lo": TUNABLE[n][1], "hi": TUNABLE[n][2]} for n in TUNABLE]


def set_pending(values):
    with lock:
        set_values(values, pending)


def offer(key, msg):
    with lock:
        if msg["kind"] == "reset":  # a new episode: the parameters last set, fresh filter state
            G.update(pending)
            inbox.clear()
            state.update({"d": {}, "last": {}})
            peer.send("u", "reset", 0, 0.0)  # the acknowledgement the coordinator waits for
            return
        if msg["kind"] == "probe":
            if key == "xhat":  # route check before step 0: pass it on
                peer.send("u", "probe", msg["k"], msg["t"])
            return
        inbox[key] = msg
        if "r" in inbox and "xhat" in inbox:  # r_k and x̂_k arrive in either order
            thrust, record = control(inbox["r"]["setpoint"], inbox["xhat"]["estimate"])
            peer.send("u", "step", msg["k"], msg["t"], thrust=thrust, command=record)
            inbox.clear()
            peer.advance()


peer.parameters(describe, set_pending)
subs = [peer.on("r", lambda msg: offer("r", msg)), peer.on("xhat", lambda msg: offer("xhat", msg))]
peer.serve("u")
print(f"controller: run {args.run_id} ended after {peer.expected} steps")
