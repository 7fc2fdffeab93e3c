"""The pida lockstep protocol (version 2) for the example peers: the package's own implementation,
python/pida/peer.py, loaded by its path so that these scripts need only `eclipse-zenoh` and the
standard library, not the built package (docs/protocol.md, docs/python.md).

A peer written with the package instead serves an object: `pida.peer.serve(obj, "controller", run_id,
connect=[...])`. These scripts keep the message-level form: `Peer(args, role)`, `on(key, handler)`,
`send(...)`, `serve(output_key)`; `serve` here also prints the refusal counts as one JSON line
(`refused: {...}`) when the peer leaves.
"""
import importlib.util
import json
import pathlib

_path = pathlib.Path(__file__).resolve().parents[2] / "python" / "pida" / "peer.py"
_spec = importlib.util.spec_from_file_location("pida_protocol", _path)
_protocol = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_protocol)

VERSION, Refused, arguments = _protocol.VERSION, _protocol.Refused, _protocol.arguments


class Peer(_protocol.Peer):
    """The package's peer, printing its refusal counts when it leaves."""

    def serve(self, output_key):
        super().serve(output_key)
        print(f"refused: {json.dumps(self.refused)}", flush=True)
        if self.error:
            raise SystemExit(f"{self.role}: {self.error}")
