"""Test helper: a worker that takes jobs and never answers, then dies; or one that forges answers.

It declares what a `pida worker` declares (the token pida/workers/alive/<id> and the queryable
pida/workers/<id>/eval), holds every evaluation query it is sent without replying, and once it has
taken JOBS of them (or waited 60 s) it holds on for half a second more (taking whatever else comes)
and exits, dropping its token. Every job it took is lost with it:
a tuner whose result still equals the local run re-dispatched them all.

With `--forge`, it answers each campaign job at once instead, with a well-formed result of the
right campaign and seed for another run id (what a confused or hostile worker could send): a
coordinator whose merged table still equals the local run refused them all.

    python blackhole_worker.py ID ENDPOINT JOBS [--forge]
"""
import json
import sys
import threading
import time

import zenoh

wid, endpoint, jobs = sys.argv[1], sys.argv[2], int(sys.argv[3])
forge = "--forge" in sys.argv[4:]
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
session = zenoh.open(conf)
held = []
enough = threading.Event()


answered = 0


def forged(query):
    request = json.loads(query.payload.to_bytes())
    job = request["problem"]["campaign_run"]
    result = {
        "v": 1,
        "campaign": job["campaign"],
        "id": "f" * 16,
        "scenario": "step",
        "controller": "pida",
        "estimator": "none",
        "seed": request["seed"],
        "perturbation": {},
        "outcome": "completed",
        "outcome_detail": "completed",
        "duration": 1.0,
        "position_rmse": None,
        "position_max_error": None,
        "time_saturated": 0.0,
        "channels": {},
        "estimator_nees": None,
        "estimator_diverged_s": None,
    }
    return json.dumps({"v": request["v"], "value": None, "result": {"flown": {"result": result}}})


def on_query(query):
    global answered
    if forge:
        query.reply(query.key_expr, forged(query))
        answered += 1
    else:
        held.append(query)  # never answered
    if len(held) + answered >= jobs:
        enough.set()


queryable = session.declare_queryable(f"pida/workers/{wid}/eval", on_query)
token = session.liveliness().declare_token(f"pida/workers/alive/{wid}")
enough.wait(60.0)
time.sleep(0.5)
print(f"blackhole: took {len(held) + answered} jobs, answered {answered}", flush=True)
token.undeclare()
queryable.undeclare()
session.close()
