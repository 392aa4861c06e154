"""Benchmark (not a test): steps per second of nac's native vector environment against
Gymnasium's SyncVectorEnv of CartPole-v1, on the same machine in the same run.

    cargo xtask python crates/nac-py/benches/vector_env.py [--seconds S] [--json OUT]

A "step" is one environment transition: a vector step of N copies counts N. Actions are
drawn before the clock starts (normal for the cart-pole's acceleration, uniform 0/1 for
CartPole-v1), so the figure is the environments' cost plus the call overhead.
"""

import argparse
import json
import platform
import time

import gymnasium as gym
import numpy as np

import nac  # noqa: F401  (registers nac/…)
from nac.vector import NacVectorEnv


def cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def rate(envs, actions, seconds: float) -> float:
    envs.reset(seed=0)
    n = actions.shape[1]
    steps, i = 0, 0
    start = time.perf_counter()
    while True:
        envs.step(actions[i % actions.shape[0]])
        steps += n
        i += 1
        if i % 16 == 0 and time.perf_counter() - start > seconds:
            break
    return steps / (time.perf_counter() - start)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    ap.add_argument("--repeats", type=int, default=3, help="measurements per figure (the median is kept)")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    rows = []
    for n in [1, 64, 1024]:
        ours_env = NacVectorEnv("nac/CartPolePeters2003-v0", n)
        peer_env = gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1") for _ in range(n)])
        ours_actions = rng.normal(0.0, 1.0, size=(64, n, 1))
        peer_actions = rng.integers(0, 2, size=(64, n))
        ours = float(np.median([rate(ours_env, ours_actions, args.seconds) for _ in range(args.repeats)]))
        peer = float(np.median([rate(peer_env, peer_actions, args.seconds) for _ in range(args.repeats)]))
        rows.append({"num_envs": n, "nac_steps_per_s": ours, "gymnasium_sync_cartpole_v1_steps_per_s": peer, "ratio": ours / peer})
        print(f"N = {n:5d}: nac {ours:14,.0f} steps/s   SyncVectorEnv(CartPole-v1) {peer:12,.0f} steps/s   ratio {ours / peer:7.1f}x", flush=True)
    info = {"cpu": cpu_name(), "python": platform.python_version(), "gymnasium": gym.__version__, "rows": rows}
    print(f"CPU: {info['cpu']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(info, f, indent=2)


if __name__ == "__main__":
    main()
