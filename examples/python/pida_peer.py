"""The pida lockstep protocol (version 1) for Python peers; see docs/protocol.md.

A peer joins a run, gets the run's setup, answers one message per step, and leaves when the run ends or
the coordinator goes away. Only `eclipse-zenoh` (1.10.x) and the standard library are needed.
"""
import argparse
import json
import threading
import time

import zenoh

VERSION = 1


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
        self.last_k = -1
        self.setup = self._join()

    def _join(self):
        body = json.dumps({"v": VERSION, "run": self.run, "role": self.role, "name": f"python-{self.role}"})
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            # No reply at all means the coordinator's queryable is not known yet: ask again.
            for reply in self.session.get(f"{self.prefix}/join", payload=body, timeout=5.0):
                if reply.ok is None:
                    raise SystemExit(f"refused: {reply.err.payload.to_string()}")
                return json.loads(reply.ok.payload.to_bytes())["setup"]
            time.sleep(0.05)
        raise SystemExit(f"no coordinator for run {self.run}")

    def on(self, key, handler):
        def callback(sample):
            try:
                msg = json.loads(sample.payload.to_bytes())
                if msg.get("v") != VERSION or msg.get("run") != self.run:
                    return  # refused: another version or another run
                if msg["kind"] == "end":
                    self.done.set()
                else:
                    if msg["kind"] == "step":
                        self.last_k = max(self.last_k, msg["k"])
                    handler(msg)
            except Exception as e:  # a bad message must not kill the peer silently
                self.error = f"{key}: {e!r}"
                self.done.set()

        return self.session.declare_subscriber(f"{self.prefix}/{key}", callback)

    def parameters(self, describe, set_values):
        """Makes the controller tunable (`pida tune --transport zenoh`): `describe()` lists
        {name, value, lo, hi}; `set_values({name: value})` checks and keeps them for the next `reset`
        (raise ValueError to refuse, with the reason)."""

        def on_query(query):
            try:
                msg = json.loads(query.payload.to_bytes()) if query.payload is not None else {}
                if msg.get("v") != VERSION or msg.get("run") != self.run:
                    raise ValueError(f"refused: version {msg.get('v')} / run {msg.get('run')!r}")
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
        self._publisher(key).put(json.dumps({"v": VERSION, "run": self.run, "kind": kind, "k": k, "t": t, **payload}))

    def serve(self, output_key):
        """Declares readiness (the output publisher and the liveliness token) and waits for the end."""
        self._publisher(output_key)

        def bridge_gone(sample):
            if sample.kind == zenoh.SampleKind.DELETE:
                # After the last step (k = N) this is the normal end, whatever arrives first.
                if self.last_k < self.setup["steps"]:
                    self.error = f"the coordinator went away after step {self.last_k}"
                self.done.set()

        watch = self.session.liveliness().declare_subscriber(f"{self.prefix}/alive/bridge", bridge_gone, history=True)
        token = self.session.liveliness().declare_token(f"{self.prefix}/alive/{self.role}")
        self.done.wait()
        token.undeclare()
        watch.undeclare()
        self.session.close()
        if self.error:
            raise SystemExit(f"{self.role}: {self.error}")
