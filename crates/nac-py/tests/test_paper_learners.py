"""The paper's learners on the batch learner's policies: ``nac.train(env, "episodic_nac" | "nac",
policy="linear" | "rff", …)`` runs, returns a ``nac.Policy`` that acts and round-trips through
its file, and a per-update history. (Learning itself: the Rust test
crates/nac-algo/tests/paper_learners_on_batch_policies.rs.)"""

import math

import gymnasium as gym
import numpy as np
import pytest

import nac

# Pendulum-v1: 200-step episodes, θ = [W (1 × 4), log σ]: episodic NAC's least number of
# rollouts is dim θ + 2 = 7; 10 rollouts are 2000 steps an update
BUDGET = {"episodic_nac": dict(total_steps=1000 + 3 * 2000, rollouts_per_update=10),
          "nac": dict(total_steps=1000 + 3000)}


@pytest.mark.parametrize("learner", ["episodic_nac", "nac"])
def test_a_paper_learner_trains_a_batch_policy_that_acts_and_round_trips(learner, tmp_path):
    res = nac.train("Pendulum-v1", learner, policy="linear", seed=0, **BUDGET[learner])
    assert isinstance(res, nac.PaperTrainResult) and res.learner == learner
    assert res.termination == "step_budget", res.detail
    assert res.normalizer_steps == 1000 and res.total_steps >= BUDGET[learner]["total_steps"]
    assert res.total_updates >= 1 and len(res.history) == res.total_updates
    steps = [r["step"] for r in res.history]
    assert steps[0] > 1000 and all(b > a for a, b in zip(steps, steps[1:]))
    assert all(r["env_seconds"] >= 0 and r["learner_seconds"] >= 0 for r in res.history)
    assert any(r["episodes"] > 0 and math.isfinite(r["mean_return"]) for r in res.history)

    pi = res.policy
    assert isinstance(pi, nac.Policy) and pi.kind == "linear" and (pi.obs_dim, pi.action_dim) == (3, 1)
    # learned: the mean weights moved from 0; the normalization is the initial batch's
    assert np.any(pi.params[:4] != 0.0)
    assert np.all(pi.obs_var > 0) and np.all(np.isfinite(pi.obs_mean))
    obs = np.random.default_rng(1).uniform(-1.0, 1.0, size=(32, 3)) * [1.0, 1.0, 8.0]
    a = pi.act(obs)
    assert a.shape == (32, 1) and np.all(np.isfinite(a))
    assert pi.act(obs[0]).tobytes() == a[0].tobytes()
    path = tmp_path / f"{learner}.nacpol"
    pi.save(path)
    back = nac.load_policy(path)
    assert back == pi and back.act(obs).tobytes() == a.tobytes()
    assert nac.evaluate(back, "Pendulum-v1", episodes=1, seed=0).returns.shape == (1,)


def test_the_run_is_determined_by_the_seed_and_the_callback_can_stop_it():
    env = gym.make("Pendulum-v1")
    kw = dict(policy="rff", features=5, total_steps=600 + 2 * 1800, normalizer_steps=600,
              rollouts_per_update=9, horizon=200)
    seen = []

    def cb(info):
        seen.append(info["update"])
        assert isinstance(info["policy"], nac.Policy) and info["row"]["step"] == info["steps"]
        return info["update"] < 1

    a = nac.train(env, "episodic_nac", seed=4, **kw)
    b = nac.train(env, "episodic_nac", seed=4, callback=cb, **kw)
    assert a.policy.kind == "rff" and a.total_updates == 2
    assert b.termination == "stopped" and seen == [1] and b.total_updates == 1
    np.testing.assert_array_equal(a.history[0]["estimated_j"], b.history[0]["estimated_j"])
    c = nac.train(env, "episodic_nac", seed=5, **kw)
    assert a.policy == nac.train(env, "episodic_nac", seed=4, **kw).policy and c.policy != a.policy


def test_bad_settings_of_the_batch_policy_path_are_named():
    with pytest.raises(nac.ConfigError, match="policy: only"):
        nac.train("Pendulum-v1", "reinforce", policy="linear", total_steps=5000)
    with pytest.raises(nac.ConfigError, match="features"):
        nac.train("Pendulum-v1", "nac", policy="linear", features="affine", total_steps=5000)
    with pytest.raises(nac.ConfigError, match="policy"):
        nac.train("Pendulum-v1", "nac", policy="mlp", total_steps=5000)
    with pytest.raises(nac.ConfigError, match="normalizer_steps"):
        nac.train("Pendulum-v1", "nac", policy="linear", total_steps=1000)
    with pytest.raises(nac.UnsupportedSpaceError, match="action space"):
        nac.train("CartPole-v1", "nac", policy="linear", total_steps=5000)
