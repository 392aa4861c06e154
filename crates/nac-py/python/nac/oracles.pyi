"""Type stubs of nac.oracles (the exact LQR and MDP oracles)."""

from dataclasses import dataclass
from typing import Any, Callable, Optional

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._native import SingularError as SingularError

_Array = NDArray[np.float64]

@dataclass(frozen=True)
class LqrEvaluation:
    K: _Array
    sigma: _Array
    scaled_radius: float
    J: float
    J_norm: float
    grad_J: _Array
    grad_J_norm: _Array
    fisher: _Array
    natural_gradient: Optional[_Array]
    natural_gradient_error: Optional[str]
    P: _Array
    c: float
    second_moment: _Array
    H: _Array
    q0: float

@dataclass(frozen=True)
class LqrOptimum:
    K: _Array
    P: _Array
    J: float
    scaled_radius: float
    spectral_radius: float
    residual: float
    @property
    def stabilizing(self) -> bool: ...

@dataclass(frozen=True)
class FisherVectorCheck:
    passed: bool
    max_relative_error: float
    relative_errors: _Array
    probes: _Array
    exact: _Array
    given: _Array
    rtol: float
    fisher: _Array

class Lqr:
    def __init__(self, A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike, gamma: float,
                 W: Optional[ArrayLike] = None, mu0: Optional[ArrayLike] = None,
                 S0: Optional[ArrayLike] = None) -> None: ...
    @classmethod
    def cartpole(cls, dt: Optional[float] = None, noise_sd: float = 0.0) -> Lqr: ...
    @property
    def n(self) -> int: ...
    @property
    def m(self) -> int: ...
    @property
    def gamma(self) -> float: ...
    def matrices(self) -> dict[str, _Array]: ...
    def scaled_radius(self, K: ArrayLike) -> float: ...
    def expected_return(self, K: ArrayLike, sigma: ArrayLike) -> float: ...
    def evaluate(self, K: ArrayLike, sigma: ArrayLike) -> LqrEvaluation: ...
    def optimal(self) -> LqrOptimum: ...
    def fisher(self, K: ArrayLike, sigma: ArrayLike) -> _Array: ...
    def check_fisher_vector_product(self, fvp: Callable[[_Array], ArrayLike], K: ArrayLike, sigma: ArrayLike,
                                    probes: int = 8, seed: int = 0, rtol: float = 1e-6) -> FisherVectorCheck: ...

@dataclass(frozen=True)
class MdpEvaluation:
    policy: _Array
    v: _Array
    q: _Array
    advantage: _Array
    state_distribution: _Array
    J: float
    J_norm: float

@dataclass(frozen=True)
class MdpOptimum:
    actions: list[int]
    policy: _Array
    v: _Array
    q: _Array
    J: float
    J_norm: float
    iterations: int

@dataclass(frozen=True)
class GibbsNaturalGradient:
    gradient: _Array
    fisher: _Array
    w: _Array
    rank: int
    condition: float
    evaluation: MdpEvaluation

class Mdp:
    def __init__(self, transitions: ArrayLike, rewards: ArrayLike, start: ArrayLike, gamma: float,
                 terminal: Optional[ArrayLike] = None) -> None: ...
    @classmethod
    def two_state(cls, gamma: float = 0.9) -> Mdp: ...
    @classmethod
    def chain(cls, n_states: int = 5, gamma: float = 0.9) -> Mdp: ...
    @classmethod
    def riverswim(cls, gamma: float = 0.95) -> Mdp: ...
    @classmethod
    def garnet(cls, n_states: int = 10, n_actions: int = 3, branching: int = 2, gamma: float = 0.9,
               seed: int = 0) -> Mdp: ...
    @property
    def n_states(self) -> int: ...
    @property
    def n_actions(self) -> int: ...
    @property
    def gamma(self) -> float: ...
    def arrays(self) -> dict[str, Any]: ...
    def uniform_policy(self) -> _Array: ...
    def evaluate(self, policy: ArrayLike) -> MdpEvaluation: ...
    def optimal(self) -> MdpOptimum: ...
    def gibbs_natural_gradient(self, theta: ArrayLike, solve: str = "min_norm") -> GibbsNaturalGradient: ...

def gibbs_policy(theta: ArrayLike) -> _Array: ...

__all__ = [
    "Lqr", "LqrEvaluation", "LqrOptimum", "FisherVectorCheck",
    "Mdp", "MdpEvaluation", "MdpOptimum", "GibbsNaturalGradient", "gibbs_policy", "SingularError",
]
