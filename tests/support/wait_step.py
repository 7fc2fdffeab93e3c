"""Test helper: waits until a running lockstep run has reached step K, watching its telemetry.

Exits 0 (printing the step seen) once a telemetry record of step k >= K arrives; exits 2 if the run
ends first or nothing arrives within the time-out. Subscribing to the telemetry changes nothing in the
run's bits (the coordinator only encodes it while someone listens). Lets a test kill a peer mid-run
whatever the machine's speed.

    python wait_step.py RUN ENDPOINT K [TIMEOUT_S]
"""
import json
import sys
import threading

from session import open_session

run, endpoint, target = sys.argv[1], sys.argv[2], int(sys.argv[3])
timeout = float(sys.argv[4]) if len(sys.argv) > 4 else 120.0
session = open_session(endpoint)
done = threading.Event()
result = {"code": 2, "why": f"no telemetry of step {target} within {timeout} s"}


def on(sample):
    try:
        m = json.loads(sample.payload.to_bytes())
    except ValueError:
        return
    if m.get("kind") == "end" and not done.is_set():
        result.update(code=2, why=f"the run ended at step {m.get('k')} before step {target}")
        done.set()
    elif m.get("kind") == "step" and m.get("k", -1) >= target and not done.is_set():
        result.update(code=0, why=f"at step {m['k']}")
        done.set()


sub = session.declare_subscriber(f"pida/{run}/telemetry", on)
done.wait(timeout)
print(f"wait_step: {result['why']}", flush=True)
session.close()
sys.exit(result["code"])
