"""The pida lockstep protocol (version 2) for Python peers; see docs/protocol.md.

A peer joins a run, gets the run's setup and session nonce, answers one message per step, and leaves when
the run ends or the coordinator goes away. Only `eclipse-zenoh` (1.10.x) and the standard library are
needed.

The helper applies the receiver's rules of docs/protocol.md before a handler sees a message, exactly as
the Rust peers do: a message is refused and counted as `malformed` (not JSON, not an object, a field
missing or of the wrong type, a step without its payload, or a handler that cannot read it),
`version` (v != 2), `foreign_run` (another run id, or our id without our session's nonce: a stranger) or
`stale` (a step other than the awaited one, or a second copy of it on the same key). No refused message
ends the peer; the counts are printed as one JSON line when it leaves (`refused: {...}`).
"""
import argparse
import json
import threading
import time

import zenoh

VERSION = 2
# The payload a step message must carry, per input key.
PAYLOAD = {"y": ("measurement", "applied_thrust"), "r": ("setpoint",), "xhat": ("estimate",)}
KINDS = ("step", "probe", "end", "reset")


class Refused(Exception):
    """A message the protocol refuses; `reason` is one of the four counted reasons."""

    def __init__(self, reason, why):
        super().__init__(why)
        self.reason = reason


def arguments(description):
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--run-id", required=True)
    p.add_argument("--connect", action="append", default=[], help="e.g. tcp/127.0.0.1:7447")
    p.add_argument("--listen", action="append", default=[], help="default tcp/127.0.0.1:0")
    p.add_argument("--timeout", type=float, default=30.0, help="longest wait for the coordinator, s")
    return p


class Peer:
    """One role of one run: `on(key, handler)` per input, `send(key, kind, k, t, **payload)` to answer."""

    def __init__(self, args, role):
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/multicast/enabled", "false")
        # Of two peers that find each other by gossip only one connects (see bridge::net).
        conf.insert_json5("scouting/gossip/autoconnect_strategy", '"greater-zid"')
        conf.insert_json5("connect/endpoints", json.dumps(args.connect))
        # Peers reach each other directly: listen where the others can connect.
        conf.insert_json5("listen/endpoints", json.dumps(args.listen or ["tcp/127.0.0.1:0"]))
        self.session = zenoh.open(conf)
        self.run, self.role, self.timeout = args.run_id, role, args.timeout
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
        body = json.dumps({"v": VERSION, "run": self.run, "role": self.role, "name": f"python-{self.role}"})
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            # No reply at all means the coordinator's queryable is not known yet: ask again.
            for reply in self.session.get(f"{self.prefix}/join", payload=body, timeout=5.0):
                if reply.ok is None:
                    raise SystemExit(f"refused: {reply.err.payload.to_string()}")
                welcome = json.loads(reply.ok.payload.to_bytes())
                if not isinstance(welcome.get("nonce"), str) or not welcome["nonce"]:
                    raise SystemExit("bad welcome: no session nonce (a coordinator of protocol version 1?)")
                return welcome
            time.sleep(0.05)
        raise SystemExit(f"no coordinator for run {self.run}")

    def check(self, key, raw):
        """The message on `key` if the protocol accepts it; raises Refused (with the reason) if not.
        The checks run in the Rust peers' order: shape of the envelope, version, run, nonce, kind and
        payload, step index."""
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
        """Calls `handler(msg)` for every accepted message on `key` (steps, probes, resets); `end` ends
        the peer. Refusals are counted, never passed on, and never end the peer."""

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
        """Makes the controller tunable (`pida tune --transport zenoh`): `describe()` lists
        {name, value, lo, hi}; `set_values({name: value})` checks and keeps them for the next `reset`
        (raise ValueError to refuse, with the reason)."""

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
                f"{self.prefix}/{key}", congestion_control=zenoh.CongestionControl.BLOCK
            )
        return self.publishers[key]

    def send(self, key, kind, k, t, **payload):
        """Publishes one message. JSON has no NaN: a non-finite value is not sent as an invalid
        literal; the step is answered with `error` instead, which ends the run naming this peer."""
        msg = {"v": VERSION, "run": self.run, "nonce": self.nonce, "kind": kind, "k": k, "t": t, **payload}
        try:
            body = json.dumps(msg, allow_nan=False)
        except ValueError:
            why = f"non-finite value in the {key} answer of step {k}"
            body = json.dumps({"v": VERSION, "run": self.run, "nonce": self.nonce, "kind": kind, "k": k,
                               "t": t, "error": why})
            self.error = why
            self.done.set()
        self._publisher(key).put(body)

    def serve(self, output_key):
        """Declares readiness (the output publisher and the liveliness token) and waits for the end."""
        self._publisher(output_key)

        def bridge_gone(sample):
            if sample.kind == zenoh.SampleKind.DELETE:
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
        print(f"refused: {json.dumps(self.refused)}", flush=True)
        if self.error:
            raise SystemExit(f"{self.role}: {self.error}")
