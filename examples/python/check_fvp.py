"""Checking a Fisher-vector product against the exact Fisher matrix, the use a TRPO or
natural-policy-gradient implementer has for nac's oracle.

    cargo xtask python examples/python/check_fvp.py

``sampled_fvp`` is the usual estimator: scores ψ of actions sampled along rollouts of
``nac/LQR-v0``, each state weighted by ``(1 − γ)γ^t`` (the normalized discounted state
distribution of Eq. 6), ``v ↦ mean(ψ (ψᵀv))``. The oracle's checker compares it with the
exact ``F v``; a copy with a classic bug (the σ score without its factor 2 share:
``ε²/σ`` instead of ``(ε² − 1)/σ``) is caught, by name of the parameter that is off.
"""

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import nac
from nac.envs import LqrEnv

Array = NDArray[np.float64]

SYSTEM: dict[str, Any] = dict(A=[[1.0, 0.1], [0.0, 0.9]], B=[[0.0], [0.5]], Q=np.eye(2), R=[[0.1]],
                              gamma=0.95, S0=np.eye(2) * 0.01)


def scores(env: gym.Env[Array, Array], K: Array, sigma: Array, episodes: int, horizon: int,
           rng: np.random.Generator, buggy: bool = False) -> tuple[Array, Array]:
    lqr_env = env.unwrapped
    assert isinstance(lqr_env, LqrEnv)
    g = lqr_env.gamma
    psi: list[Array] = []
    weight: list[float] = []
    for e in range(episodes):
        x, _ = env.reset(seed=e)
        for t in range(horizon):
            eps = rng.standard_normal(1)
            u = K @ x + sigma * eps
            s_score = eps**2 / sigma if buggy else (eps**2 - 1) / sigma
            psi.append(np.concatenate([np.outer(eps / sigma, x).reshape(-1), s_score]))
            weight.append((1 - g) * g**t)
            x, *_ = env.step(u)
    return np.array(psi), np.array(weight)


def main() -> None:
    env: gym.Env[Array, Array] = gym.make("nac/LQR-v0", **SYSTEM)
    K, sigma = np.array([[-0.6, -1.1]]), np.array([0.3])
    rng = np.random.default_rng(0)
    lqr_env = env.unwrapped
    assert isinstance(lqr_env, LqrEnv)
    lqr = lqr_env.oracle
    for buggy in (False, True):
        psi, w = scores(env, K, sigma, episodes=2000, horizon=150, rng=rng, buggy=buggy)

        def fvp(v: Array, psi: Array = psi, w: Array = w) -> Array:
            return np.asarray(psi.T @ (w * (psi @ v)) / w.sum(), dtype=np.float64)

        # 2000 rollouts: relative Monte Carlo errors of a few percent; 10% separates noise from bugs
        check = lqr.check_fisher_vector_product(fvp, K, sigma, rtol=0.10)
        worst = int(np.argmax(check.relative_errors[: len(check.relative_errors) - 8]))
        print(f"{'buggy' if buggy else 'correct'} FVP: passed={check.passed}, "
              f"max relative error {check.max_relative_error:.3f}, worst basis probe θ[{worst}] "
              f"({'σ' if worst == K.size else 'K'})")


if __name__ == "__main__":
    main()
