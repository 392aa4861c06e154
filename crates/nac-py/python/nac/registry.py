"""Registers the workspace's environments with Gymnasium (done on ``import nac``).

Each id of :data:`nac.envs.ENV_IDS` gets its single environment from :mod:`nac.envs` and
its native vector environment from :mod:`nac.vector` (for ``gymnasium.make_vec``); the two
modules know nothing of each other's registration.
"""

from __future__ import annotations

import gymnasium as gym

from .envs import ENV_IDS
from .vector import VECTOR_ENTRY_POINTS


def register() -> None:
    """Registers every id of :data:`nac.envs.ENV_IDS` with Gymnasium (idempotent)."""
    for env_id, cls in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=f"nac.envs:{cls}",
            vector_entry_point=VECTOR_ENTRY_POINTS.get(env_id),
        )
