"""The library's learners on any Gymnasium environment with ``Box`` observation and action
spaces, the environment stepped through a Python callback.

The policy is linear-Gaussian on features of the observation, ``u ~ N(K φ(obs), diag σ²)``:
``features="affine"`` (``φ = [obs, 1]``, the default), ``"linear"`` (``φ = obs``) or any
callable ``obs -> 1-D array`` (your basis). The learner is the Rust one (NAC, episodic NAC,
REINFORCE, GPOMDP), driven by the library's executor; only ``env.reset``/``env.step`` run in
Python. Every random number comes from ``seed``: each ``env.reset`` gets a seed drawn from
the learner's generator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Union

import gymnasium as gym
import numpy as np

from . import _check
from ._native import ConfigError, NacError
from ._native import train as _train

Features = Union[str, Callable[[np.ndarray], np.ndarray]]


def feature_map(observation_space: gym.Space, features: Features) -> tuple[Callable[[np.ndarray], np.ndarray], int]:
    """``(φ, dim φ)`` for a ``Box`` observation space and a ``features`` choice."""
    if not isinstance(observation_space, gym.spaces.Box) or len(observation_space.shape) != 1:
        raise ConfigError(f"env: the observation space must be a 1-D Box, got {observation_space}")
    n = observation_space.shape[0]
    if features == "linear":
        return (lambda obs: np.asarray(obs, dtype=np.float64).reshape(n)), n
    if features == "affine":
        def affine(obs):
            out = np.empty(n + 1)
            out[:n] = np.asarray(obs, dtype=np.float64).reshape(n)
            out[n] = 1.0
            return out
        return affine, n + 1
    if callable(features):
        probe = np.asarray(features(observation_space.sample()), dtype=np.float64)
        if probe.ndim != 1 or probe.size == 0:
            raise ConfigError(f"features: the callable must return a non-empty 1-D array, got shape {probe.shape}")
        dim = probe.size
        return (lambda obs: np.ascontiguousarray(features(obs), dtype=np.float64)), dim
    raise ConfigError(f"features: {features!r} is not 'affine', 'linear' or a callable")


class _Adapter:
    """What the Rust side calls: ``reset(seed)`` and ``step(u)`` on feature vectors."""

    def __init__(self, env: gym.Env, phi, clip_actions: bool):
        self.env = env
        self.phi = phi
        space = env.action_space
        self.dtype = space.dtype
        self.shape = space.shape
        self.low = space.low if clip_actions else None
        self.high = space.high if clip_actions else None

    def reset(self, seed: int):
        obs, _ = self.env.reset(seed=int(seed))
        return self.phi(obs)

    def step(self, u: np.ndarray):
        a = u.reshape(self.shape)
        if self.low is not None:
            a = np.clip(a, self.low, self.high)
        obs, reward, terminated, truncated, _ = self.env.step(a.astype(self.dtype))
        return self.phi(obs), float(reward), bool(terminated), bool(truncated)


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` returns: one row per update, and the final policy."""

    learner: str
    termination: str
    """Why the run ended (``"update_budget"``, ``"step_budget"``, ``"stopped"``, …)."""
    detail: Optional[str]
    updates: np.ndarray
    steps: np.ndarray
    """Environment steps after each update."""
    estimated_j: np.ndarray
    """The learner's own estimate of the return at each update (NaN where it makes none)."""
    step_norm: np.ndarray
    gains: np.ndarray
    """``K`` after each update, shape ``(updates, m, dim φ)``."""
    sigmas: np.ndarray
    gain: np.ndarray
    sigma: np.ndarray
    total_steps: int
    total_updates: int
    final_policy_stable: Optional[bool] = None
    """Whether the final policy is stable by an exact oracle; always ``None`` here (a
    Gymnasium environment behind an adapter has none). :func:`nac.run` trials carry it for
    the environments that do."""

    def act(self, features: np.ndarray) -> np.ndarray:
        """The final policy's mean action ``K φ`` for a feature vector."""
        return self.gain @ np.asarray(features, dtype=np.float64)


def train(
    env,
    learner: Optional[str] = None,
    *,
    total_steps: Optional[int] = None,
    seed: int = 0,
    policy: Optional[str] = None,
    num_envs: Optional[int] = None,
    vectorization: Optional[str] = None,
    concurrent_baseline: Optional[bool] = None,
    progress: Optional[bool] = None,
    callback: Optional[Callable] = None,
    checkpoint=None,
    checkpoint_every: Optional[int] = None,
    resume=None,
    **kwargs,
):
    """Trains a policy on ``env`` and returns the result.

    * ``learner=None`` or ``"natural_gradient"`` (the default): the batch natural gradient on
      ``env`` — an env id, a ``gymnasium.Env`` or a ``gymnasium.vector.VectorEnv`` with
      ``Box`` spaces — for ``total_steps`` steps; returns a
      :class:`nac.batch.BatchTrainResult` (``res.policy``, ``res.history``). Keywords:
      ``policy`` (``"linear"``, ``"rff"`` or ``"mlp"``), ``hidden`` (the MLP's two layer
      sizes, ``(64, 64)`` unless given), ``num_envs``, ``vectorization``,
      ``concurrent_baseline`` (fit the value baseline on a second thread while the next batch
      is collected: the same bits, less time waited; on unless the process has one core),
      ``progress``,
      ``callback``, ``checkpoint``, ``checkpoint_every``, ``resume`` and the
      hyperparameters of :data:`nac.batch.DEFAULTS` (docs/python.md).
    * ``"episodic_nac"`` or ``"nac"`` with ``policy="linear"`` or ``"rff"``: the paper's
      learner on the batch learner's policies (normalization frozen from an initial batch of
      the initial policy), on an env id or a ``gymnasium.Env``, stepped one transition at a
      time through the per-step callback (:func:`nac.paper_learners.train_paper`); returns a
      :class:`nac.paper_learners.PaperTrainResult` (``res.policy`` a :class:`nac.Policy`,
      ``res.history``).
    * ``"episodic_nac"``, ``"nac"``, ``"reinforce"``, ``"gpomdp"`` without ``policy``: the
      paper's learners on a linear-Gaussian policy over hand-made ``features`` of a
      ``gymnasium.Env`` through a per-step callback (:func:`train_callback`); returns a
      :class:`TrainResult`.
    """
    if learner is None or learner == "natural_gradient":
        from .batch import train_batch
        return train_batch(
            env, total_steps=total_steps, seed=seed, policy=policy, num_envs=num_envs,
            vectorization=vectorization, concurrent_baseline=concurrent_baseline, progress=progress,
            callback=callback, checkpoint=checkpoint,
            checkpoint_every=checkpoint_every, resume=resume, **kwargs,
        )
    for name, value in [("num_envs", num_envs), ("vectorization", vectorization),
                        ("concurrent_baseline", concurrent_baseline),
                        ("progress", progress), ("checkpoint", checkpoint),
                        ("checkpoint_every", checkpoint_every), ("resume", resume)]:
        if value is not None:
            raise ConfigError(f"{name}: only the batch natural gradient (learner=None) takes it")
    if policy is not None:
        if learner not in ("episodic_nac", "nac"):
            raise ConfigError(f"policy: only the batch natural gradient (learner=None) and learner='episodic_nac' "
                              f"or 'nac' take it, not learner={learner!r}")
        from .paper_learners import train_paper
        return train_paper(env, learner, policy=policy, total_steps=total_steps, seed=seed, callback=callback,
                           **kwargs)
    if total_steps is not None:
        kwargs.setdefault("max_steps", total_steps)
    return train_callback(env, learner, seed=seed, callback=callback, **kwargs)


def train_callback(
    env: gym.Env,
    learner: str = "episodic_nac",
    *,
    seed: int = 0,
    max_updates: Optional[int] = None,
    max_steps: Optional[int] = None,
    features: Features = "affine",
    gamma: float = 0.99,
    horizon: Optional[int] = None,
    gain=None,
    sigma=None,
    step: str = "kl",
    epsilon: Optional[float] = None,
    alpha: Optional[float] = None,
    rollouts_per_update: Optional[int] = None,
    baseline: bool = True,
    normalized: bool = True,
    clip_actions: bool = True,
    basis_scale: float = 1.0,
    callback: Optional[Callable[[dict], Optional[bool]]] = None,
) -> TrainResult:
    """Trains ``learner`` (``"episodic_nac"``, ``"nac"``, ``"reinforce"``, ``"gpomdp"``) on
    ``env`` and returns the per-update curve and the final policy.

    ``horizon`` (rollout length of the batch learners) defaults to the environment's
    ``max_episode_steps`` when it has one, otherwise rollouts stop with probability ``1 − γ``
    per step. The step is KL-bounded (``epsilon``, default 0.01) unless ``step="fixed"``
    with ``alpha``; REINFORCE/GPOMDP step ``alpha`` (default 0.01) along the normalized
    gradient. ``gain`` (``m × dim φ``, default 0) and ``sigma`` (length ``m``, default 1) set
    the initial policy; actions are clipped to the action space's bounds before they reach
    the environment unless ``clip_actions=False`` (the score uses the unclipped draw).
    ``callback(info)`` is called after every update with ``update, steps, estimated_j,
    step_norm, gain, sigma``; returning ``False`` stops the run. Ctrl-C raises
    ``KeyboardInterrupt`` from the update it interrupts (the signal is checked after every
    update and in every call of the Python environment).
    """
    if not isinstance(env, gym.Env):
        raise TypeError(f"env: expected a gymnasium.Env, got {type(env).__name__}")
    if not isinstance(env.action_space, gym.spaces.Box) or len(env.action_space.shape) != 1:
        raise ConfigError(f"env: the action space must be a 1-D Box, got {env.action_space}")
    if not isinstance(learner, str):
        raise TypeError(f"learner: expected a string, got {type(learner).__name__}")
    phi, dim = feature_map(env.observation_space, features)
    m = env.action_space.shape[0]
    if horizon is None and env.spec is not None and env.spec.max_episode_steps is not None:
        horizon = env.spec.max_episode_steps
    if horizon is not None:
        horizon = _check.count("horizon", horizon, 1)
    if max_updates is not None:
        max_updates = _check.count("max_updates", max_updates, 1)
    if max_steps is not None:
        max_steps = _check.count("max_steps", max_steps, 1)
    if rollouts_per_update is not None:
        rollouts_per_update = _check.count("rollouts_per_update", rollouts_per_update, 1)
    if callback is not None and not callable(callback):
        raise TypeError(f"callback: expected a callable, got {type(callback).__name__}")
    d = _train(
        _Adapter(env, phi, clip_actions), dim, m, _check.real("gamma", gamma), learner, _check.seed("seed", seed),
        max_updates=max_updates, max_steps=max_steps,
        gain=None if gain is None else _check.matrix("gain", gain),
        sigma=None if sigma is None else _check.vector("sigma", sigma),
        step=step, alpha=None if alpha is None else _check.real("alpha", alpha),
        epsilon=None if epsilon is None else _check.real("epsilon", epsilon),
        horizon=horizon, rollouts_per_update=rollouts_per_update, baseline=bool(baseline),
        normalized=bool(normalized), basis_scale=_check.real("basis_scale", basis_scale), callback=callback,
    )
    return TrainResult(
        learner=learner,
        termination=d["termination"],
        detail=d["detail"],
        updates=np.asarray(d["updates"], dtype=np.int64),
        steps=np.asarray(d["steps"], dtype=np.int64),
        estimated_j=d["estimated_j"],
        step_norm=d["step_norm"],
        gains=d["gains"],
        sigmas=d["sigmas"],
        gain=d["gain"],
        sigma=d["sigma"],
        total_steps=d["total_steps"],
        total_updates=d["total_updates"],
        final_policy_stable=d["final_policy_stable"],
    )


def mean_return(
    env: gym.Env,
    gain,
    *,
    features: Features = "affine",
    episodes: int = 10,
    seed: int = 0,
    clip_actions: bool = True,
    max_steps: int = 100_000,
) -> float:
    """The average undiscounted return of the deterministic policy ``u = K φ(obs)`` over
    ``episodes`` episodes seeded ``seed, seed + 1, …`` (each ends on termination,
    truncation or ``max_steps``): the usual learning-curve measure."""
    phi, dim = feature_map(env.observation_space, features)
    K = _check.matrix("gain", gain)
    if K.shape != (env.action_space.shape[0], dim):
        raise NacError(f"gain: has shape {K.shape}, expected {(env.action_space.shape[0], dim)}")
    adapter = _Adapter(env, phi, clip_actions)
    total = 0.0
    for e in range(_check.count("episodes", episodes, 1)):
        x = adapter.reset(seed + e)
        for _ in range(max_steps):
            x, r, terminated, truncated = adapter.step(K @ x)
            total += r
            if terminated or truncated:
                break
    return total / episodes
