"""Test helper: a rogue on the zenoh network of a running lockstep run.

It eavesdrops on pida/<run>/y, learns the session nonce from the coordinator's step messages, and once
its own publisher on y is matched (the estimator can hear it), injects on y at the next step it sees:
one malformed message, one of protocol version 3, one of another run, one stale step (k - 50, with the
nonce), and a stranger's `end` (our run id, no nonce). A peer that follows docs/protocol.md refuses all
five, counts them as malformed 1, version 1, foreign_run 2, stale 1, and goes on.

    python rogue.py RUN ENDPOINT
"""
import json
import sys
import threading
import time

import zenoh
from session import open_session

run, endpoint = sys.argv[1], sys.argv[2]
session = open_session(endpoint)
key = f"pida/{run}/y"
pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
fired = threading.Event()
lock = threading.Lock()


def inject(m):
    n, k = m["nonce"], m["k"]
    stale = dict(m, k=k - 50, t=(k - 50) * 1e-3)
    for body in [
        b'{"v":2,"run":"' + run.encode() + b'","kind":"st',
        json.dumps(dict(stale, v=3)).encode(),
        json.dumps(dict(stale, run="someone-else")).encode(),
        json.dumps(stale).encode(),
        json.dumps({"v": 2, "run": run, "kind": "end", "k": k, "t": k * 1e-3}).encode(),
    ]:
        pub.put(body)
    print(f"rogue: fired at k={k} (nonce {n})", flush=True)


def on_y(sample):
    if fired.is_set() or not pub.matching_status.matching:
        return
    m = json.loads(sample.payload.to_bytes())
    if m.get("kind") != "step" or m.get("k", 0) < 100:
        return
    with lock:
        if not fired.is_set():
            inject(m)
            fired.set()


sub = session.declare_subscriber(key, on_y)
if not fired.wait(120.0):
    print("rogue: never saw a step to answer", flush=True)
    sys.exit(1)
time.sleep(0.5)
session.close()
