"""Test helper: a viewer of `pida ... --live`, speaking the Foxglove WebSocket protocol with the
independent `websockets` client: connects (retrying while the server starts), subscribes to every
advertised channel, and reads binary message frames (opcode 1: subscription id u32 LE, log time u64
LE, the JSON payload) until the server goes away or SECONDS pass.

    python live_client.py ws://HOST:PORT SECONDS [--slow]
Prints one JSON line: the advertised channels (topic -> schema name, encoding), the messages per
topic, whether each topic's log times and `t` values only increased, the first and last `t` of
/truth, and the `/tuning` iterations seen and their best values in arrival order. `--slow` sleeps 50 ms after each frame: a viewer
that cannot keep up.
"""
import json
import struct
import sys
import time

from websockets.sync.client import connect

url, seconds = sys.argv[1], float(sys.argv[2])
slow = "--slow" in sys.argv
deadline = time.time() + seconds
ws = None
while ws is None:
    try:
        ws = connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=2, max_size=None)
    except OSError:
        if time.time() > deadline:
            raise
        time.sleep(0.05)

channels, subs = {}, {}
counts, ordered, last_time, last_t = {}, {}, {}, {}
first_truth, last_truth, iterations, bests = None, None, set(), []
try:
    while time.time() < deadline:
        try:
            msg = ws.recv(timeout=max(0.05, deadline - time.time()))
        except TimeoutError:
            break
        if isinstance(msg, str):
            m = json.loads(msg)
            if m.get("op") == "advertise":
                new = []
                for c in m["channels"]:
                    channels[c["topic"]] = {"schema": c.get("schemaName"), "encoding": c["encoding"],
                                            "schemaEncoding": c.get("schemaEncoding")}
                    json.loads(c["schema"])  # every schema is JSON Schema text
                    sid = len(subs) + 1
                    subs[sid] = c["topic"]
                    new.append({"id": sid, "channelId": c["id"]})
                ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            continue
        assert msg[0] == 1, msg[0]
        sid, log_time = struct.unpack_from("<IQ", msg, 1)
        topic = subs[sid]
        body = json.loads(msg[13:])
        counts[topic] = counts.get(topic, 0) + 1
        t = body.get("t", body.get("iteration"))
        ok = ordered.get(topic, True)
        if topic in last_time and log_time < last_time[topic]:
            ok = False
        if t is not None and topic in last_t and t < last_t[topic]:
            ok = False
        ordered[topic] = ok
        last_time[topic] = log_time
        if t is not None:
            last_t[topic] = t
        if topic == "/truth":
            first_truth = body["t"] if first_truth is None else first_truth
            last_truth = body["t"]
        if topic == "/tuning":
            iterations.add(body["iteration"])
            bests.append(body["best"])
        if slow:
            time.sleep(0.05)
except Exception as e:  # the server going away ends the viewing
    if "ConnectionClosed" not in type(e).__name__:
        raise
print(json.dumps({"channels": channels, "counts": counts, "ordered": ordered,
                  "first_truth": first_truth, "last_truth": last_truth,
                  "iterations": sorted(iterations), "bests": bests}))
