"""Type stubs of nac.learn (the Rust learners on Gymnasium environments)."""

from dataclasses import dataclass
from typing import Any, Callable, Literal, Optional, Union, overload

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorEnv
from numpy.typing import ArrayLike, NDArray

from .batch import BatchTrainResult, IterationInfo
from .paper_learners import PaperTrainResult

_Array = NDArray[np.float64]
Features = Union[str, Callable[[_Array], ArrayLike]]

def feature_map(observation_space: gym.Space[Any], features: Features) -> tuple[Callable[[_Array], _Array], int]: ...

@dataclass(frozen=True)
class TrainResult:
    learner: str
    termination: str
    detail: Optional[str]
    updates: NDArray[np.int64]
    steps: NDArray[np.int64]
    estimated_j: _Array
    step_norm: _Array
    gains: _Array
    sigmas: _Array
    gain: _Array
    sigma: _Array
    total_steps: int
    total_updates: int
    final_policy_stable: Optional[bool] = None
    def act(self, features: ArrayLike) -> _Array: ...

def train_callback(
    env: gym.Env[Any, Any],
    learner: str = "episodic_nac",
    *,
    seed: int = 0,
    max_updates: Optional[int] = None,
    max_steps: Optional[int] = None,
    features: Features = "affine",
    gamma: float = 0.99,
    horizon: Optional[int] = None,
    gain: Optional[ArrayLike] = None,
    sigma: Optional[ArrayLike] = None,
    step: str = "kl",
    epsilon: Optional[float] = None,
    alpha: Optional[float] = None,
    rollouts_per_update: Optional[int] = None,
    baseline: bool = True,
    normalized: bool = True,
    clip_actions: bool = True,
    basis_scale: float = 1.0,
    callback: Optional[Callable[[dict[str, Any]], Optional[bool]]] = None,
) -> TrainResult: ...

def mean_return(
    env: gym.Env[Any, Any],
    gain: ArrayLike,
    *,
    features: Features = "affine",
    episodes: int = 10,
    seed: int = 0,
    clip_actions: bool = True,
    max_steps: int = 100_000,
) -> float: ...

_PaperLearner = Literal["episodic_nac", "nac", "reinforce", "gpomdp"]

@overload
def train(
    env: Union[str, gym.Env[Any, Any]],
    learner: Literal["episodic_nac", "nac"],
    *,
    policy: Literal["linear", "rff"],
    total_steps: Optional[int] = None,
    seed: int = 0,
    callback: Optional[Callable[[dict[str, Any]], Optional[bool]]] = None,
    **kwargs: Any,
) -> PaperTrainResult: ...
@overload
def train(
    env: gym.Env[Any, Any],
    learner: _PaperLearner,
    *,
    total_steps: Optional[int] = None,
    seed: int = 0,
    callback: Optional[Callable[[dict[str, Any]], Optional[bool]]] = None,
    **kwargs: Any,
) -> TrainResult: ...
@overload
def train(
    env: Union[str, gym.Env[Any, Any], VectorEnv[Any, Any, Any]],
    learner: Optional[Literal["natural_gradient"]] = None,
    *,
    total_steps: Optional[int] = None,
    seed: int = 0,
    policy: Optional[str] = None,
    num_envs: Optional[int] = None,
    vectorization: Optional[str] = None,
    concurrent_baseline: Optional[bool] = None,
    progress: Optional[bool] = None,
    callback: Optional[Callable[[IterationInfo], Optional[bool]]] = None,
    checkpoint: Any = None,
    checkpoint_every: Optional[int] = None,
    resume: Any = None,
    **kwargs: Any,
) -> BatchTrainResult: ...
