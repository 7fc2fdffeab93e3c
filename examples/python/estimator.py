"""A Python estimator peer: the raw sensors passed through, held on dropout (what `--estimator none`
does in Rust, so a run with it is byte-identical to the in-process run).

    python examples/python/estimator.py --run-id RUN --connect tcp/127.0.0.1:7447
"""
from pida_peer import Peer, arguments

args = arguments(__doc__).parse_args()
peer = Peer(args, "estimator")
x0 = list(peer.setup["initial_state"])
x0[3:6] = [0.0, 0.0, 0.0]  # no sensor measures body velocity
x = list(x0)


def on_measurement(msg):
    if msg["kind"] == "reset":  # a new episode (tuning): start again from x0 at step 0
        x[:] = x0
        return
    # Only accepted messages get here (the helper refused stale, foreign and malformed ones).
    if msg["kind"] == "probe":  # route check before step 0: pass it on
        return peer.send("xhat", "probe", msg["k"], msg["t"])
    y = msg["measurement"]
    if y["attitude"] is not None:
        x[6:9] = y["attitude"]
    if y["rates"] is not None:
        x[9:12] = y["rates"]
    if y["position"] is not None:
        x[0:3] = y["position"]
    if y["altitude"] is not None:
        x[2] = -y["altitude"]  # the barometer overrides the position sensor's z
    peer.send("xhat", "step", msg["k"], msg["t"], estimate=x)
    peer.advance()


sub = peer.on("y", on_measurement)
peer.serve("xhat")
print(f"estimator: run {args.run_id} ended after {peer.expected} steps")
