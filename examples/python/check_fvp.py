"""Checking a Fisher-vector product against the exact Fisher matrix, the use a TRPO or
natural-policy-gradient implementer has for nac's oracle.

    cargo xtask python examples/python/check_fvp.py

``sampled_fvp`` is the usual estimator: scores ψ of actions sampled along rollouts of
``nac/LQR-v0``, each state weighted by ``(1 − γ)γ^t`` (the normalized discounted state
distribution of Eq. 6), ``v ↦ mean(ψ (ψᵀv))``. The oracle's checker compares it with the
exact ``F v``; a copy with a classic bug (the σ score without its factor 2 share:
``ε²/σ`` instead of ``(ε² − 1)/σ``) is caught, by name of the parameter that is off.
"""

import gymnasium as gym
import numpy as np

import nac

SYSTEM = dict(A=[[1.0, 0.1], [0.0, 0.9]], B=[[0.0], [0.5]], Q=np.eye(2), R=[[0.1]], gamma=0.95,
              S0=np.eye(2) * 0.01)


def scores(env, K, sigma, episodes, horizon, rng, buggy=False):
    g = env.unwrapped.gamma
    psi, weight = [], []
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
    env = gym.make("nac/LQR-v0", **SYSTEM)
    K, sigma = np.array([[-0.6, -1.1]]), np.array([0.3])
    rng = np.random.default_rng(0)
    lqr = env.unwrapped.oracle
    for buggy in (False, True):
        psi, w = scores(env, K, sigma, episodes=2000, horizon=150, rng=rng, buggy=buggy)
        fvp = lambda v: psi.T @ (w * (psi @ v)) / w.sum()
        # 2000 rollouts: relative Monte Carlo errors of a few percent; 10% separates noise from bugs
        check = lqr.check_fisher_vector_product(fvp, K, sigma, rtol=0.10)
        worst = int(np.argmax(check.relative_errors[: len(check.relative_errors) - 8]))
        print(f"{'buggy' if buggy else 'correct'} FVP: passed={check.passed}, "
              f"max relative error {check.max_relative_error:.3f}, worst basis probe θ[{worst}] "
              f"({'σ' if worst == K.size else 'K'})")


if __name__ == "__main__":
    main()
