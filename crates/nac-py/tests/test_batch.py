"""The batch natural gradient from Python: the policy file, checkpoints, bad input, the
vector-environment modes. (Learning targets: test_batch_learning.py.)"""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import nac

SMALL = dict(batch_steps=512, progress=False)


def test_save_and_load_give_bit_identical_actions(tmp_path):
    for policy in ["linear", "rff"]:
        res = nac.train("Pendulum-v1", total_steps=1024, seed=3, policy=policy, features=50, **SMALL)
        path = tmp_path / f"{policy}.nacpol"
        res.policy.save(path)
        back = nac.load_policy(path)
        obs = np.random.default_rng(0).normal(size=(64, 3))
        a, b = res.policy.act(obs), back.act(obs)
        assert a.shape == (64, 1) and a.tobytes() == b.tobytes()
        assert res.policy.act(obs[0]).tobytes() == a[0].tobytes()
        assert back == res.policy and back.kind == policy
        # the normalization travels with the policy
        assert back.obs_mean.tobytes() == res.policy.obs_mean.tobytes() and np.all(back.obs_var > 0)
        # another format version, a corrupt file, another kind of file: the named error
        data = bytearray(path.read_bytes())
        other = bytearray(data)
        other[len(b"nac-policy\0")] = 9
        (tmp_path / "v9").write_bytes(bytes(other))
        with pytest.raises(nac.PolicyFileError, match="version 9"):
            nac.load_policy(tmp_path / "v9")
        data[len(data) // 2] ^= 1
        (tmp_path / "bad").write_bytes(bytes(data))
        with pytest.raises(nac.PolicyFileError, match="corrupt"):
            nac.load_policy(tmp_path / "bad")
        (tmp_path / "txt").write_text("hello")
        with pytest.raises(nac.PolicyFileError, match="not a nac policy"):
            nac.load_policy(tmp_path / "txt")


def test_checkpoint_and_resume_give_the_bits_of_an_uninterrupted_run(tmp_path):
    kw = dict(seed=5, num_envs=2, **SMALL)
    full = nac.train("Pendulum-v1", total_steps=6 * 512, **kw)
    ck = tmp_path / "run.ckpt"
    part = nac.train("Pendulum-v1", total_steps=6 * 512, checkpoint=ck, checkpoint_every=2,
                     callback=lambda info: info.iteration < 3, **kw)
    assert part.termination == "stopped" and len(part.history) == 3
    resumed = nac.train("Pendulum-v1", total_steps=6 * 512, resume=ck, **kw)
    assert len(resumed.history) == 6
    assert resumed.policy.params.tobytes() == full.policy.params.tobytes()
    assert resumed.policy == full.policy
    keys = ["step", "mean_return", "kl", "entropy", "step_norm"]
    assert [[r[k] for k in keys] for r in resumed.history] == [[r[k] for k in keys] for r in full.history]
    # the twin: another seed does not give these bits
    other = nac.train("Pendulum-v1", total_steps=6 * 512, **dict(kw, seed=6))
    assert other.policy.params.tobytes() != full.policy.params.tobytes()


class NanAfter(gym.Wrapper):
    """Pendulum whose observation turns NaN at its `k`-th step after every reset."""

    def __init__(self, env, k):
        super().__init__(env)
        self.k, self.t = k, 0

    def reset(self, **kw):
        self.t = 0
        return self.env.reset(**kw)

    def step(self, a):
        obs, r, term, trunc, info = self.env.step(a)
        self.t += 1
        if self.t == self.k:
            obs = obs.copy()
            obs[1] = np.nan
        return obs, r, term, trunc, info


def test_a_nan_observation_is_a_named_error_and_the_last_checkpoint_stays(tmp_path):
    ck = tmp_path / "run.ckpt"
    # fine for the first iterations (k beyond the 512 steps of a batch), then NaN
    env = NanAfter(gym.make("Pendulum-v1", max_episode_steps=10_000), 10_000)
    counter = {"it": 0}

    def arm(info):
        counter["it"] = info.iteration
        if info.iteration == 2:
            env.k = 100
    with pytest.raises(nac.NonFiniteError, match=r"non-finite observation .* iteration 2, step 1123"):
        nac.train(env, total_steps=10 * 512, seed=1, checkpoint=ck, checkpoint_every=1, callback=arm, **SMALL)
    resumed = nac.train(gym.make("Pendulum-v1"), total_steps=3 * 512, seed=1, resume=ck, **SMALL)
    assert len(resumed.history) == 3 and resumed.history[1]["iteration"] == 2
    with pytest.raises(nac.NonFiniteError):
        nac.train(NanAfter(gym.make("Pendulum-v1"), 3), total_steps=512, seed=1, **SMALL)


class NanReward(gym.Wrapper):
    def step(self, a):
        obs, r, term, trunc, info = self.env.step(a)
        return obs, float("inf"), term, trunc, info


def test_a_nan_reward_and_unsupported_spaces_are_named_errors():
    with pytest.raises(nac.NonFiniteError, match="non-finite reward .* iteration 0, step 0"):
        nac.train(NanReward(gym.make("Pendulum-v1")), total_steps=512, **SMALL)
    with pytest.raises(nac.UnsupportedSpaceError, match="Discrete.*1-D Box"):
        nac.train("CartPole-v1", total_steps=1000, progress=False)
    with pytest.raises(nac.UnsupportedSpaceError, match="Box"):
        nac.train(gym.make("CartPole-v1"), total_steps=1000, progress=False)
    assert issubclass(nac.UnsupportedSpaceError, nac.ConfigError)
    with pytest.raises(nac.ConfigError, match="autoreset mode"):
        envs = gym.make_vec("Pendulum-v1", num_envs=2, vectorization_mode="sync",
                            vector_kwargs={"autoreset_mode": AutoresetMode.DISABLED})
        nac.train(envs, total_steps=1024, **SMALL)
    with pytest.raises(nac.ConfigError, match="not a hyperparameter"):
        nac.train("Pendulum-v1", total_steps=1024, learning_rate=3.0)


def test_next_step_and_same_step_vector_envs_both_run_and_count_only_experience():
    # InvertedPendulum ends episodes early at first: NEXT_STEP's reset steps are dropped
    counts = {}
    for mode in [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP]:
        envs = gym.make_vec("InvertedPendulum-v5", num_envs=2, vectorization_mode="sync",
                            vector_kwargs={"autoreset_mode": mode})
        res = nac.train(envs, total_steps=1024, seed=0, **SMALL)
        counts[mode] = res.history[-1]["step"]
        assert res.history[-1]["episodes"] > 0
    assert counts[AutoresetMode.SAME_STEP] == 1024
    assert counts[AutoresetMode.NEXT_STEP] < 1024  # the reset transitions are not experience


def test_history_splits_the_wall_time_and_evaluate_reports_episodes():
    res = nac.train("Pendulum-v1", total_steps=1024, seed=0, **SMALL)
    row = res.history[-1]
    for k in ["iteration", "step", "mean_return", "kl", "entropy", "env_seconds", "learner_seconds"]:
        assert k in row
    assert row["env_seconds"] > 0 and row["learner_seconds"] > 0
    # nested intervals: the solve inside the update inside the learner's time
    assert all(0 < r["solve_seconds"] <= r["update_seconds"] <= r["learner_seconds"] for r in res.history)
    ev = nac.evaluate(res.policy, "Pendulum-v1", episodes=3, seed=7)
    assert ev.returns.shape == (3,) and ev.mean == pytest.approx(ev.returns.mean())
    again = nac.evaluate(res.policy, gym.make("Pendulum-v1"), episodes=3, seed=7)
    assert again.returns.tobytes() == ev.returns.tobytes()
    assert nac.default_hyperparams("Hopper-v5")["epsilon"] > 0


def test_a_fourier_baseline_changes_the_critic_reports_its_fit_and_resumes(tmp_path):
    # the linear baseline's Fourier features (the MLP policy's default critic is the MLP)
    kw = dict(seed=2, baseline_features=64, baseline="linear", **SMALL)
    plain = nac.train("Pendulum-v1", total_steps=4 * 512, **dict(kw, baseline_features=0))
    four = nac.train("Pendulum-v1", total_steps=4 * 512, **kw)
    ev = [r["baseline_explained_variance"] for r in four.history]
    # the first batch meets a zero baseline (explains nothing); later ones a fitted one
    assert ev[0] <= 0.0 and all(np.isfinite(e) and e <= 1.0 for e in ev)
    assert [r["baseline_explained_variance"] for r in plain.history] != ev
    assert four.policy.params.tobytes() != plain.policy.params.tobytes()
    ck = tmp_path / "four.ckpt"
    nac.train("Pendulum-v1", total_steps=4 * 512, checkpoint=ck, checkpoint_every=2,
              callback=lambda info: info.iteration < 2, **kw)
    resumed = nac.train("Pendulum-v1", total_steps=4 * 512, resume=ck, **kw)
    assert resumed.policy.params.tobytes() == four.policy.params.tobytes()
    with pytest.raises(nac.NacError, match="baseline_features"):
        nac.train("Pendulum-v1", total_steps=1024, **dict(kw, baseline_features=-1))
    with pytest.raises(TypeError, match="baseline_features"):
        nac.train("Pendulum-v1", total_steps=1024, **dict(kw, baseline_features=2.5))
    # the MLP critic has no Fourier features: asking for both is refused, not ignored
    with pytest.raises(nac.NacError, match="baseline_features"):
        nac.train("Pendulum-v1", total_steps=1024, **dict(kw, baseline="mlp"))


def test_the_concurrent_baseline_fit_gives_the_same_run_and_reports_every_fit(tmp_path):
    # the MLP policy and critic (the defaults) on a small batch: the fit on a second thread
    # while the next batch is collected gives the bits of the fit in place
    kw = dict(seed=5, **SMALL)
    here = nac.train("Pendulum-v1", total_steps=4 * 512, concurrent_baseline=False, **kw)
    beside = nac.train("Pendulum-v1", total_steps=4 * 512, concurrent_baseline=True, **kw)
    assert beside.policy.params.tobytes() == here.policy.params.tobytes()
    timing = {"env_seconds", "learner_seconds", "update_seconds", "solve_seconds", "wall_seconds", "baseline_seconds"}
    strip = lambda h: [{k: v for k, v in r.items() if k not in timing} for r in h]
    assert strip(beside.history) == strip(here.history)
    # every row learns how its fit went, the last one's too (joined at the end of the run)
    for res in (here, beside):
        assert [r["baseline_fitted"] for r in res.history] == [True] * 4
        assert all(r["baseline_seconds"] > 0.0 for r in res.history)
    # a checkpoint taken while a fit is in flight holds the fitted baseline: resuming
    # continues to the uninterrupted run's bits
    ck = tmp_path / "beside.ckpt"
    nac.train("Pendulum-v1", total_steps=4 * 512, concurrent_baseline=True, checkpoint=ck, checkpoint_every=2,
              callback=lambda info: info.iteration < 2, **kw)
    resumed = nac.train("Pendulum-v1", total_steps=4 * 512, concurrent_baseline=True, resume=ck, **kw)
    assert resumed.policy.params.tobytes() == here.policy.params.tobytes()
    assert [r["baseline_fitted"] for r in resumed.history] == [True] * 4
    assert nac.batch.default_hyperparams()["concurrent_baseline"] in (True, False)
    with pytest.raises(nac.ConfigError, match="concurrent_baseline"):
        nac.train("Pendulum-v1", total_steps=1024, concurrent_baseline="yes", **kw)
    with pytest.raises(nac.ConfigError, match="concurrent_baseline"):
        nac.train("Pendulum-v1", learner="reinforce", total_steps=1024, concurrent_baseline=True)


def test_an_mlp_critic_is_an_option_that_fits_resumes_and_refuses_unknown_kinds(tmp_path):
    kw = dict(seed=3, baseline="mlp", **SMALL)
    full = nac.train("Pendulum-v1", total_steps=4 * 512, **kw)
    ev = [r["baseline_explained_variance"] for r in full.history]
    # a zero critic first, then one fitted on earlier batches that predicts a new batch
    # better than a constant (0.38 at the second batch; the Adam-fitted critic is still on
    # its early plateau after four small batches, so no stronger claim is made here — the
    # fit itself is tested in Rust, mlp_baseline.rs)
    assert ev[0] <= 0.0 and max(ev[1:]) > 0.3 and all(np.isfinite(ev)), ev
    # every fit succeeded (a failed one is reported as False: nac-algo's tests inject one)
    assert [r["baseline_fitted"] for r in full.history] == [True] * 4
    linear = nac.train("Pendulum-v1", total_steps=4 * 512, **dict(kw, baseline="linear"))
    assert linear.policy.params.tobytes() != full.policy.params.tobytes()
    ck = tmp_path / "mlp-critic.ckpt"
    nac.train("Pendulum-v1", total_steps=4 * 512, checkpoint=ck, checkpoint_every=2,
              callback=lambda info: info.iteration < 2, **kw)
    resumed = nac.train("Pendulum-v1", total_steps=4 * 512, resume=ck, **kw)
    assert resumed.policy.params.tobytes() == full.policy.params.tobytes()
    with pytest.raises(nac.ConfigError, match="baseline"):
        nac.train("Pendulum-v1", total_steps=1024, **dict(kw, baseline="gp"))
