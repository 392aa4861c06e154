"""The Rust learners on environments stepped from Python."""

import gymnasium as gym
import numpy as np
import pytest

import nac

# The Fig. 1 system with a fixed start: x' = x + u, r = −(0.5x² + 0.05u²), γ = 0.95
SCALAR = dict(A=[[1.0]], B=[[1.0]], Q=[[0.5]], R=[[0.05]], gamma=0.95, mu0=[0.3], S0=[[0.01]])


@pytest.mark.parametrize("learner,updates", [("episodic_nac", 150), ("nac", None)])
def test_a_learner_approaches_the_riccati_optimum_through_the_python_callback(learner, updates):
    # the learner only sees rewards through Gymnasium; the oracle's K* comes from the Riccati
    # solver and J from the Lyapunov equations: two routes to judge the learned gain
    env = gym.make("nac/LQR-v0", max_episode_steps=200, **SCALAR)
    oracle = env.unwrapped.oracle
    opt = oracle.optimal()
    kw = dict(max_updates=updates) if updates else dict(max_steps=20_000)
    res = nac.train(env, learner, seed=3, features="linear", gamma=0.95, gain=[[-0.2]], sigma=[0.3], **kw)
    assert res.termination in ("update_budget", "step_budget"), res.detail
    assert res.gain.shape == (1, 1) and res.gains.shape[0] == res.total_updates
    # episodic NAC's gain keeps moving with its sampled estimates: judge the mean over the
    # last third of the run
    k = res.gains[-max(1, res.total_updates // 3):].mean(axis=0)
    gap = lambda K: opt.J - oracle.expected_return(K, [0.0])
    assert gap(k) < 0.05 * gap(np.array([[-0.2]])), (k, opt.K)
    if learner == "nac":  # the online learner settles: its gain is K* to 2%
        assert abs(res.gain[0, 0] - opt.K[0, 0]) < 0.02 * abs(opt.K[0, 0])
    # and the curve is the per-update record
    assert np.all(np.diff(res.steps) > 0)


def test_training_is_determined_by_the_seed():
    env = gym.make("nac/LQR-v0", max_episode_steps=100, **SCALAR)
    a = nac.train(env, "episodic_nac", seed=7, features="linear", gamma=0.95, max_updates=5)
    b = nac.train(env, "episodic_nac", seed=7, features="linear", gamma=0.95, max_updates=5)
    c = nac.train(env, "episodic_nac", seed=8, features="linear", gamma=0.95, max_updates=5)
    np.testing.assert_array_equal(a.gains, b.gains)
    assert not np.array_equal(a.gains, c.gains)


def test_the_callback_sees_every_update_and_can_stop_the_run():
    env = gym.make("nac/LQR-v0", max_episode_steps=100, **SCALAR)
    seen = []

    def cb(info):
        seen.append((info["update"], info["gain"].copy()))
        return info["update"] < 3

    res = nac.train(env, "reinforce", seed=1, features="affine", gamma=0.95, max_updates=50, callback=cb)
    assert res.termination == "stopped" and [u for u, _ in seen] == [1, 2, 3]
    np.testing.assert_array_equal(seen[-1][1], res.gain)


class Exploding(gym.Env):
    observation_space = gym.spaces.Box(-1.0, 1.0, shape=(2,))
    action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        if self.t == 5:
            raise KeyError("the simulator broke")
        return np.zeros(2, dtype=np.float32), 0.0, False, False, {}


def test_an_exception_in_the_environment_reaches_the_caller_unchanged():
    with pytest.raises(KeyError, match="the simulator broke"):
        nac.train(Exploding(), "episodic_nac", seed=0, max_updates=3, horizon=10)


def test_bad_learner_settings_are_named():
    env = gym.make("nac/LQR-v0", max_episode_steps=50, **SCALAR)
    with pytest.raises(nac.ConfigError, match="learner"):
        nac.train(env, "ppo", max_updates=1)
    with pytest.raises(nac.ConfigError, match="max_updates, max_steps"):
        nac.train(env, "nac")
    with pytest.raises(nac.ConfigError, match="alpha"):
        nac.train(env, "nac", step="fixed", max_updates=1)
    with pytest.raises(nac.ConfigError, match="step"):
        nac.train(env, "nac", step="adam", max_updates=1)
    with pytest.raises(nac.NacError, match="gain: has shape"):
        nac.train(env, "nac", gain=[[1.0, 2.0, 3.0]], max_updates=1)
    with pytest.raises(nac.NacError, match="gamma"):
        nac.train(env, "nac", gamma=1.0, max_updates=1)
    with pytest.raises(nac.ConfigError, match="features"):
        nac.train(env, "nac", features="cubic", max_updates=1)
    with pytest.raises(nac.ConfigError, match="action space"):
        nac.train(gym.make("nac/TwoState-v0"), "nac", max_updates=1)
    with pytest.raises(TypeError, match="env"):
        nac.train("CartPole-v1", "nac", max_updates=1)
    with pytest.raises(nac.ConfigError, match="epsilon"):
        nac.train(env, "episodic_nac", epsilon=-1.0, max_updates=1)
