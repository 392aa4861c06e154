"""Steps per second of Gymnasium's CartPole-v1 (random actions, reset on episode end): the peer
figure of docs/performance.md. Run with a Python that has `gymnasium` installed."""
import time, statistics, gymnasium as gym, numpy as np, platform, sys
env = gym.make("CartPole-v1")
rng = np.random.default_rng(0)
N = 200_000
def run():
    env.reset(seed=0)
    acts = rng.integers(0, 2, N)
    t = time.process_time()
    for a in acts:
        _, _, term, trunc, _ = env.step(int(a))
        if term or trunc:
            env.reset()
    return N / (time.process_time() - t)
run()
rates = [run() for _ in range(7)]
print(f"gymnasium {gym.__version__} numpy {np.__version__} python {platform.python_version()}: "
      f"median {statistics.median(rates):.0f} steps/s [min {min(rates):.0f}, max {max(rates):.0f}]")
env_raw = gym.make("CartPole-v1").unwrapped
def run_raw():
    env_raw.reset(seed=0)
    acts = rng.integers(0, 2, N)
    t = time.process_time()
    for a in acts:
        _, _, term, trunc, _ = env_raw.step(int(a))
        if term or trunc:
            env_raw.reset()
    return N / (time.process_time() - t)
run_raw()
rates = [run_raw() for _ in range(7)]
print(f"unwrapped (no wrappers): median {statistics.median(rates):.0f} steps/s")
