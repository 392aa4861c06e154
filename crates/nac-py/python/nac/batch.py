"""The batch natural gradient on any Gymnasium environment with ``Box`` spaces.

``nac.train("Hopper-v5", total_steps=1_000_000, seed=0)`` steps a ``gymnasium.vector``
environment and crosses into Rust once per vector step (the actions of every copy) and once
per iteration (the update); the learner is ``nac_algo::natural_gradient::batch`` (GAE
advantages over a linear value baseline, the natural gradient as the compatible regression of
the advantages on the scores, a KL-bounded step). Every random number of iteration ``k``
comes from a generator derived from ``(seed, k)``: the vector environment is reset at each
iteration's start with a seed drawn from it, and each copy's unfinished episode is cut at the
batch's end as a truncation, so a checkpoint (the learner between iterations) resumes to the
bits of an uninterrupted run.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Union

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from . import _check
from ._native import BatchLearner, ConfigError, NacError, Policy, UnsupportedSpaceError
from ._native import load_policy as _load_policy

#: Each policy's own step, Fisher and baseline settings: :data:`DEFAULTS` takes the default
#: policy's, and ``policy=...`` takes that policy's (any of them given explicitly wins). The
#: MLP's are a damped natural gradient (the analytic Fisher with TRPO's absolute damping
#: ``λ = 0.1``, ε 0.01, λ_GAE 0.95), which on the MuJoCo suite learns two to three times more
#: than the MLP with the linear policy's settings, and an MLP critic (``baseline="mlp"``:
#: 64-64 tanh, Adam at 1e-3, 20 epochs of minibatches of 128 per update, sb3-contrib TRPO's),
#: which doubles Hopper's and Walker2d's returns and triples Swimmer's over the linear
#: baseline; the absolute damping in place of the earlier relative ridge of 10 (whose ``λ``
#: grows with the Fisher's trace as σ falls, 0.1 → 0.5 over 40 iterations on Hopper) adds
#: 15–27% on Hopper, HalfCheetah and Walker2d (docs/mujoco.md, "Ablations"). The linear and
#: RFF policies keep the undamped empirical natural gradient and the linear baseline, with
#: which they learn best (the damped one takes Pendulum-v1's RFF policy from −180 to −690 in
#: 200 000 steps).
POLICY_DEFAULTS: dict[str, dict[str, Any]] = {
    "mlp": {"lam": 0.95, "epsilon": 0.01, "fisher": "analytic", "ridge": 0.0, "damping": 0.1, "baseline": "mlp"},
    "linear": {"lam": 0.97, "epsilon": 0.05, "fisher": "empirical", "ridge": 1e-4, "damping": 0.0, "baseline": "linear"},
    "rff": {"lam": 0.97, "epsilon": 0.05, "fisher": "empirical", "ridge": 1e-4, "damping": 0.0, "baseline": "linear"},
}

#: The defaults of :func:`train` (the same for every task and budget: nothing is annealed):
#: the MLP policy (two tanh layers of 64) with its settings from :data:`POLICY_DEFAULTS`.
DEFAULTS: dict[str, Any] = {
    "policy": "mlp",
    "hidden": [64, 64],
    "features": 300,
    "batch_steps": 2048,
    "gamma": 0.99,
    **POLICY_DEFAULTS["mlp"],
    "solver": "auto",
    "cg_iterations": 25,
    "backtracking": False,
    "normalize_advantages": True,
    "baseline_ridge": 1e-5,
    "init_std": 1.0,
    "min_log_std": -5.0,
}

#: The layer sizes of ``policy="mlp"`` unless ``hidden=(h1, h2)`` is given (the default
#: policy's, :data:`DEFAULTS`).
MLP_HIDDEN = tuple(DEFAULTS["hidden"])

#: ``baseline_features=K`` adds ``K`` random Fourier features of the normalized observation to
#: the value baseline (a kernel critic; 0 unless given). Not in :data:`DEFAULTS`: the defaults
#: do not use it.
BASELINE_FEATURES = 0

#: ``fisher_subsample=k`` computes the MLP's analytic Fisher products on every ``k``-th row of
#: the batch only (TRPO's subsampled Fisher; the products cost ``1/k``); 1 unless given, not in
#: :data:`DEFAULTS` (not yet measured on the suite).
FISHER_SUBSAMPLE = 1

#: ``damped_step=True`` takes the step length from the damped quadratic form
#: ``wᵀ(F̂ + λI)w``, as TRPO does (the predicted KL is then below ``epsilon``); ``False`` unless
#: given, not in :data:`DEFAULTS`.
DAMPED_STEP = False

#: ``mlp_init="orthogonal"`` draws the MLP policy's layers as √2 times semi-orthogonal matrices
#: (Stable-Baselines3's initialization, TRPO's in the benchmark) instead of LeCun's Gaussian
#: scaling (``"lecun"``, unless given; not in :data:`DEFAULTS`).
MLP_INIT = "lecun"

_HYPER = (set(DEFAULTS) - {"policy", "init_std"}) | {"hidden", "baseline_features", "fisher_subsample", "damped_step", "mlp_init"}


def default_hyperparams(env_id: Optional[str] = None, policy: Optional[str] = None) -> dict[str, Any]:
    """The hyperparameters :func:`train` uses by default (for any ``env_id``: the defaults
    do not depend on the task or the budget), for the default policy or for ``policy``
    (its settings from :data:`POLICY_DEFAULTS`)."""
    return dict(_defaults_for(policy), vectorization=_default_vectorization(), num_envs=_default_num_envs(),
                concurrent_baseline=_default_concurrent_baseline())


def _defaults_for(policy: Optional[str]) -> dict[str, Any]:
    if policy is None:
        return dict(DEFAULTS)
    return dict(DEFAULTS, **POLICY_DEFAULTS.get(policy, {}), policy=policy)


def _default_vectorization() -> str:
    return "sync"


def _default_num_envs() -> int:
    return 1


def _default_concurrent_baseline() -> bool:
    """Fit the value baseline beside the next batch's collection when this process may run on
    a second core (the bits are the same either way)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return cores >= 2


@dataclass
class IterationInfo:
    """What ``callback(info)`` sees after every iteration."""

    iteration: int
    step: int
    """Environment transitions learned from so far."""
    policy: Policy
    """A snapshot of the policy after this iteration's update."""
    env_seconds: float
    """Wall time in the environment so far (cumulative)."""
    learner_seconds: float
    """Wall time in the learner so far (cumulative): what the run waited for it. A concurrent
    baseline fit (``concurrent_baseline``) counts only where it was waited for; its own time
    is each row's ``baseline_seconds``."""
    mean_return: float
    kl: float
    entropy: float
    row: dict = field(default_factory=dict)


@dataclass
class BatchTrainResult:
    """What :func:`train` returns for the batch natural gradient."""

    policy: Policy
    history: list
    """One dict per iteration: ``iteration, step, episodes, mean_return`` (of the episodes
    that ended in the batch; NaN if none), ``mean_reward, kl, predicted_kl, entropy,
    step_norm, env_seconds, learner_seconds`` (this iteration's; of the learner's,
    ``update_seconds`` in the update and of that ``solve_seconds`` in the solve for the
    natural gradient), ``wall_seconds``."""
    total_steps: int
    termination: str
    """``"step_budget"`` or ``"stopped"`` (the callback returned ``False``)."""

    @property
    def env_seconds(self) -> float:
        return float(sum(r["env_seconds"] for r in self.history))

    @property
    def learner_seconds(self) -> float:
        return float(sum(r["learner_seconds"] for r in self.history))


@dataclass(frozen=True)
class EvaluationResult:
    """What :func:`evaluate` returns."""

    returns: np.ndarray
    """The undiscounted return of each episode."""
    mean: float


def load_policy(path) -> Policy:
    """Loads a policy saved by ``Policy.save`` (normalization included). A file of another
    format version or a corrupt one raises :class:`nac.PolicyFileError`."""
    return _load_policy(os.fspath(path))


def _space_check(obs_space, act_space):
    if not isinstance(act_space, gym.spaces.Box) or len(act_space.shape) != 1:
        raise UnsupportedSpaceError(
            f"env: the action space {act_space} is not supported: the batch natural gradient needs a "
            "1-D Box (continuous) action space; Discrete, MultiDiscrete, Dict and Tuple spaces are not supported"
        )
    if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
        raise UnsupportedSpaceError(
            f"env: the observation space {obs_space} is not supported: a 1-D Box is needed "
            "(flatten a Dict observation with gymnasium.wrappers.FlattenObservation)"
        )


def _make_vector_env(env, num_envs, vectorization) -> tuple[VectorEnv, bool]:
    """The vector environment and whether this function made it (then it closes it)."""
    if isinstance(env, VectorEnv):
        return env, False
    if isinstance(env, str):
        spec = gym.spec(env)
        # check the spaces on one instance before starting workers
        probe = gym.make(spec)
        try:
            _space_check(probe.observation_space, probe.action_space)
        finally:
            probe.close()
        envs = gym.make_vec(
            env, num_envs=num_envs, vectorization_mode=vectorization,
            vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP},
        )
        return envs, True
    if isinstance(env, gym.Env):
        _space_check(env.observation_space, env.action_space)
        if num_envs not in (None, 1):
            raise ConfigError("num_envs: a single gymnasium.Env instance is one copy; pass an env id or a VectorEnv")
        return gym.vector.SyncVectorEnv([lambda: env], autoreset_mode=AutoresetMode.SAME_STEP), True
    raise TypeError(f"env: expected an env id, a gymnasium.Env or a gymnasium.vector.VectorEnv, got {type(env).__name__}")


def _hidden(hp) -> Optional[list]:
    """The MLP's layer sizes (``None`` for the other policies, which have none)."""
    if hp["policy"] != "mlp":
        return None
    h = hp.get("hidden", MLP_HIDDEN)
    if isinstance(h, (str, bytes)) or not hasattr(h, "__len__") or len(h) != 2:
        raise ConfigError(f"hidden: {h!r} is not two layer sizes (h1, h2)")
    return [_check.count("hidden", v, 1) for v in h]


def _horizon(envs: VectorEnv) -> float:
    spec = getattr(envs, "spec", None)
    if spec is not None and spec.max_episode_steps:
        return float(spec.max_episode_steps)
    return 1000.0


class _Progress:
    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled, self.t0 = total, enabled, time.perf_counter()

    def show(self, step: int, ret: float):
        if not self.enabled:
            return
        frac = min(1.0, step / max(1, self.total))
        bar = "█" * int(30 * frac) + " " * (30 - int(30 * frac))
        r = "" if math.isnan(ret) else f"  return {ret:10.2f}"
        sys.stderr.write(f"\rnac ▕{bar}▏ {100 * frac:5.1f}%  {step}/{self.total} steps{r}  "
                         f"{time.perf_counter() - self.t0:7.1f} s")
        sys.stderr.flush()

    def close(self):
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _write_atomic(path: str, data: bytes):
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def train_batch(
    env: Union[str, gym.Env, VectorEnv],
    *,
    total_steps: Optional[int] = None,
    seed: int = 0,
    policy: Optional[str] = None,
    num_envs: Optional[int] = None,
    vectorization: Optional[str] = None,
    concurrent_baseline: Optional[bool] = None,
    progress: Optional[bool] = None,
    callback: Optional[Callable[[IterationInfo], Optional[bool]]] = None,
    checkpoint=None,
    checkpoint_every: Optional[int] = None,
    resume=None,
    **hyperparameters,
) -> BatchTrainResult:
    """The batch natural gradient (the default of :func:`nac.train`; see its docs)."""
    unknown = set(hyperparameters) - _HYPER - {"init_std"}
    if unknown:
        raise ConfigError(f"{sorted(unknown)[0]}: not a hyperparameter of the batch natural gradient "
                          f"(known: {', '.join(sorted(_HYPER | {'init_std', 'policy'}))})")
    if total_steps is None:
        raise ConfigError("total_steps: give the step budget")
    total_steps = _check.count("total_steps", total_steps, 1)
    seed = _check.seed("seed", seed)
    if callback is not None and not callable(callback):
        raise TypeError(f"callback: expected a callable, got {type(callback).__name__}")
    if checkpoint_every is not None:
        checkpoint_every = _check.count("checkpoint_every", checkpoint_every, 1)
        if checkpoint is None:
            raise ConfigError("checkpoint: checkpoint_every needs a checkpoint path")
    hp = _defaults_for(policy)
    hp.update(hyperparameters)
    if policy is not None:
        hp["policy"] = policy
    if vectorization is None:
        vectorization = _default_vectorization()
    if num_envs is None and not isinstance(env, VectorEnv):
        num_envs = _default_num_envs()
    if concurrent_baseline is None:
        concurrent_baseline = _default_concurrent_baseline()
    elif not isinstance(concurrent_baseline, (bool, np.bool_)):
        raise ConfigError(f"concurrent_baseline: expected True or False, got {concurrent_baseline!r}")
    envs, owned = _make_vector_env(env, num_envs, vectorization)
    try:
        return _run(envs, total_steps, seed, hp, progress, callback, checkpoint, checkpoint_every, resume,
                    bool(concurrent_baseline))
    finally:
        if owned:
            envs.close()


def _record_fit(learner, history, wait: bool):
    """Writes the latest joined baseline fit (with ``wait``, after the one in flight) into its
    row of ``history``: ``baseline_fitted`` and ``baseline_seconds``, ``None`` until known (a
    concurrent fit is joined by the next update)."""
    fit = learner.baseline_fit(wait)
    if fit is None:
        return
    for row in history[-2:]:
        if row["iteration"] == fit["iteration"]:
            row["baseline_fitted"] = fit["fitted"]
            row["baseline_seconds"] = fit["seconds"]


def _run(envs, total_steps, seed, hp, progress, callback, checkpoint, checkpoint_every, resume, concurrent):
    _space_check(envs.single_observation_space, envs.single_action_space)
    mode = envs.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
    if isinstance(mode, str):
        mode = AutoresetMode(mode)
    if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
        raise ConfigError(f"env: autoreset mode {mode} is not supported (NEXT_STEP and SAME_STEP are)")
    E = envs.num_envs
    n = envs.single_observation_space.shape[0]
    space = envs.single_action_space
    m = space.shape[0]
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    half = (high - low) / 2.0
    scale = np.where(np.isfinite(half) & (half > 0), half, 1.0)
    log_std = np.log(float(hp["init_std"]) * scale)
    batch = int(hp["batch_steps"])
    if batch < E:
        raise ConfigError(f"batch_steps: {batch} is fewer than the {E} environment copies")
    if resume is not None:
        with open(os.fspath(resume), "rb") as f:
            learner, extra = BatchLearner.from_checkpoint(f.read())
        history = json.loads(bytes(extra).decode())["history"]
        if learner.num_envs != E:
            raise ConfigError(f"resume: the checkpoint was made with {learner.num_envs} environment copies, "
                              f"this env has {E}")
    else:
        learner = BatchLearner(
            n, m, seed, policy=hp["policy"], features=int(hp["features"]), hidden=_hidden(hp), log_std=log_std,
            num_envs=E, batch_steps=batch, gamma=float(hp["gamma"]), lam=float(hp["lam"]),
            epsilon=float(hp["epsilon"]), fisher=hp["fisher"], solver=hp["solver"],
            cg_iterations=int(hp["cg_iterations"]), ridge=float(hp["ridge"]),
            backtracking=bool(hp["backtracking"]), normalize_advantages=bool(hp["normalize_advantages"]),
            baseline_ridge=float(hp["baseline_ridge"]), horizon=_horizon(envs),
            min_log_std=float(hp["min_log_std"]),
            baseline_features=_check.count("baseline_features", hp.get("baseline_features", BASELINE_FEATURES), 0),
            baseline=str(hp["baseline"]),
            fisher_subsample=_check.count("fisher_subsample", hp.get("fisher_subsample", FISHER_SUBSAMPLE), 1),
            damping=float(hp["damping"]),
            damped_step=bool(hp.get("damped_step", DAMPED_STEP)),
            mlp_init=str(hp.get("mlp_init", MLP_INIT)),
        )
        history = []
    learner.concurrent_baseline = concurrent
    T = learner.steps_per_env
    per_iter = T * E
    iterations = total_steps // per_iter
    if iterations == 0:
        raise ConfigError(f"total_steps: {total_steps} is less than one batch of {per_iter} steps")
    bar = _Progress(iterations * per_iter, sys.stderr.isatty() if progress is None else bool(progress))
    termination = "step_budget"
    env_total = sum(r["env_seconds"] for r in history)
    learner_total = sum(r["learner_seconds"] for r in history)
    f64 = np.float64
    try:
        while learner.iteration < iterations:
            t_wall = time.perf_counter()
            env_s = learner_s = 0.0
            t0 = time.perf_counter()
            reset_seed = learner.begin_iteration()
            t1 = time.perf_counter()
            obs, _ = envs.reset(seed=int(reset_seed))
            obs = np.ascontiguousarray(obs, dtype=f64)
            t2 = time.perf_counter()
            actions = learner.act(obs)
            t3 = time.perf_counter()
            learner_s += (t1 - t0) + (t3 - t2)
            env_s += t2 - t1
            prev_done = np.zeros(E, dtype=bool)
            for t in range(T):
                t0 = time.perf_counter()
                obs2, r, term, trunc, info = envs.step(np.clip(actions, low, high).astype(space.dtype))
                obs2 = np.ascontiguousarray(obs2, dtype=f64)
                term = np.asarray(term, dtype=bool)
                trunc = np.asarray(trunc, dtype=bool)
                if mode is AutoresetMode.SAME_STEP:
                    valid = None
                    done = term | trunc
                    if done.any():
                        next_obs = obs2.copy()
                        final = info["final_obs"]
                        for i in np.flatnonzero(done):
                            next_obs[i] = final[i]
                    else:
                        next_obs = obs2
                else:
                    valid = ~prev_done
                    next_obs = obs2
                    prev_done = (term | trunc) & valid
                t1 = time.perf_counter()
                actions = learner.step(np.asarray(r, dtype=f64), term, trunc, next_obs, valid,
                                       None if t == T - 1 else obs2)
                env_s += t1 - t0
                learner_s += time.perf_counter() - t1
            t0 = time.perf_counter()
            row = learner.update()
            update_s = time.perf_counter() - t0
            learner_s += update_s
            env_total += env_s
            learner_total += learner_s
            row = dict(row, env_seconds=env_s, learner_seconds=learner_s, update_seconds=update_s,
                       wall_seconds=time.perf_counter() - t_wall, baseline_seconds=None)
            history.append(row)
            _record_fit(learner, history, wait=False)
            bar.show(row["step"], row["mean_return"])
            if checkpoint is not None and checkpoint_every and learner.iteration % checkpoint_every == 0:
                _record_fit(learner, history, wait=True)
                blob = json.dumps({"history": history}).encode()
                _write_atomic(os.fspath(checkpoint), bytes(learner.checkpoint(blob)))
            if callback is not None:
                info = IterationInfo(
                    iteration=row["iteration"], step=row["step"], policy=learner.policy(),
                    env_seconds=env_total, learner_seconds=learner_total, mean_return=row["mean_return"],
                    kl=row["kl"], entropy=row["entropy"], row=row,
                )
                if callback(info) is False:
                    termination = "stopped"
                    break
    finally:
        bar.close()
    _record_fit(learner, history, wait=True)
    return BatchTrainResult(policy=learner.policy(), history=history, total_steps=learner.steps,
                            termination=termination)


def evaluate(policy: Policy, env, episodes: int = 10, seed: int = 0, max_steps: int = 100_000) -> EvaluationResult:
    """Runs the deterministic policy ``μ(obs)`` (clipped to the action bounds) for
    ``episodes`` episodes reset with seeds ``seed, seed + 1, …``; each ends at termination,
    truncation or ``max_steps``. ``env``: an env id or a ``gymnasium.Env``."""
    if not isinstance(policy, Policy):
        raise TypeError(f"policy: expected a nac.Policy, got {type(policy).__name__}")
    owned = isinstance(env, str)
    if owned:
        env = gym.make(env)
    elif not isinstance(env, gym.Env):
        raise TypeError(f"env: expected an env id or a gymnasium.Env, got {type(env).__name__}")
    try:
        _space_check(env.observation_space, env.action_space)
        space = env.action_space
        low, high = space.low.astype(np.float64), space.high.astype(np.float64)
        returns = []
        for e in range(_check.count("episodes", episodes, 1)):
            obs, _ = env.reset(seed=int(seed) + e)
            total = 0.0
            for _ in range(max_steps):
                a = np.clip(policy.act(np.asarray(obs, dtype=np.float64)), low, high)
                obs, r, term, trunc, _ = env.step(a.astype(space.dtype))
                total += float(r)
                if term or trunc:
                    break
            returns.append(total)
    finally:
        if owned:
            env.close()
    arr = np.asarray(returns)
    return EvaluationResult(returns=arr, mean=float(arr.mean()))
