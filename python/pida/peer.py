"""The pida lockstep protocol (version 2) for Python peers; see docs/protocol.md and docs/python.md.

``serve(component, role, run_id, connect=[...])`` makes a component object a zenoh peer of a run
that ``pida bridge`` (or any coordinator of the protocol) drives: the very object that flies in
process with ``pida.fly(scenario, controller=obj)`` answers the same messages with the same
numbers, so the two runs write the same CSV, byte for byte.

A component is an object with ``control(setpoint, estimate)`` (a controller) or
``estimate(measurement, applied_thrust)`` (an estimator), and optionally ``setup(setup)`` (called
once with the run's setup), ``reset()`` (a new episode, tuning), for a controller ``adapt(parameters)`` (the [mass, roll bias]
an estimator sent with x̂, before ``control`` of the same step) and, for a tunable controller,
``parameters()`` (a list of ``{name, value, lo, hi}``) with ``set_parameters(values)`` (raise
``ValueError`` to refuse; the values take effect at the next reset).

The receiver's rules of docs/protocol.md are applied before a component sees a message, as the
Rust peers apply them: a message is refused and counted as ``malformed`` (not JSON, not an
object, a field missing or of the wrong type, a step without its payload), ``version`` (v != 2),
``foreign_run`` (another run id, or our id without our session's nonce: a stranger) or ``stale``
(a step other than the awaited one, or a second copy of it on the same key). No refused message
ends the peer; the counts are returned (and printed by the command line) when it leaves. A
component that raises, or answers what JSON cannot carry (NaN), answers its step with ``error``,
which ends the run naming this peer.

This module needs only ``eclipse-zenoh`` (1.10.x) and the standard library: it does not import the
extension, so ``examples/python`` load it by path.
"""
import argparse
import itertools
import json
import math
import threading
import time

VERSION = 2
# The payload a step message must carry, per input key.
PAYLOAD = {"y": ("measurement", "applied_thrust"), "r": ("setpoint",), "xhat": ("estimate",)}
KINDS = ("step", "probe", "end", "reset")
OUTPUT = {"estimator": "xhat", "controller": "u"}


class Refused(Exception):
    """A message the protocol refuses; ``reason`` is one of the four counted reasons."""

    def __init__(self, reason, why):
        super().__init__(why)
        self.reason = reason


class Failed(Exception):
    """The component could not answer a step: the step is answered with ``error``."""


def arguments(description):
    """The command-line options every peer takes."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--run-id", required=True)
    p.add_argument("--connect", action="append", default=[], help="e.g. tcp/127.0.0.1:7447")
    p.add_argument("--listen", action="append", default=[], help="default tcp/127.0.0.1:0")
    p.add_argument("--timeout", type=float, default=30.0, help="longest wait for the coordinator, s")
    p.add_argument("--zenoh-low-latency", action="store_true",
                   help="zenoh's low-latency transport (QoS off), as the run's other processes")
    return p


_SESSIONS = itertools.count()


def _listen_toward(connect):
    """Where a peer listens when told only where to connect: toward a unix socket, a socket of its
    own beside it (as the Rust peers do, bridge::net); otherwise an ephemeral port on loopback."""
    import os

    for e in connect:
        if e.startswith("unixsock-stream/"):
            return f"{e.split('#')[0]}.{os.getpid()}.py{next(_SESSIONS)}"
    return "tcp/127.0.0.1:0"


class Peer:
    """One role of one run: ``on(key, handler)`` per input, ``send(key, kind, k, t, **payload)`` to
    answer, ``serve(output_key)`` to wait for the end."""

    def __init__(self, args, role, name=None):
        import zenoh  # only a peer needs it; `import pida` does not

        self._zenoh = zenoh
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/multicast/enabled", "false")
        # Of two peers that find each other by gossip only one connects (see bridge::net).
        conf.insert_json5("scouting/gossip/autoconnect_strategy", '"greater-zid"')
        conf.insert_json5("connect/endpoints", json.dumps(list(args.connect)))
        # Peers reach each other directly: listen where the others can connect.
        conf.insert_json5("listen/endpoints", json.dumps(list(args.listen) or [_listen_toward(args.connect)]))
        # The run's transport mode: every process the same, told at the join (docs/protocol.md).
        self.low_latency = bool(getattr(args, "zenoh_low_latency", False))
        if self.low_latency:
            conf.insert_json5("transport/unicast/lowlatency", "true")
            conf.insert_json5("transport/unicast/qos/enabled", "false")
        self.session = zenoh.open(conf)
        self.run, self.role, self.timeout = args.run_id, role, args.timeout
        self.name = name or f"python-{role}"
        self.prefix = f"pida/{self.run}"
        self.done = threading.Event()
        self.error = None
        self.publishers = {}
        self.lock = threading.Lock()
        # The next step awaited, and the last step accepted on each key (a second copy is stale).
        self.expected = 0
        self.seen = {}
        self.refused = {"malformed": 0, "version": 0, "foreign_run": 0, "stale": 0}
        welcome = self._join()
        self.setup, self.nonce = welcome["setup"], welcome["nonce"]
        # A replacement of a peer that died mid-run: this peer offers no snapshots, so it is handed
        # over without state and answers from the step the handover names.
        handover = welcome.get("handover")
        if handover is not None:
            self.expected = int(handover["next"])

    def _join(self):
        join = {"v": VERSION, "run": self.run, "role": self.role, "name": self.name}
        if self.low_latency:
            join["low_latency"] = True
        body = json.dumps(join)
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            # No reply at all means the coordinator's queryable is not known yet: ask again.
            for reply in self.session.get(f"{self.prefix}/join", payload=body, timeout=5.0):
                if reply.ok is None:
                    self.session.close()
                    raise SystemExit(f"refused: {reply.err.payload.to_string()}")
                welcome = json.loads(reply.ok.payload.to_bytes())
                if not isinstance(welcome.get("nonce"), str) or not welcome["nonce"]:
                    self.session.close()
                    raise SystemExit("bad welcome: no session nonce (a coordinator of protocol version 1?)")
                return welcome
            time.sleep(0.05)
        self.session.close()
        raise SystemExit(f"no coordinator for run {self.run}")

    def check(self, key, raw):
        """The message on ``key`` if the protocol accepts it; raises Refused (with the reason) if
        not. The checks run in the Rust peers' order: shape of the envelope, version, run, nonce,
        kind and payload, step index."""
        try:
            msg = json.loads(raw)
        except (ValueError, UnicodeDecodeError) as e:
            raise Refused("malformed", f"not JSON: {e}")
        if not isinstance(msg, dict):
            raise Refused("malformed", "not a JSON object")
        v = msg.get("v")
        if not isinstance(v, int) or isinstance(v, bool):
            raise Refused("malformed", "no protocol version")
        if v != VERSION:
            raise Refused("version", f"protocol version {v}, this peer speaks {VERSION}")
        if not isinstance(msg.get("run"), str):
            raise Refused("malformed", "no run id")
        if msg["run"] != self.run:
            raise Refused("foreign_run", f"message of run {msg['run']!r}")
        kind, k, t = msg.get("kind"), msg.get("k"), msg.get("t")
        if kind not in KINDS or not isinstance(k, int) or isinstance(k, bool) or k < 0:
            raise Refused("malformed", "kind or k missing or invalid")
        if not isinstance(t, (int, float)) or isinstance(t, bool):
            raise Refused("malformed", "t missing or not a number")
        if msg.get("nonce") != self.nonce:
            raise Refused("foreign_run", "our run id without this session's nonce (a stranger)")
        if kind == "step":
            if any(msg.get(f) is None for f in PAYLOAD.get(key, ())):
                raise Refused("malformed", f"step {k} without its payload")
            if k != self.expected or self.seen.get(key) == k:
                raise Refused("stale", f"step {k} while awaiting step {self.expected}")
        return msg

    def advance(self):
        """The awaited step was answered: await the next one."""
        self.expected += 1

    def on(self, key, handler):
        """Calls ``handler(msg)`` for every accepted message on ``key`` (steps, probes, resets);
        ``end`` ends the peer. Refusals are counted, never passed on, and never end the peer."""

        def callback(sample):
            with self.lock:
                try:
                    msg = self.check(key, sample.payload.to_bytes())
                    if msg["kind"] == "end":
                        self.done.set()
                        return
                    if msg["kind"] == "reset":
                        self.expected, self.seen = 0, {}
                    if msg["kind"] == "step":
                        self.seen[key] = msg["k"]
                    try:
                        handler(msg)
                    except (KeyError, TypeError, ValueError, IndexError) as e:
                        # The envelope was right but the payload cannot be used: refused as
                        # malformed, like a payload of the wrong shape in Rust.
                        raise Refused("malformed", f"unreadable payload: {e!r}")
                except Refused as r:
                    self.refused[r.reason] += 1

        return self.session.declare_subscriber(f"{self.prefix}/{key}", callback)

    def parameters(self, describe, set_values):
        """Makes the controller tunable (``pida tune --transport zenoh``): ``describe()`` lists
        {name, value, lo, hi}; ``set_values({name: value})`` checks and keeps them for the next
        ``reset`` (raise ValueError to refuse, with the reason)."""

        def on_query(query):
            try:
                msg = json.loads(query.payload.to_bytes()) if query.payload is not None else {}
                if msg.get("v") != VERSION or msg.get("run") != self.run or msg.get("nonce") != self.nonce:
                    raise ValueError(f"refused: version {msg.get('v')} / run {msg.get('run')!r} / session nonce")
                if msg.get("op") == "set":
                    set_values(msg.get("values", {}))
                elif msg.get("op") != "describe":
                    raise ValueError(f"unknown op {msg.get('op')!r}")
                query.reply(query.key_expr, json.dumps({"v": VERSION, "run": self.run, "params": describe()}))
            except Exception as e:  # the tuner gets the reason as an error reply
                query.reply_err(str(e))

        self.queryable = self.session.declare_queryable(f"{self.prefix}/params", on_query)

    def _publisher(self, key):
        # Step messages must not be dropped: congestion control Block.
        if key not in self.publishers:
            self.publishers[key] = self.session.declare_publisher(
                f"{self.prefix}/{key}", congestion_control=self._zenoh.CongestionControl.BLOCK
            )
        return self.publishers[key]

    def send(self, key, kind, k, t, **payload):
        """Publishes one message. JSON has no NaN: a non-finite value is not sent as an invalid
        literal; the step is answered with ``error`` instead, which ends the run naming this peer."""
        msg = {"v": VERSION, "run": self.run, "nonce": self.nonce, "kind": kind, "k": k, "t": t, **payload}
        try:
            body = json.dumps(msg, allow_nan=False)
        except ValueError:
            self.fail(key, k, t, f"non-finite value in the {key} answer of step {k}")
            return
        self._publisher(key).put(body)

    def fail(self, key, k, t, why):
        """Answers step k with ``error``: the coordinator ends the run naming this peer."""
        body = {"v": VERSION, "run": self.run, "nonce": self.nonce, "kind": "step", "k": k, "t": t, "error": why}
        self._publisher(key).put(json.dumps(body))
        self.error = why
        self.done.set()

    def serve(self, output_key):
        """Declares readiness (the output publisher and the liveliness token) and waits for the end."""
        self._publisher(output_key)

        def bridge_gone(sample):
            if sample.kind == self._zenoh.SampleKind.DELETE:
                # After the last step (k = N) this is the normal end, whatever arrives first.
                if self.expected <= self.setup["steps"]:
                    self.error = f"the coordinator went away while awaiting step {self.expected}"
                self.done.set()

        watch = self.session.liveliness().declare_subscriber(f"{self.prefix}/alive/bridge", bridge_gone, history=True)
        token = self.session.liveliness().declare_token(f"{self.prefix}/alive/{self.role}")
        self.done.wait()
        token.undeclare()
        watch.undeclare()
        self.session.close()


def _numbers(value, n, what, k):
    """``value`` as n Python floats (a NumPy array or any sequence), each finite."""
    try:
        out = [float(v) for v in value]
    except (TypeError, ValueError):
        raise Failed(f"step {k}: `{what}` must be {n} numbers")
    if len(out) != n:
        raise Failed(f"step {k}: `{what}` must be {n} numbers, got {len(out)}")
    for i, v in enumerate(out):
        if not math.isfinite(v):
            raise Failed(f"step {k}: `{what}`[{i}] = {v} is not finite")
    return out


def estimate_fields(out, k):
    """What ``estimate()`` returned, as the fields of an x̂ message (the in-process loop reads the
    same answer the same way): 12 numbers, or a dict with ``estimate`` and optionally ``sigma``,
    ``parameters`` (mass, roll bias) and ``health``."""
    if isinstance(out, dict):
        if out.get("estimate") is None:
            raise Failed(f"estimate() at step {k} returned a dict without `estimate`")
        fields = {"estimate": _numbers(out["estimate"], 12, "estimate", k)}
        if out.get("sigma") is not None:
            fields["sigma"] = _numbers(out["sigma"], 12, "sigma", k)
            if any(s < 0 for s in fields["sigma"]):
                raise Failed(f"step {k}: a σ is negative")
        if out.get("parameters") is not None:
            fields["parameters"] = _numbers(out["parameters"], 2, "parameters", k)
        if out.get("health") is not None:
            if out["health"] not in ("consistent", "diverged"):
                raise Failed(f'estimate() at step {k}: `health` is "consistent" or "diverged"')
            fields["health"] = out["health"]
        return fields
    return {"estimate": _numbers(out, 12, "estimate", k)}


def control_fields(out, k):
    """What ``control()`` returned, as the fields of a u message: 4 thrusts, or (thrusts, record)
    with the record ``{wrench, attitude_ref, saturated}``."""
    record = None
    if isinstance(out, tuple) and len(out) == 2 and not isinstance(out[0], (int, float)):
        out, record = out
    fields = {"thrust": _numbers(out, 4, "thrust", k)}
    if record is not None:
        fields["command"] = {
            "wrench": _numbers(record["wrench"], 4, "wrench", k),
            "attitude_ref": _numbers(record["attitude_ref"], 3, "attitude_ref", k),
            "saturated": bool(record["saturated"]),
        }
    return fields


def serve(component, role, run_id, connect=(), listen=(), timeout=30.0, name=None, low_latency=False):
    """Serves ``component`` as the ``role`` (``controller`` or ``estimator``) peer of run
    ``run_id`` until the run ends (``low_latency``: zenoh's low-latency transport, which the run's
    other processes must use too). Returns the refusal counts; raises ``RuntimeError`` when the run
    ended because of this peer (its component raised or answered NaN) or the coordinator went away."""
    if role not in OUTPUT:
        raise ValueError(f"role {role!r}: controller or estimator")
    method = "control" if role == "controller" else "estimate"
    if not callable(getattr(component, method, None)):
        raise ValueError(f"a {role} needs a method {method}() (docs/python.md)")
    args = argparse.Namespace(run_id=run_id, connect=list(connect), listen=list(listen), timeout=timeout,
                              zenoh_low_latency=bool(low_latency))
    peer = Peer(args, role, name)
    if callable(getattr(component, "setup", None)):
        component.setup(peer.setup)
    out_key = OUTPUT[role]

    def answer(msg, compute):
        try:
            fields = compute()
        except Failed as e:
            return peer.fail(out_key, msg["k"], msg["t"], str(e))
        except Exception as e:  # the component's own error: the run ends naming this peer
            return peer.fail(out_key, msg["k"], msg["t"], f"{type(e).__name__}: {e}")
        peer.send(out_key, "step", msg["k"], msg["t"], **fields)
        peer.advance()

    def reset():
        if callable(getattr(component, "reset", None)):
            component.reset()

    subs = []
    if role == "estimator":

        def on_y(msg):
            if msg["kind"] == "reset":  # a new episode: the estimator starts again
                return reset()
            if msg["kind"] == "probe":  # route check before step 0: pass it on
                return peer.send("xhat", "probe", msg["k"], msg["t"])
            k = msg["k"]
            answer(msg, lambda: estimate_fields(component.estimate(msg["measurement"], msg["applied_thrust"]), k))

        subs.append(peer.on("y", on_y))
    else:
        inbox = {}

        def offer(key, msg):
            if msg["kind"] == "reset":  # a new episode: the parameters last set, fresh state
                inbox.clear()
                reset()
                return peer.send("u", "reset", 0, 0.0)  # the acknowledgement the coordinator awaits
            if msg["kind"] == "probe":
                if key == "xhat":  # route check before step 0: pass it on
                    peer.send("u", "probe", msg["k"], msg["t"])
                return
            inbox[key] = msg
            if "r" in inbox and "xhat" in inbox:  # r_k and x̂_k arrive in either order
                r, x = inbox.pop("r"), inbox.pop("xhat")
                k = msg["k"]
                if x.get("parameters") is not None and callable(getattr(component, "adapt", None)):
                    component.adapt(x["parameters"])  # before u_k, as the Rust controller peer does
                answer(msg, lambda: control_fields(component.control(r["setpoint"], x["estimate"]), k))

        if callable(getattr(component, "parameters", None)) and callable(getattr(component, "set_parameters", None)):
            peer.parameters(component.parameters, component.set_parameters)
        subs.append(peer.on("r", lambda msg: offer("r", msg)))
        subs.append(peer.on("xhat", lambda msg: offer("xhat", msg)))
    peer.serve(out_key)
    del subs
    if peer.error:
        raise RuntimeError(f"{role}: {peer.error}")
    return dict(peer.refused, steps=peer.expected)
