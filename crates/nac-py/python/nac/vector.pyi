"""Type stubs of nac.vector (the native vector environment)."""

from typing import Any, Callable, Optional, Sequence, Union

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorEnv
from numpy.typing import ArrayLike, NDArray

from .oracles import Lqr, Mdp

class NacVectorEnv(VectorEnv[NDArray[Any], NDArray[Any], NDArray[Any]]):
    metadata: dict[str, Any]
    num_envs: int
    single_env: gym.Env[Any, Any]
    oracle: Union[Lqr, Mdp]
    def __init__(self, env_id: str, num_envs: int, **kwargs: Any) -> None: ...
    def reset(self, *, seed: Optional[Union[int, Sequence[int]]] = None,
              options: Optional[dict[str, Any]] = None) -> tuple[NDArray[Any], dict[str, Any]]: ...
    def step(self, actions: ArrayLike) -> tuple[NDArray[Any], NDArray[np.float64], NDArray[np.bool_],
                                                NDArray[np.bool_], dict[str, Any]]: ...
    def close_extras(self, **kwargs: Any) -> None: ...

VECTOR_ENTRY_POINTS: dict[str, Callable[..., NacVectorEnv]]
