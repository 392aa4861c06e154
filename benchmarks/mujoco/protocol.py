"""The one scoring protocol for every learner (docs/mujoco.md, "Protocol").

Every `eval_every` environment steps (and at step 0), the deterministic policy in force plays
`eval_episodes` episodes on a separate evaluation env, episode j reset with seed
`eval_seed_base + 1000 * seed + j`; the score is the mean of their undiscounted returns. The
training curve is never the score.
"""

from __future__ import annotations

import time

from plan import PROTOCOL


def eval_seeds(seed: int, protocol: dict = PROTOCOL) -> list[int]:
    base = protocol["eval_seed_base"] + 1000 * seed
    return [base + j for j in range(protocol["eval_episodes"])]


def checkpoints(budget: int, protocol: dict = PROTOCOL) -> list[int]:
    """0, eval_every, 2·eval_every, … up to and including the budget."""
    e = protocol["eval_every"]
    return list(range(0, budget + 1, e))


class Schedule:
    """Says when the step counter has reached the next checkpoint: `due(step)` lists the
    checkpoints reached since the last call (normally one or none)."""

    def __init__(self, budget: int, protocol: dict = PROTOCOL):
        self.pending = checkpoints(budget, protocol)

    def due(self, step: int) -> list[int]:
        out = []
        while self.pending and step >= self.pending[0]:
            out.append(self.pending.pop(0))
        return out


def run_episodes(act, env, seeds: list[int]) -> list[float]:
    """Undiscounted returns of `act` (obs → action, deterministic) on `env`, one episode per
    seed. Actions are clipped to the action space before the env sees them."""
    import numpy as np

    lo, hi = env.action_space.low, env.action_space.high
    returns = []
    for s in seeds:
        obs, _ = env.reset(seed=s)
        total, done = 0.0, False
        while not done:
            a = np.clip(np.asarray(act(obs), dtype=np.float64).reshape(lo.shape), lo, hi)
            obs, r, term, trunc, _ = env.step(a)
            total += float(r)
            done = term or trunc
        returns.append(total)
    return returns


class Recorder:
    """Collects the curve rows of one run: at each checkpoint, the evaluation and the wall
    time so far split into env / learner / eval."""

    def __init__(self, task: str, seed: int, budget: int, protocol: dict = PROTOCOL):
        import gymnasium as gym

        self.env = gym.make(task)
        self.seeds = eval_seeds(seed, protocol)
        self.schedule = Schedule(budget, protocol)
        self.rows: list[dict] = []
        self.eval_s = 0.0
        self.t0 = time.perf_counter()

    def maybe_eval(self, step: int, act, env_s: float) -> None:
        """Call with the current step count, the deterministic policy in force, and the
        environment time so far."""
        for c in self.schedule.due(step):
            t = time.perf_counter()
            rets = run_episodes(act, self.env, self.seeds)
            self.eval_s += time.perf_counter() - t
            wall = time.perf_counter() - self.t0 - self.eval_s
            self.rows.append(
                {
                    "step": c,
                    "at_step": step,
                    "eval_mean": sum(rets) / len(rets),
                    "eval_returns": rets,
                    "wall_s": wall,
                    "env_s": env_s,
                    "learner_s": max(wall - env_s, 0.0),
                    "eval_s": self.eval_s,
                }
            )

    def totals(self, env_s: float) -> dict:
        wall = time.perf_counter() - self.t0 - self.eval_s
        return {"wall_s": wall, "env_s": env_s, "learner_s": max(wall - env_s, 0.0), "eval_s": self.eval_s}
