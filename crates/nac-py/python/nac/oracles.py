"""The exact oracles as numpy functions: LQR (Eq. 2–7 of the paper) and finite MDPs.

Every number is computed by the Rust crates ``nac-env`` and ``nac-algo``; these classes
convert arguments and wrap the answers in frozen dataclasses with named numpy fields.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from . import _check
from ._native import LqrSystem, MdpSystem, NacError, SingularError


@dataclass(frozen=True)
class LqrEvaluation:
    """The exact evaluation of the Gaussian policy ``u ~ N(Kx, diag σ²)`` on an LQR.

    Parameters are laid out as ``θ = [vec(K) row-major, σ]`` (length ``m·n + m``).
    """

    K: np.ndarray
    sigma: np.ndarray
    scaled_radius: float
    """``√γ ρ(A + BK)`` (below 1: the policy is stable)."""
    J: float
    """The unnormalized expected return ``E[Σ γ^t r_t]``."""
    J_norm: float
    """``(1 − γ) J`` (Eq. 2)."""
    grad_J: np.ndarray
    """``∇_θ J``."""
    grad_J_norm: np.ndarray
    """``∇_θ J_norm`` (Eq. 4)."""
    fisher: np.ndarray
    """The Fisher matrix ``F(θ)`` (Eq. 6) under the normalized discounted state distribution."""
    natural_gradient: Optional[np.ndarray]
    """``F⁻¹ ∇J_norm`` (Eq. 7); ``None`` when ``F`` is singular (see ``natural_gradient_error``)."""
    natural_gradient_error: Optional[str]
    P: np.ndarray
    """The value matrix: ``V(x) = −(xᵀPx + c)``."""
    c: float
    second_moment: np.ndarray
    """``M = Σ γ^t E[x_t x_tᵀ]``."""
    H: np.ndarray
    """The Q-function's matrix: ``Q(x, u) = −([x; u]ᵀ H [x; u] + q0)``."""
    q0: float


@dataclass(frozen=True)
class LqrOptimum:
    """The optimal deterministic gain ``u = K*x`` and its stabilizing certificate."""

    K: np.ndarray
    P: np.ndarray
    """The stabilizing solution ``P*`` of the discounted Riccati equation."""
    J: float
    """``J*``, the return of ``K*`` at σ = 0."""
    scaled_radius: float
    """``√γ ρ(A + BK*)``: below 1 certifies that ``K*`` stabilizes the discounted system."""
    spectral_radius: float
    """``ρ(A + BK*)``."""
    residual: float
    """The Riccati equation's relative backward error at ``P*``, recomputed independently."""

    @property
    def stabilizing(self) -> bool:
        """Whether the certificate holds (``√γ ρ(A + BK*) < 1``)."""
        return self.scaled_radius < 1.0


@dataclass(frozen=True)
class FisherVectorCheck:
    """A user's Fisher-vector product compared with the exact ``F`` (see
    :meth:`Lqr.check_fisher_vector_product`)."""

    passed: bool
    max_relative_error: float
    """``max_i ‖fvp(v_i) − F v_i‖ / ‖F v_i‖`` over the probes."""
    relative_errors: np.ndarray
    probes: np.ndarray
    """The probe vectors ``v_i`` (rows)."""
    exact: np.ndarray
    """``F v_i`` (rows)."""
    given: np.ndarray
    """``fvp(v_i)`` (rows)."""
    rtol: float
    fisher: np.ndarray = field(repr=False)


class Lqr:
    """A linear-quadratic regulator ``x' = Ax + Bu + w``, ``w ~ N(0, W)``, reward
    ``−(xᵀQx + uᵀRu)``, discount ``γ``, start ``x₀ ~ N(mu0, S0)``, with its exact oracle.

    >>> import nac, numpy as np
    >>> lqr = nac.Lqr(A=[[1.0]], B=[[1.0]], Q=[[0.5]], R=[[0.05]], gamma=0.95, S0=[[0.09]])
    >>> round(float(lqr.optimal().K[0, 0]), 6)
    -0.912022
    """

    def __init__(self, A, B, Q, R, gamma, W=None, mu0=None, S0=None):
        m = _check.matrix
        self._sys = LqrSystem(
            m("A", A), m("B", B), m("Q", Q), m("R", R), _check.real("gamma", gamma),
            _check.optional_matrix("W", W), _check.optional_vector("mu0", mu0), _check.optional_matrix("S0", S0),
        )

    @classmethod
    def cartpole(cls, dt: Optional[float] = None, noise_sd: float = 0.0) -> "Lqr":
        """The Peters 2003 cart-pole's LQR (60 Hz unless ``dt`` is given)."""
        self = cls.__new__(cls)
        self._sys = LqrSystem.cartpole(None if dt is None else _check.real("dt", dt), _check.real("noise_sd", noise_sd))
        return self

    @property
    def n(self) -> int:
        """The state dimension."""
        return self._sys.n

    @property
    def m(self) -> int:
        """The input dimension."""
        return self._sys.m

    @property
    def gamma(self) -> float:
        return self._sys.gamma

    def matrices(self) -> dict:
        """``A, B, Q, R, W, S0, mu0`` as arrays (defaults filled in)."""
        return self._sys.matrices()

    def scaled_radius(self, K) -> float:
        """``√γ ρ(A + BK)``; the policy is stable iff it is below 1."""
        return self._sys.scaled_radius(_check.matrix("K", K))

    def expected_return(self, K, sigma) -> float:
        """``J(K, σ)``; σ may be 0 (a deterministic policy)."""
        return self._sys.expected_return(_check.matrix("K", K), _check.vector("sigma", sigma))

    def evaluate(self, K, sigma) -> LqrEvaluation:
        """The exact ``J, ∇J, F, F⁻¹∇J_norm, P, H, …`` of ``u ~ N(Kx, diag σ²)``.

        Raises :class:`nac.UnstablePolicyError` if ``√γ ρ(A + BK) ≥ 1``.
        """
        K = _check.matrix("K", K)
        sigma = _check.vector("sigma", sigma)
        d = self._sys.evaluate(K, sigma)
        return LqrEvaluation(K=K.copy(), sigma=sigma.copy(), **d)

    def optimal(self) -> LqrOptimum:
        """``K*, P*, J*`` from the discounted Riccati equation, with the certificate.

        Raises :class:`nac.NotStabilizableError` when no stabilizing solution exists.
        """
        return LqrOptimum(**self._sys.optimal())

    def fisher(self, K, sigma) -> np.ndarray:
        """The exact Fisher matrix ``F(θ)`` (Eq. 6), ``θ = [vec(K) row-major, σ]``."""
        return self.evaluate(K, sigma).fisher

    def check_fisher_vector_product(
        self,
        fvp: Callable[[np.ndarray], np.ndarray],
        K,
        sigma,
        probes: int = 8,
        seed: int = 0,
        rtol: float = 1e-6,
    ) -> FisherVectorCheck:
        """Checks a Fisher-vector product ``v ↦ F v`` (as TRPO and natural-gradient codes
        compute it) against the exact Fisher matrix of ``u ~ N(Kx, diag σ²)``.

        ``fvp`` receives probe vectors in the layout ``θ = [vec(K) row-major, σ]``: the
        standard basis vectors first (one per parameter, so a wrong block shows by name),
        then ``probes`` random unit vectors from ``numpy.random.default_rng(seed)``. It
        passes when every relative error is below ``rtol`` (choose it from your estimator's
        accuracy: a Monte Carlo FVP over N samples has errors of order ``1/√N``).
        """
        K = _check.matrix("K", K)
        sigma = _check.vector("sigma", sigma)
        probes = _check.count("probes", probes, 0)
        rtol = _check.real("rtol", rtol)
        if not (rtol > 0.0):
            raise NacError(f"rtol: must be > 0, got {rtol}")
        if not callable(fvp):
            raise TypeError(f"fvp: expected a callable v -> F v, got {type(fvp).__name__}")
        F = self.fisher(K, sigma)
        p = F.shape[0]
        rng = np.random.default_rng(_check.seed("seed", seed))
        random = rng.standard_normal((probes, p))
        random /= np.linalg.norm(random, axis=1, keepdims=True)
        vs = np.vstack([np.eye(p), random])
        exact = vs @ F.T
        given = np.empty_like(exact)
        for i, v in enumerate(vs):
            out = np.asarray(fvp(v.copy()), dtype=np.float64).reshape(-1)
            if out.shape != (p,):
                raise NacError(f"fvp: returned {out.shape[0]} entries for a vector of {p} parameters")
            given[i] = out
        scale = np.maximum(np.linalg.norm(exact, axis=1), np.finfo(float).tiny)
        errors = np.linalg.norm(given - exact, axis=1) / scale
        worst = float(np.max(errors)) if errors.size else 0.0
        return FisherVectorCheck(
            passed=bool(np.all(np.isfinite(errors)) and worst <= rtol),
            max_relative_error=worst,
            relative_errors=errors,
            probes=vs,
            exact=exact,
            given=given,
            rtol=rtol,
            fisher=F,
        )


@dataclass(frozen=True)
class MdpEvaluation:
    """The exact evaluation of a policy table ``pi[s, a]`` on a finite MDP."""

    policy: np.ndarray
    v: np.ndarray
    """``V^π(s)``."""
    q: np.ndarray
    """``Q^π(s, a)``."""
    advantage: np.ndarray
    """``A^π(s, a) = Q^π(s, a) − V^π(s)``."""
    state_distribution: np.ndarray
    """The normalized discounted state distribution ``d^π(s)``."""
    J: float
    J_norm: float


@dataclass(frozen=True)
class MdpOptimum:
    """The optimal deterministic policy (policy iteration)."""

    actions: list
    policy: np.ndarray
    v: np.ndarray
    q: np.ndarray
    J: float
    J_norm: float
    iterations: int


@dataclass(frozen=True)
class GibbsNaturalGradient:
    """The exact natural gradient of the tabular Gibbs policy ``π(a|s) ∝ exp θ[s, a]``."""

    gradient: np.ndarray
    """``∇_θ J_norm`` (Eq. 4), shape ``(S, A)``."""
    fisher: np.ndarray
    """The all-action Fisher matrix (Eq. 6), ``S·A × S·A`` (index ``s·A + a``)."""
    w: np.ndarray
    """The natural gradient ``F⁻¹∇J_norm`` (Eq. 7), shape ``(S, A)``."""
    rank: int
    condition: float
    evaluation: MdpEvaluation


class Mdp:
    """A finite MDP: ``transitions[s, a, s']``, ``rewards[s, a]``, ``start[s]``, ``γ``,
    optional terminal states, with its exact oracle."""

    def __init__(self, transitions, rewards, start, gamma, terminal=None):
        t = _check.array("transitions", transitions, 3)
        self._sys = MdpSystem(
            t, _check.matrix("rewards", rewards), _check.vector("start", start), _check.real("gamma", gamma),
            None if terminal is None else [_check.count("terminal", s) for s in terminal],
        )

    @classmethod
    def _wrap(cls, system) -> "Mdp":
        self = cls.__new__(cls)
        self._sys = system
        return self

    @classmethod
    def two_state(cls, gamma: float = 0.9) -> "Mdp":
        """Two states, stay/switch; the optimum switches in state 0 and stays in state 1."""
        return cls._wrap(MdpSystem.two_state(_check.real("gamma", gamma)))

    @classmethod
    def chain(cls, n_states: int = 5, gamma: float = 0.9) -> "Mdp":
        """A deterministic chain, reward 1 in the rightmost state."""
        return cls._wrap(MdpSystem.chain(_check.count("n_states", n_states), _check.real("gamma", gamma)))

    @classmethod
    def riverswim(cls, gamma: float = 0.95) -> "Mdp":
        """This project's 6-state RiverSwim."""
        return cls._wrap(MdpSystem.riverswim(_check.real("gamma", gamma)))

    @classmethod
    def garnet(cls, n_states: int = 10, n_actions: int = 3, branching: int = 2, gamma: float = 0.9, seed: int = 0) -> "Mdp":
        """A random GARNET MDP drawn from ``Pcg64::new(seed, 0)``."""
        return cls._wrap(MdpSystem.garnet(
            _check.count("n_states", n_states), _check.count("n_actions", n_actions),
            _check.count("branching", branching), _check.real("gamma", gamma), _check.seed("seed", seed),
        ))

    @property
    def n_states(self) -> int:
        return self._sys.n_states

    @property
    def n_actions(self) -> int:
        return self._sys.n_actions

    @property
    def gamma(self) -> float:
        return self._sys.gamma

    def arrays(self) -> dict:
        """``transitions, rewards, start, terminal``."""
        return self._sys.arrays()

    def uniform_policy(self) -> np.ndarray:
        return np.full((self.n_states, self.n_actions), 1.0 / self.n_actions)

    def evaluate(self, policy) -> MdpEvaluation:
        """The exact ``V, Q, A, d^π, J`` of the policy table ``policy[s, a]``."""
        return MdpEvaluation(**self._sys.evaluate(_check.matrix("policy", policy)))

    def optimal(self) -> MdpOptimum:
        return MdpOptimum(**self._sys.optimal())

    def gibbs_natural_gradient(self, theta, solve="min_norm") -> GibbsNaturalGradient:
        """The exact ``∇J_norm``, all-action Fisher matrix and natural gradient of the Gibbs
        policy with parameters ``theta[s, a]``. ``solve``: ``"min_norm"`` (the shortest
        ``w``: ``w[s, a] = A(s, a) − mean_b A(s, b)``), ``"most_probable"``, or a reference
        action index."""
        d = self._sys.gibbs_natural_gradient(_check.matrix("theta", theta), solve)
        d["evaluation"] = MdpEvaluation(**d["evaluation"])
        return GibbsNaturalGradient(**d)


def gibbs_policy(theta) -> np.ndarray:
    """The Gibbs policy table ``π(a|s) ∝ exp θ[s, a]`` (a convenience for callers)."""
    theta = _check.matrix("theta", theta)
    z = np.exp(theta - theta.max(axis=1, keepdims=True))
    return z / z.sum(axis=1, keepdims=True)


__all__ = [
    "Lqr", "LqrEvaluation", "LqrOptimum", "FisherVectorCheck",
    "Mdp", "MdpEvaluation", "MdpOptimum", "GibbsNaturalGradient", "gibbs_policy", "SingularError",
]
