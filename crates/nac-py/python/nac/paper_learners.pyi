"""Type stubs of nac.paper_learners (the paper's learners on the batch learner's policies)."""

from dataclasses import dataclass
from typing import Any, Callable, Optional, Union

import gymnasium as gym

from ._native import Policy

@dataclass
class PaperTrainResult:
    learner: str
    policy: Policy
    history: list[dict[str, Any]]
    total_steps: int
    total_updates: int
    normalizer_steps: int
    termination: str
    detail: Optional[str]
    @property
    def env_seconds(self) -> float: ...
    @property
    def learner_seconds(self) -> float: ...

def train_paper(
    env: Union[str, gym.Env[Any, Any]],
    learner: str,
    *,
    policy: str,
    total_steps: Optional[int] = None,
    max_updates: Optional[int] = None,
    seed: int = 0,
    features: int = 300,
    normalizer_steps: int = 1000,
    init_std: float = 1.0,
    gamma: float = 0.99,
    horizon: Optional[int] = None,
    step: str = "kl",
    epsilon: Optional[float] = None,
    alpha: Optional[float] = None,
    rollouts_per_update: Optional[int] = None,
    baseline: bool = True,
    lam: float = 0.0,
    clip_actions: bool = True,
    callback: Optional[Callable[[dict[str, Any]], Optional[bool]]] = None,
) -> PaperTrainResult: ...
