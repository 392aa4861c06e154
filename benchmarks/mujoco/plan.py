"""The benchmark's plan: which trials exist, their hyperparameters, and their keys.

Pure Python (no numpy, torch or MuJoCo), so CI tests it without the benchmark's venv.

A trial is one (learner, task, budget, seed). Its key is a SHA-256 of the canonical JSON of
everything that decides its result (the protocol, the learner's hyperparameters, the task, the
budget, the seed), as in the sweep machinery (docs/sweeps.md): the same trial has the same key
in any plan, and a directory under its key is a finished trial.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

#: Bumped when the scoring protocol or the files of a trial change meaning.
PROTOCOL_VERSION = 1

#: The six tasks, cheapest first (the order the runner takes them in).
TASKS = [
    "InvertedPendulum-v5",
    "Reacher-v5",
    "Swimmer-v5",
    "Hopper-v5",
    "HalfCheetah-v5",
    "Walker2d-v5",
]

#: Published sb3-contrib TRPO at 1 M steps (the sb3-contrib documentation's MuJoCo table,
#: v3 tasks), a reference column only: it was not run here.
PUBLISHED_TRPO_1M = {"Swimmer-v5": 359, "Hopper-v5": 3372, "HalfCheetah-v5": 1803, "Walker2d-v5": 4502}

#: The scoring protocol, identical for every learner (docs/mujoco.md, "Protocol").
PROTOCOL = {
    "version": PROTOCOL_VERSION,
    "eval_every": 50_000,  # environment steps between evaluations (and one at step 0)
    "eval_episodes": 10,  # episodes of the deterministic policy per evaluation
    # evaluation episode j of the run with seed s resets a separate env with
    # EVAL_SEED_BASE + 1000 * s + j: disjoint from the training seeds (s, s + 1, ...)
    "eval_seed_base": 1_000_000,
}

# rl-baselines3-zoo, hyperparams/trpo.yml (DLR-RM/rl-baselines3-zoo, commit 13a3fe7): the
# anchor `&pybullet-defaults`, reused by `&mujoco-defaults` (Ant-v4), which Hopper-v4 and
# Walker2d-v4 take unchanged; HalfCheetah-v4 adds target_kl 0.04 and Swimmer-v4 gamma 0.9999.
# `normalize: true` is VecNormalize on observations and rewards, with the algorithm's gamma
# (the zoo's ExperimentManager passes `gamma` to VecNormalize). The file has no entry for
# InvertedPendulum or Reacher: they get the MuJoCo anchor too (see docs/mujoco.md).
# Everything not listed is sb3-contrib TRPO's default (MlpPolicy: 64-64 tanh, log_std 0).
ZOO_MUJOCO_DEFAULTS = {
    "normalize": True,
    "n_envs": 2,
    "policy": "MlpPolicy",
    "batch_size": 128,
    "n_steps": 1024,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "sub_sampling_factor": 1,
    "cg_max_steps": 25,
    "cg_damping": 0.1,
    "n_critic_updates": 20,
    "learning_rate": 1e-3,
}
ZOO_TASK_OVERRIDES = {
    "HalfCheetah-v5": {"target_kl": 0.04},
    "Swimmer-v5": {"gamma": 0.9999},
}


def trpo_hyperparams(task: str) -> dict:
    """rl-baselines3-zoo's TRPO hyperparameters for a task (its -v4 entry for our -v5)."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}: expected one of {', '.join(TASKS)}")
    hp = dict(ZOO_MUJOCO_DEFAULTS)
    hp.update(ZOO_TASK_OVERRIDES.get(task, {}))
    return hp


@dataclass(frozen=True)
class Trial:
    learner: str  # "trpo" or "nac"
    task: str
    budget: int  # environment steps
    seed: int
    hyperparams: dict = field(default_factory=dict, hash=False, compare=False)

    def spec(self) -> dict:
        """Everything that decides the trial's result (what the key hashes)."""
        return {
            "protocol": PROTOCOL,
            "learner": self.learner,
            "task": self.task,
            "budget": self.budget,
            "seed": self.seed,
            "hyperparams": self.hyperparams,
        }

    @property
    def key(self) -> str:
        text = json.dumps(self.spec(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:24]

    @property
    def name(self) -> str:
        """The trial's directory name: readable, and ending in its key."""
        return f"{self.learner}-{self.task}-{self.budget // 1000}k-s{self.seed}-{self.key}"


# The budgets and seeds of issue 22: this project 5 seeds at 300 000 and 1 000 000 (its
# 300 000 figure is read off the 1 M run when its learner does not depend on the budget; see
# `reads_off`), TRPO at 300 000 on the same 5 seeds (the issue asks for at least 3; seeds 0-2
# ran first, 3 and 4 were added so that both learners have the same seeds on every task).
DEFAULT_RUNS = {
    "trpo": {"budgets": [300_000], "seeds": 5},
    "nac": {"budgets": [1_000_000], "seeds": 5},
}


def plan(learner_hyperparams: dict[str, callable] | None = None, runs: dict | None = None) -> list[Trial]:
    """Every trial, in the order the runner takes them: by task (cheapest first), then
    budget, then learner (TRPO first), then seed — so the cheapest cells fill first."""
    runs = DEFAULT_RUNS if runs is None else runs
    hps = learner_hyperparams or {"trpo": trpo_hyperparams}
    out = []
    for task in TASKS:
        for budget in sorted({b for r in runs.values() for b in r["budgets"]}):
            for learner, r in runs.items():
                if budget not in r["budgets"] or learner not in hps:
                    continue
                for seed in range(r["seeds"]):
                    out.append(Trial(learner, task, budget, seed, hps[learner](task)))
    return out


def parse_shard(text: str) -> tuple[int, int]:
    """`I/N` with 0 <= I < N, as `cargo xtask sweep --shard`."""
    try:
        i, n = (int(p) for p in text.split("/"))
    except ValueError:
        raise ValueError(f"--shard {text}: expected I/N, e.g. 0/2") from None
    if n < 1 or not 0 <= i < n:
        raise ValueError(f"--shard {text}: the index must lie in 0..{n} (0 <= I < N)")
    return i, n


def shard_of(trials: list[Trial], index: int, count: int) -> list[Trial]:
    """The trials k with k mod count == index (the sweep's rule)."""
    return [t for k, t in enumerate(trials) if k % count == index]
