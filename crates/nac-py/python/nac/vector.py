"""A native vector environment: ``num_envs`` copies stepped in one call into Rust, the GIL
released while Rust steps.

Autoreset mode is ``NEXT_STEP`` (Gymnasium's default): the step after a copy terminated or
truncated resets it, ignores its action, and returns its start state with reward 0. Copy
``i`` reset with ``seed`` is the single environment reset with ``seed + i`` (as in
Gymnasium's ``SyncVectorEnv``), so ``NacVectorEnv("nac/CartPolePeters2003-v0", 64)``
reproduces 64 seeded single environments exactly.

>>> import gymnasium, nac
>>> envs = gymnasium.make_vec("nac/CartPolePeters2003-v0", num_envs=8, vectorization_mode="vector_entry_point")
>>> obs, info = envs.reset(seed=0)
>>> obs.shape
(8, 4)
"""

from __future__ import annotations

from typing import Optional, Sequence, Union

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _check
from ._native import NacError, NativeVectorEnv
from . import envs as _envs


class NacVectorEnv(VectorEnv):
    """``num_envs`` copies of one of nac's environments (any id of :data:`nac.envs.ENV_IDS`,
    with its constructor's keyword arguments)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, env_id: str, num_envs: int, **kwargs):
        if env_id not in _envs.ENV_IDS:
            raise NacError(f"env_id: {env_id!r} is not one of {sorted(_envs.ENV_IDS)}")
        self.num_envs = _check.count("num_envs", num_envs, 1)
        single = getattr(_envs, _envs.ENV_IDS[env_id])(**kwargs)
        self.single_env = single
        """A single copy (its ``oracle`` is every copy's)."""
        self.oracle = single.oracle
        self._discrete = isinstance(single, _envs.TabularEnv)
        self._native = NativeVectorEnv(single._native, self.num_envs)
        self.single_observation_space = single.observation_space
        self.single_action_space = single.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.spec = None
        self._seeded = False
        self._np_random = None

    def reset(self, *, seed: Optional[Union[int, Sequence[int]]] = None, options: Optional[dict] = None):
        if seed is None and not self._seeded:
            seed = int(np.random.default_rng().integers(0, 2**62))
        seeds = None
        if seed is not None:
            if isinstance(seed, (list, tuple)):
                if len(seed) != self.num_envs:
                    raise NacError(f"seed: a list of {len(seed)} seeds for {self.num_envs} copies")
                seeds = [_check.seed("seed", s) for s in seed]
            else:
                base = _check.seed("seed", seed)
                if base + self.num_envs > 2**64:
                    raise NacError(f"seed: {base} + num_envs overflows 2**64")
                seeds = [base + i for i in range(self.num_envs)]
            self._seeded = True
        obs = self._native.reset(seeds)
        return self._obs(obs), {}

    def _obs(self, x: np.ndarray) -> np.ndarray:
        return x[:, 0].astype(np.int64) if self._discrete else x

    def step(self, actions):
        a = np.asarray(actions)
        if a.dtype.kind not in "iuf":
            raise TypeError(f"actions: expected real numbers, got dtype {a.dtype}")
        a = np.asarray(a, dtype=np.float64)
        if self._discrete:
            a = a.reshape(self.num_envs, 1) if a.size == self.num_envs else a
        elif a.ndim == 1 and self.single_action_space.shape == (1,) and a.size == self.num_envs:
            a = a.reshape(self.num_envs, 1)
        if a.ndim != 2:
            raise NacError(f"actions: expected shape (num_envs, action_dim), got {a.shape}")
        obs, rewards, terminated, truncated = self._native.step(a)
        return self._obs(obs), rewards, terminated, truncated, {}

    def close_extras(self, **kwargs):
        pass


def _entry(env_id: str):
    def make(num_envs: int = 1, **kwargs) -> NacVectorEnv:
        return NacVectorEnv(env_id, num_envs, **kwargs)

    make.__name__ = "make_" + env_id.split("/")[1].split("-")[0]
    return make


VECTOR_ENTRY_POINTS = {env_id: _entry(env_id) for env_id in _envs.ENV_IDS}
"""``vector_entry_point`` of each registered id (for ``gymnasium.make_vec``)."""
