"""The peer: sb3-contrib's TRPO with rl-baselines3-zoo's hyperparameters (plan.py), scored by
the benchmark's protocol through a callback (VecNormalize's statistics frozen for the
evaluation: the evaluation env's observations are normalized with the training statistics in
force, which it never updates)."""

from __future__ import annotations

import time

from plan import Trial
from protocol import Recorder


def run(trial: Trial, progress=None) -> dict:
    import torch
    from sb3_contrib import TRPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize

    torch.set_num_threads(1)  # one core per run, as for this project's learner
    hp = dict(trial.hyperparams)
    normalize, n_envs, policy = hp.pop("normalize"), hp.pop("n_envs"), hp.pop("policy")

    class TimedVecEnv(VecEnvWrapper):
        """Adds up the wall time spent inside the environments (stepping and resets)."""

        def __init__(self, venv):
            super().__init__(venv)
            self.seconds = 0.0

        def reset(self):
            t = time.perf_counter()
            obs = self.venv.reset()
            self.seconds += time.perf_counter() - t
            return obs

        def step_async(self, actions):
            t = time.perf_counter()
            self.venv.step_async(actions)
            self.seconds += time.perf_counter() - t

        def step_wait(self):
            t = time.perf_counter()
            out = self.venv.step_wait()
            self.seconds += time.perf_counter() - t
            return out

    rec = Recorder(trial.task, trial.seed, trial.budget)
    timed = TimedVecEnv(make_vec_env(trial.task, n_envs=n_envs, seed=trial.seed))
    venv = VecNormalize(timed, gamma=hp["gamma"]) if normalize else timed
    model = TRPO(policy, venv, seed=trial.seed, device="cpu", verbose=0, **hp)

    def act(obs):
        if normalize:
            obs = venv.normalize_obs(obs)  # frozen: normalize_obs never updates the statistics
        return model.predict(obs, deterministic=True)[0]

    class Eval(BaseCallback):
        def _on_training_start(self) -> None:
            rec.maybe_eval(0, act, timed.seconds)
            if progress:
                progress(rec.rows[-1])

        def _on_step(self) -> bool:
            n = len(rec.rows)
            rec.maybe_eval(self.num_timesteps, act, timed.seconds)
            if progress and len(rec.rows) > n:
                progress(rec.rows[-1])
            return True

    model.learn(total_timesteps=trial.budget, callback=Eval())
    return {"rows": rec.rows, "steps": int(model.num_timesteps), "totals": rec.totals(timed.seconds)}
