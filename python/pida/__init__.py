"""pida-cosim's quadcopter flight stack from Python.

``pida.fly(scenario, ...)`` flies a scenario in this process exactly as ``pida fly`` does (the same
CSV, byte for byte) and returns its samples as NumPy arrays named like the CSV's columns and its
metrics as a dict; ``pida.Plant`` is the quadcopter alone, one step at a time (docs/plant.md).
"""

from ._core import Flight, Plant, __version__, fly, scenarios

__all__ = ["Flight", "Plant", "fly", "scenarios", "__version__"]
