from os import PathLike
from typing import Any, Optional, Sequence

import numpy as np
import numpy.typing as npt

__version__: str

class Flight:
    @property
    def columns(self) -> list[str]: ...
    def __getitem__(self, name: str) -> npt.NDArray[np.float64]: ...
    @property
    def samples(self) -> dict[str, npt.NDArray[np.float64]]: ...
    @property
    def metrics(self) -> dict[str, Any]: ...
    def to_csv(self, path: str | PathLike[str]) -> None: ...
    def __len__(self) -> int: ...

def fly(
    scenario: str | PathLike[str] | dict[str, Any],
    controller: Optional[str | Any] = None,
    estimator: Optional[str | Any] = None,
    seed: Optional[int] = None,
    transport: str = "in-process",
    gains: Optional[str | PathLike[str] | dict[str, Any]] = None,
    airframe: Optional[str] = None,
    fmu: Optional[str | PathLike[str]] = None,
) -> Flight: ...
def scenarios() -> list[str]: ...
def setup_of(
    scenario: str | PathLike[str] | dict[str, Any],
    controller: Optional[str] = None,
    seed: Optional[int] = None,
    estimator: str = "none",
    gains: Optional[str | PathLike[str] | dict[str, Any]] = None,
) -> dict[str, Any]: ...

class VecEnv:
    def __init__(
        self,
        n: int,
        task: str = "hover",
        action: str = "thrust",
        estimator: str = "truth",
        scenario: Optional[str] = None,
        max_steps: Optional[int] = None,
        spread: float = 0.2,
        threads: int = 1,
        seed: int = 0,
    ) -> None: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def max_steps(self) -> int: ...
    @property
    def period(self) -> float: ...
    def reset_one(self, i: int, obs: npt.NDArray[np.float32], seed: Optional[int] = None) -> None: ...
    def step(
        self,
        actions: npt.NDArray[np.float64],
        obs: npt.NDArray[np.float32],
        rewards: npt.NDArray[np.float64],
        terminated: npt.NDArray[np.bool_],
        truncated: npt.NDArray[np.bool_],
    ) -> None: ...

class Plant:
    def __init__(
        self,
        params: Optional[dict[str, Any]] = None,
        state: Optional[Sequence[float]] = None,
        seed: int = 1,
        airframe: Optional[str] = None,
    ) -> None: ...
    def step(self, thrust: Sequence[float], h: float = 0.001) -> None: ...
    def measure(self) -> dict[str, Any]: ...
    @property
    def state(self) -> npt.NDArray[np.float64]: ...
    @state.setter
    def state(self, value: Sequence[float]) -> None: ...
    @property
    def time(self) -> float: ...
    @property
    def applied_thrust(self) -> list[float]: ...
    @property
    def rotor_speeds(self) -> list[float]: ...
    @property
    def state_of_charge(self) -> float: ...
    @property
    def hover_thrust(self) -> float: ...
    @property
    def params(self) -> dict[str, Any]: ...
    def snapshot(self) -> bytes: ...
    @staticmethod
    def restore(snapshot: bytes) -> "Plant": ...
