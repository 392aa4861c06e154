"""Type stubs of nac.batch (the batch natural gradient behind ``nac.train(env_id, total_steps=…)``)."""

import os
from dataclasses import dataclass
from typing import Any, Callable, Optional, Union

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorEnv
from numpy.typing import NDArray

from ._native import Policy

POLICY_DEFAULTS: dict[str, dict[str, Any]]
DEFAULTS: dict[str, Any]
MLP_HIDDEN: tuple[int, int]
BASELINE_FEATURES: int
FISHER_SUBSAMPLE: int
DAMPED_STEP: bool
MLP_INIT: str

def default_hyperparams(env_id: Optional[str] = None, policy: Optional[str] = None) -> dict[str, Any]: ...

@dataclass
class IterationInfo:
    iteration: int
    step: int
    policy: Policy
    env_seconds: float
    learner_seconds: float
    mean_return: float
    kl: float
    entropy: float
    row: dict[str, Any] = ...

@dataclass
class BatchTrainResult:
    policy: Policy
    history: list[dict[str, Any]]
    total_steps: int
    termination: str
    @property
    def env_seconds(self) -> float: ...
    @property
    def learner_seconds(self) -> float: ...

@dataclass(frozen=True)
class EvaluationResult:
    returns: NDArray[np.float64]
    mean: float

def load_policy(path: Union[str, os.PathLike[str]]) -> Policy: ...

def train_batch(
    env: Union[str, gym.Env[Any, Any], VectorEnv[Any, Any, Any]],
    *,
    total_steps: Optional[int] = None,
    seed: int = 0,
    policy: Optional[str] = None,
    num_envs: Optional[int] = None,
    vectorization: Optional[str] = None,
    concurrent_baseline: Optional[bool] = None,
    progress: Optional[bool] = None,
    callback: Optional[Callable[[IterationInfo], Optional[bool]]] = None,
    checkpoint: Optional[Union[str, os.PathLike[str]]] = None,
    checkpoint_every: Optional[int] = None,
    resume: Optional[Union[str, os.PathLike[str]]] = None,
    **hyperparameters: Any,
) -> BatchTrainResult: ...

def evaluate(
    policy: Policy,
    env: Union[str, gym.Env[Any, Any]],
    episodes: int = 10,
    seed: int = 0,
    max_steps: int = 100_000,
) -> EvaluationResult: ...
