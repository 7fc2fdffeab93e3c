"""Test helper: a tuning worker that takes jobs and never answers, then dies.

It declares what a `pida worker` declares (the token pida/workers/alive/<id> and the queryable
pida/workers/<id>/eval), holds every evaluation query it is sent without replying, and once it has
taken JOBS of them (or waited 60 s) it holds on for half a second more (taking whatever else comes)
and exits, dropping its token. Every job it took is lost with it:
a tuner whose result still equals the local run re-dispatched them all.

    python blackhole_worker.py ID ENDPOINT JOBS
"""
import json
import sys
import threading
import time

import zenoh

wid, endpoint, jobs = sys.argv[1], sys.argv[2], int(sys.argv[3])
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
session = zenoh.open(conf)
held = []
enough = threading.Event()


def on_query(query):
    held.append(query)  # never answered
    if len(held) >= jobs:
        enough.set()


queryable = session.declare_queryable(f"pida/workers/{wid}/eval", on_query)
token = session.liveliness().declare_token(f"pida/workers/alive/{wid}")
enough.wait(60.0)
time.sleep(0.5)
print(f"blackhole: took {len(held)} jobs, answered 0", flush=True)
token.undeclare()
queryable.undeclare()
session.close()
