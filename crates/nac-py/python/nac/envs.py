"""The workspace's environments as Gymnasium environments (``nac/…`` ids).

Each wraps the Rust environment: ``reset(seed=s)`` starts the Rust generator
``Pcg64::new(s, 0)``, so the trajectory equals the Rust rollout with that generator and the
same actions. ``reset()`` without a seed continues the generator (and, if the environment was
never seeded, draws a seed from Gymnasium's ``np_random``). ``terminated`` and ``truncated``
are the Rust ones: the cart-poles *truncate* when the state leaves the admissible region
(the state keeps its value; reset to go on), the tabular MDPs *terminate* in their terminal
states, the LQR never ends (wrap it in ``gymnasium.wrappers.TimeLimit`` or pass
``max_episode_steps`` to ``gymnasium.make``). Each exposes its exact oracle as
``env.unwrapped.oracle`` (an :class:`nac.Lqr` or :class:`nac.Mdp`; ``None`` for the
nonlinear cart-pole, whose ``linearization`` is the linear one's oracle).
"""

from __future__ import annotations

from typing import Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _check
from ._native import NacError, NativeEnv
from .oracles import Lqr, Mdp


class _RustEnv(gym.Env):
    """Shared stepping for the continuous environments."""

    metadata = {"render_modes": []}

    def __init__(self, native: NativeEnv, oracle):
        super().__init__()
        self._native = native
        self.oracle = oracle
        n, m = native.state_dim, native.action_dim
        self.gamma = native.gamma
        """The discount of the task's objective."""
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)
        self.action_space = spaces.Box(-np.inf, np.inf, shape=(m,), dtype=np.float64)
        self._seeded = False

    def _rust_seed(self, seed: Optional[int]) -> Optional[int]:
        if seed is not None:
            self._seeded = True
            return _check.seed("seed", seed)
        if not self._seeded:
            self._seeded = True
            return int(np.random.default_rng().integers(0, 2**63))
        return None

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        rust_seed = self._rust_seed(seed)
        super().reset(seed=seed)
        x = self._native.reset(rust_seed)
        return x, {}

    def _action(self, action) -> np.ndarray:
        u = np.asarray(action)
        if u.dtype.kind not in "iuf":
            raise TypeError(f"action: expected real numbers, got dtype {u.dtype}")
        u = np.asarray(u, dtype=np.float64).reshape(-1)
        if u.shape != self.action_space.shape:
            raise NacError(f"action: has {u.size} entries, expected {self.action_space.shape[0]}")
        return u

    def step(self, action):
        x, r, terminated, truncated = self._native.step(self._action(action))
        return x, float(r), bool(terminated), bool(truncated), {}


class CartPolePeters2003Env(_RustEnv):
    """The Peters 2003 linear cart-pole (60 Hz, cart-acceleration input; not Gymnasium's
    CartPole-v1). State ``[x, ẋ, θ, θ̇]``, action the cart acceleration, reward
    ``−(xᵀQx + uᵀRu)``, γ = 0.99, truncated when ``|θ| > π/6`` or ``|x| > 1.5``.
    ``oracle`` is its LQR (which knows nothing of the region)."""

    def __init__(self, dt: Optional[float] = None, noise_sd: float = 0.0):
        dt = None if dt is None else _check.real("dt", dt)
        noise_sd = _check.real("noise_sd", noise_sd)
        super().__init__(NativeEnv.cartpole(False, dt, noise_sd), Lqr.cartpole(dt, noise_sd))
        self.spec_kwargs = {"dt": dt, "noise_sd": noise_sd}


class CartPoleNonlinearEnv(_RustEnv):
    """The nonlinear cart-pole (forward Euler of ``θ̈ = ν sin θ + (ν/g) u cos θ``), same
    cost, discount, start and region as the linear one. No exact oracle (``oracle`` is
    ``None``); ``linearization`` is the linear cart-pole's :class:`nac.Lqr`."""

    def __init__(self, dt: Optional[float] = None, noise_sd: float = 0.0):
        dt = None if dt is None else _check.real("dt", dt)
        noise_sd = _check.real("noise_sd", noise_sd)
        super().__init__(NativeEnv.cartpole(True, dt, noise_sd), None)
        self.linearization = Lqr.cartpole(dt, noise_sd)
        self.spec_kwargs = {"dt": dt, "noise_sd": noise_sd}


class LqrEnv(_RustEnv):
    """A general LQR ``x' = Ax + Bu + w`` (matrices as ``gymnasium.make`` kwargs: ``A, B, Q,
    R, gamma`` and optionally ``W, mu0, S0``). It never terminates or truncates by itself."""

    def __init__(self, A, B, Q, R, gamma, W=None, mu0=None, S0=None):
        oracle = Lqr(A, B, Q, R, gamma, W, mu0, S0)
        native = NativeEnv.from_lqr(oracle._sys)
        super().__init__(native, oracle)
        self.spec_kwargs = {"A": A, "B": B, "Q": Q, "R": R, "gamma": gamma, "W": W, "mu0": mu0, "S0": S0}


class TabularEnv(gym.Env):
    """A finite MDP: ``Discrete(S)`` observations (the state index), ``Discrete(A)`` actions,
    ``terminated`` on entering a terminal state. ``oracle`` is its :class:`nac.Mdp`."""

    metadata = {"render_modes": []}

    def __init__(self, mdp: Mdp):
        super().__init__()
        self.oracle = mdp
        self.gamma = mdp.gamma
        self._native = NativeEnv.mdp(mdp._sys)
        self.observation_space = spaces.Discrete(mdp.n_states)
        self.action_space = spaces.Discrete(mdp.n_actions)
        self._seeded = False

    _rust_seed = _RustEnv._rust_seed

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        rust_seed = self._rust_seed(seed)
        super().reset(seed=seed)
        x = self._native.reset(rust_seed)
        return int(x[0]), {}

    def step(self, action):
        a = np.asarray(action)
        if a.dtype.kind not in "iu" or a.size != 1:
            raise TypeError(f"action: expected one integer action index, got {action!r}")
        x, r, terminated, truncated = self._native.step(np.array([float(a.reshape(-1)[0])]))
        return int(x[0]), float(r), bool(terminated), bool(truncated), {}


class TwoStateEnv(TabularEnv):
    """The two-state MDP (stay/switch)."""

    def __init__(self, gamma: float = 0.9):
        super().__init__(Mdp.two_state(gamma))


class ChainEnv(TabularEnv):
    """The deterministic chain."""

    def __init__(self, n_states: int = 5, gamma: float = 0.9):
        super().__init__(Mdp.chain(n_states, gamma))


class RiverSwimEnv(TabularEnv):
    """The 6-state RiverSwim."""

    def __init__(self, gamma: float = 0.95):
        super().__init__(Mdp.riverswim(gamma))


class GarnetEnv(TabularEnv):
    """A random GARNET MDP (``seed`` draws the MDP, not the trajectory)."""

    def __init__(self, n_states: int = 10, n_actions: int = 3, branching: int = 2, gamma: float = 0.9, seed: int = 0):
        super().__init__(Mdp.garnet(n_states, n_actions, branching, gamma, seed))


ENV_IDS = {
    "nac/CartPolePeters2003-v0": "CartPolePeters2003Env",
    "nac/CartPoleNonlinear-v0": "CartPoleNonlinearEnv",
    "nac/LQR-v0": "LqrEnv",
    "nac/TwoState-v0": "TwoStateEnv",
    "nac/Chain-v0": "ChainEnv",
    "nac/RiverSwim-v0": "RiverSwimEnv",
    "nac/Garnet-v0": "GarnetEnv",
}
"""The registered ids and their classes in this module (registered by :mod:`nac.registry`)."""
