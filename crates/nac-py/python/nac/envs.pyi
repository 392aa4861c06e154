"""Type stubs of nac.envs (the Gymnasium environments under ``nac/``)."""

from typing import Any, Optional, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._native import NativeEnv
from .oracles import Lqr, Mdp

_Array = NDArray[np.float64]

class _RustEnv(gym.Env[_Array, _Array]):
    metadata: dict[str, Any]
    oracle: Lqr
    gamma: float
    def __init__(self, native: NativeEnv, oracle: Lqr) -> None: ...
    def reset(self, *, seed: Optional[int] = None,
              options: Optional[dict[str, Any]] = None) -> tuple[_Array, dict[str, Any]]: ...
    def step(self, action: ArrayLike) -> tuple[_Array, SupportsFloat, bool, bool, dict[str, Any]]: ...

class CartPolePeters2003Env(_RustEnv):
    spec_kwargs: dict[str, Any]
    def __init__(self, dt: Optional[float] = None, noise_sd: float = 0.0) -> None: ...

class CartPoleNonlinearEnv(_RustEnv):
    linearization: Lqr
    spec_kwargs: dict[str, Any]
    def __init__(self, dt: Optional[float] = None, noise_sd: float = 0.0) -> None: ...

class LqrEnv(_RustEnv):
    spec_kwargs: dict[str, Any]
    def __init__(self, A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike, gamma: float,
                 W: Optional[ArrayLike] = None, mu0: Optional[ArrayLike] = None,
                 S0: Optional[ArrayLike] = None) -> None: ...

class TabularEnv(gym.Env[int, int]):
    metadata: dict[str, Any]
    oracle: Mdp
    gamma: float
    def __init__(self, mdp: Mdp) -> None: ...
    def reset(self, *, seed: Optional[int] = None,
              options: Optional[dict[str, Any]] = None) -> tuple[int, dict[str, Any]]: ...
    def step(self, action: ArrayLike) -> tuple[int, SupportsFloat, bool, bool, dict[str, Any]]: ...

class TwoStateEnv(TabularEnv):
    def __init__(self, gamma: float = 0.9) -> None: ...

class ChainEnv(TabularEnv):
    def __init__(self, n_states: int = 5, gamma: float = 0.9) -> None: ...

class RiverSwimEnv(TabularEnv):
    def __init__(self, gamma: float = 0.95) -> None: ...

class GarnetEnv(TabularEnv):
    def __init__(self, n_states: int = 10, n_actions: int = 3, branching: int = 2, gamma: float = 0.9,
                 seed: int = 0) -> None: ...

ENV_IDS: dict[str, str]
