"""The paper's learners — episodic NAC and NAC with an LSTD-Q(λ) critic — on the batch
natural gradient's policies, so that comparing the three is one flag::

    nac.train("Pendulum-v1", total_steps=200_000, seed=0)                        # batch natural gradient
    nac.train("Pendulum-v1", "episodic_nac", policy="linear", total_steps=200_000, seed=0)
    nac.train("Pendulum-v1", "nac", policy="rff", total_steps=200_000, seed=0)

The policy is the batch learner's :class:`nac.Policy` (``"linear"``: ``a ~ N(W [ô, 1], diag σ²)``;
``"rff"``: random Fourier features of ``ô``; state-independent ``log σ``), ``ô`` the observation
normalized by statistics that stay **frozen** for the whole run: the initial policy (``W = 0``)
is first rolled out for ``normalizer_steps`` steps (default 1000, counted in ``total_steps``,
not learned from), and their observations set the mean, the variance and, for ``"rff"``, the
kernel bandwidth; ``normalizer_steps=0`` leaves the normalization at the identity. These
learners are online — every action depends on the state just reached — so the environment is
stepped one transition at a time through the same per-step callback as the hand-made-feature
path (one Python↔Rust crossing per environment step), not as a vector environment.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Optional, Union

import gymnasium as gym
import numpy as np

from . import _check
from ._native import ConfigError, Policy
from ._native import train_batch_policy as _train


class _RawAdapter:
    """What the Rust side calls: ``reset(seed)`` and ``step(u)`` on raw observations, with
    the environment's wall time and the returns of the episodes that ended."""

    def __init__(self, env: gym.Env, warmup_steps: int, clip_actions: bool):
        space = env.action_space
        self.env = env
        self.n = env.observation_space.shape[0]
        self.dtype, self.shape = space.dtype, space.shape
        self.low = space.low if clip_actions else None
        self.high = space.high if clip_actions else None
        self.warmup_steps = warmup_steps
        self.total_steps = 0
        self.env_seconds = 0.0
        self.episode_return = 0.0
        self.episode_steps = 0
        self.finished: list[float] = []

    def _obs(self, obs) -> np.ndarray:
        return np.ascontiguousarray(obs, dtype=np.float64).reshape(self.n)

    def _end(self):
        # an episode cut by the learner (its rollout horizon) ends at the next reset; those of
        # the initial normalizer batch are not the learner's
        if self.episode_steps > 0 and self.total_steps > self.warmup_steps:
            self.finished.append(self.episode_return)
        self.episode_return, self.episode_steps = 0.0, 0

    def reset(self, seed: int) -> np.ndarray:
        self._end()
        t = time.perf_counter()
        obs, _ = self.env.reset(seed=int(seed))
        self.env_seconds += time.perf_counter() - t
        return self._obs(obs)

    def step(self, u: np.ndarray):
        a = u.reshape(self.shape)
        if self.low is not None:
            a = np.clip(a, self.low, self.high)
        t = time.perf_counter()
        obs, reward, terminated, truncated, _ = self.env.step(a.astype(self.dtype))
        self.env_seconds += time.perf_counter() - t
        self.total_steps += 1
        self.episode_return += float(reward)
        self.episode_steps += 1
        if terminated or truncated:
            self._end()
        return self._obs(obs), float(reward), bool(terminated), bool(truncated)

    def take_finished(self) -> list[float]:
        out, self.finished = self.finished, []
        return out


@dataclass
class PaperTrainResult:
    """What :func:`nac.train` returns for ``learner="episodic_nac"`` or ``"nac"`` with
    ``policy=``."""

    learner: str
    policy: Policy
    """The final policy (``act``, ``save`` as the batch learner's)."""
    history: list
    """One dict per update: ``iteration, step`` (environment transitions so far, the
    normalizer's included), ``episodes, mean_return`` (of the episodes that ended since the
    previous update; NaN if none), ``estimated_j`` (the learner's own estimate), ``step_norm,
    entropy, env_seconds, learner_seconds, wall_seconds`` (this update's)."""
    total_steps: int
    total_updates: int
    normalizer_steps: int
    """The initial steps of the frozen normalization (counted in ``total_steps``)."""
    termination: str
    """``"step_budget"``, ``"update_budget"``, ``"stopped"`` (the callback returned
    ``False``), …"""
    detail: Optional[str]

    @property
    def env_seconds(self) -> float:
        return float(sum(r["env_seconds"] for r in self.history))

    @property
    def learner_seconds(self) -> float:
        return float(sum(r["learner_seconds"] for r in self.history))


def _initial_log_std(space: gym.spaces.Box, init_std: float) -> np.ndarray:
    """``log(init_std · half-range)`` per action (half-range 1 for unbounded actions), as for
    the batch learner."""
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    half = (high - low) / 2.0
    scale = np.where(np.isfinite(half) & (half > 0), half, 1.0)
    return np.log(_check.real("init_std", init_std) * scale)


def train_paper(
    env: Union[str, gym.Env],
    learner: str,
    *,
    policy: str,
    total_steps: Optional[int] = None,
    max_updates: Optional[int] = None,
    seed: int = 0,
    features: int = 300,
    normalizer_steps: int = 1000,
    init_std: float = 1.0,
    gamma: float = 0.99,
    horizon: Optional[int] = None,
    step: str = "kl",
    epsilon: Optional[float] = None,
    alpha: Optional[float] = None,
    rollouts_per_update: Optional[int] = None,
    baseline: bool = True,
    lam: float = 0.0,
    clip_actions: bool = True,
    callback: Optional[Callable[[dict], Optional[bool]]] = None,
) -> PaperTrainResult:
    """Trains ``learner`` (``"episodic_nac"`` or ``"nac"``) on the batch policy ``policy``
    (``"linear"`` or ``"rff"`` with ``features`` random features) for ``total_steps``
    environment steps (the ``normalizer_steps`` of the frozen normalization included) and/or
    ``max_updates`` updates (module docs).

    The normalization is frozen: the statistics (and the ``"rff"`` bandwidth) come from
    ``normalizer_steps`` steps of the initial policy ``W = 0`` before learning and never
    change; ``normalizer_steps=0`` keeps the identity. Episodic NAC finishes its last batch of
    rollouts, so its run may exceed ``total_steps`` by less than one batch; NAC stops at it.

    ``env``: an env id or a ``gymnasium.Env`` with 1-D ``Box`` spaces. The initial ``σ`` is
    ``init_std`` times the action space's half-range. The step is KL-bounded (``epsilon``,
    default 0.01) unless ``step="fixed"`` with ``alpha``. Episodic NAC: rollouts of
    ``horizon`` steps (default the env's ``max_episode_steps``, else geometric with ``γ``),
    ``rollouts_per_update`` (default ``10(dim θ + 2)``), the baseline unless
    ``baseline=False``. NAC: the trace ``lam``; its critic's value basis is quadratic in the
    normalized observation. Actions are clipped to the bounds when sent to the environment
    (the score uses the unclipped draw) unless ``clip_actions=False``. ``callback(info)``
    after every update sees ``update, steps, estimated_j, step_norm, entropy, log_std,
    policy`` and this update's history row; returning ``False`` stops the run.
    """
    if not isinstance(learner, str) or learner not in ("episodic_nac", "nac"):
        raise ConfigError(f"learner: {learner!r} does not run on policy=; use 'episodic_nac' or 'nac' "
                          "(or learner=None for the batch natural gradient)")
    if isinstance(features, bool) or not isinstance(features, (int, np.integer)):
        raise ConfigError(f"features: with policy= it is the number of random Fourier features, got {features!r}")
    features = _check.count("features", features, 1)
    normalizer_steps = _check.count("normalizer_steps", normalizer_steps, 0)
    if total_steps is None and max_updates is None:
        raise ConfigError("total_steps: give the step budget (or max_updates)")
    if total_steps is not None:
        total_steps = _check.count("total_steps", total_steps, 1)
    if max_updates is not None:
        max_updates = _check.count("max_updates", max_updates, 1)
    if rollouts_per_update is not None:
        rollouts_per_update = _check.count("rollouts_per_update", rollouts_per_update, 1)
    if callback is not None and not callable(callback):
        raise TypeError(f"callback: expected a callable, got {type(callback).__name__}")
    owned = isinstance(env, str)
    if owned:
        env = gym.make(env)
    elif not isinstance(env, gym.Env):
        raise TypeError(f"env: expected an env id or a gymnasium.Env, got {type(env).__name__}")
    try:
        from .batch import _space_check
        _space_check(env.observation_space, env.action_space)
        if horizon is None and env.spec is not None and env.spec.max_episode_steps is not None:
            horizon = env.spec.max_episode_steps
        if horizon is not None:
            horizon = _check.count("horizon", horizon, 1)
        adapter = _RawAdapter(env, normalizer_steps, clip_actions)
        history: list[dict[str, Any]] = []
        clock = {"wall": time.perf_counter(), "env": 0.0}

        def on_update(info: dict) -> bool:
            now = time.perf_counter()
            wall, env_s = now - clock["wall"], adapter.env_seconds - clock["env"]
            clock["wall"], clock["env"] = now, adapter.env_seconds
            ended = adapter.take_finished()
            row = {
                "iteration": int(info["update"]), "step": int(info["steps"]), "episodes": len(ended),
                "mean_return": float(np.mean(ended)) if ended else math.nan,
                "estimated_j": math.nan if info["estimated_j"] is None else float(info["estimated_j"]),
                "step_norm": math.nan if info["step_norm"] is None else float(info["step_norm"]),
                "entropy": float(info["entropy"]), "env_seconds": env_s, "learner_seconds": max(0.0, wall - env_s),
                "wall_seconds": wall,
            }
            history.append(row)
            if callback is None:
                return True
            return callback(dict(info, row=row)) is not False

        n, m = env.observation_space.shape[0], env.action_space.shape[0]
        d = _train(
            adapter, n, m, _check.real("gamma", gamma), learner, _check.seed("seed", seed),
            policy=policy if isinstance(policy, str) else repr(policy), features=features,
            log_std=_initial_log_std(env.action_space, init_std), normalizer_steps=normalizer_steps,
            max_updates=max_updates, max_steps=total_steps, step=step,
            alpha=None if alpha is None else _check.real("alpha", alpha),
            epsilon=None if epsilon is None else _check.real("epsilon", epsilon),
            horizon=horizon, rollouts_per_update=rollouts_per_update, baseline=bool(baseline),
            lam=_check.real("lam", lam), callback=on_update,
        )
    finally:
        if owned:
            env.close()
    return PaperTrainResult(
        learner=learner, policy=d["policy"], history=history, total_steps=int(d["total_steps"]),
        total_updates=int(d["total_updates"]), normalizer_steps=int(d["normalizer_steps"]),
        termination=d["termination"], detail=d["detail"],
    )
