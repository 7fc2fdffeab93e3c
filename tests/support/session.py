"""The zenoh session the Python test helpers open: peer mode, no multicast scouting, connected to
the run's endpoint, listening on a free local port (peers reach each other directly)."""
import json

import zenoh


def open_session(endpoint):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/autoconnect_strategy", '"greater-zid"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("listen/endpoints", json.dumps(["tcp/127.0.0.1:0"]))
    return zenoh.open(conf)
