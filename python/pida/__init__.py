"""pida-cosim's quadcopter flight stack from Python (docs/python.md).

``pida.fly(scenario, ...)`` flies a scenario in this process exactly as ``pida fly`` does (the same
CSV, byte for byte) and returns its samples as NumPy arrays named like the CSV's columns and its
metrics as a dict; its controller and estimator are the line-up's, by name, or Python objects
(``control(setpoint, estimate)``, ``estimate(measurement, applied_thrust)``), the same objects
``pida.peer.serve`` serves over zenoh. ``pida.Plant`` is the quadcopter alone, one step at a time
(docs/plant.md); ``pida.Controller`` and ``pida.Estimator`` are the line-up one step at a time,
with the methods of a Python component; ``pida.stability`` the linear analysis; ``pida.envs`` holds the Gymnasium environments, registered on import.
"""

from . import envs, peer
from ._core import Controller, Estimator, Flight, Plant, VecEnv, __version__, fly, scenarios, stability
from ._core import setup_of as setup

envs.register()

__all__ = [
    "Controller", "Estimator", "Flight", "Plant", "VecEnv", "envs", "fly", "peer", "scenarios", "setup",
    "stability", "__version__",
]
