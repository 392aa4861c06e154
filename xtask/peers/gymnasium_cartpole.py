"""Steps per second of Gymnasium's CartPole-v1 (random actions, reset on episode end): the peer
figure of docs/performance.md. Run with a Python that has `gymnasium` installed."""
import platform
import statistics
import time

import gymnasium as gym
import numpy as np

N = 200_000
REPEATS = 7
rng = np.random.default_rng(0)


def rate(env):
    """Steps per second of process CPU time over N steps."""
    env.reset(seed=0)
    actions = rng.integers(0, 2, N)
    t = time.process_time()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(int(a))
        if terminated or truncated:
            env.reset()
    return N / (time.process_time() - t)


def median_rate(env):
    rate(env)  # warm-up
    rates = [rate(env) for _ in range(REPEATS)]
    return statistics.median(rates), min(rates), max(rates)


print(f"gymnasium {gym.__version__}, numpy {np.__version__}, python {platform.python_version()}")
med, lo, hi = median_rate(gym.make("CartPole-v1"))
print(f"CartPole-v1 via gym.make: median {med:.0f} steps/s [min {lo:.0f}, max {hi:.0f}]")
med, lo, hi = median_rate(gym.make("CartPole-v1").unwrapped)
print(f"CartPole-v1 unwrapped:    median {med:.0f} steps/s [min {lo:.0f}, max {hi:.0f}]")
