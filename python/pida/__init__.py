"""pida-cosim's quadcopter flight stack from Python (docs/python.md).

``pida.fly(scenario, ...)`` flies a scenario in this process exactly as ``pida fly`` does (the same
CSV, byte for byte) and returns its samples as NumPy arrays named like the CSV's columns and its
metrics as a dict; its controller and estimator are the line-up's, by name, or Python objects
(``control(setpoint, estimate)``, ``estimate(measurement, applied_thrust)``), the same objects
``pida.peer.serve`` serves over zenoh. ``pida.Plant`` is the quadcopter alone, one step at a time
(docs/plant.md); ``pida.envs`` holds the Gymnasium environments, registered on import.
"""

from . import envs, peer
from ._core import Flight, Plant, VecEnv, __version__, fly, scenarios
from ._core import setup_of as setup

envs.register()

__all__ = ["Flight", "Plant", "VecEnv", "envs", "fly", "peer", "scenarios", "setup", "__version__"]
