"""Episodic NAC (the Rust learner) on Gymnasium's Pendulum-v1, an environment this project
did not write, stepped through a Python callback.

    cargo xtask python examples/python/pendulum.py [--seeds 5] [--updates 150] [--plot curve.png]

The policy is linear-Gaussian on a chosen basis of the observation (cos θ, sin θ, θ̇):
``φ = [cos θ, sin θ, θ̇, θ̇·cos θ, 1]``; the ``θ̇·cos θ`` feature lets a linear policy pump
energy at the bottom (cos θ ≈ −1) and damp at the top (cos θ ≈ 1). Every ``--every``
updates the deterministic policy ``u = Kφ`` is evaluated on 10 fresh episodes (seeds
10⁶ + e, never used for learning); the script prints the median and interquartile range over
seeds of that return, and the improvement over the initial policy (K = 0). With
``--plot``, matplotlib (if installed) draws the curve.
"""

import argparse
import json

import gymnasium as gym
import numpy as np

from typing import Any

import nac
from nac.learn import mean_return
from numpy.typing import NDArray


def features(obs: NDArray[np.float64]) -> NDArray[np.float64]:
    c, s, w = obs
    return np.array([c, s, w, w * c, 1.0])


def one_seed(seed: int, updates: int, every: int, episodes: int) -> list[tuple[int, float]]:
    env = gym.make("Pendulum-v1")
    judge = gym.make("Pendulum-v1")
    curve = [(0, mean_return(judge, np.zeros((1, 5)), features=features, episodes=episodes, seed=10**6))]

    def on_update(info: dict[str, Any]) -> bool:
        if info["update"] % every == 0:
            r = mean_return(judge, info["gain"], features=features, episodes=episodes, seed=10**6)
            curve.append((info["update"], r))
        return True

    nac.train(env, "episodic_nac", seed=seed, max_updates=updates, features=features, epsilon=0.05,
              rollouts_per_update=20, callback=on_update)
    return curve


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--updates", type=int, default=150)
    ap.add_argument("--every", type=int, default=15)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--json", help="write the curves here")
    ap.add_argument("--plot", help="write a PNG of the learning curve here (needs matplotlib)")
    args = ap.parse_args()
    curves = [one_seed(s, args.updates, args.every, args.episodes) for s in range(1, args.seeds + 1)]
    updates = [u for u, _ in curves[0]]
    returns = np.array([[r for _, r in c] for c in curves])  # seeds × checkpoints
    q1, med, q3 = np.percentile(returns, [25, 50, 75], axis=0)
    print(f"episodic NAC on Pendulum-v1, {args.seeds} seeds, 20 rollouts of 200 steps per update")
    print("update   median return   IQR")
    for u, a, b, c in zip(updates, med, q1, q3):
        print(f"{u:6d}   {a:13.1f}   [{b:.1f}, {c:.1f}]")
    gain = returns[:, -1] - returns[:, 0]
    print(f"improvement over the initial policy: median {np.median(gain):.1f} "
          f"(min {gain.min():.1f}, max {gain.max():.1f}); initial {np.median(returns[:, 0]):.1f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"updates": updates, "returns": returns.tolist()}, f)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.fill_between(updates, q1, q3, alpha=0.3, label="interquartile range")
        ax.plot(updates, med, marker="o", label="median over seeds")
        ax.set_xlabel("update (20 rollouts of 200 steps each)")
        ax.set_ylabel("return of u = Kφ (10 episodes)")
        ax.set_title("episodic NAC on Pendulum-v1")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
