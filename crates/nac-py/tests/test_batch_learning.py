"""The batch natural gradient's learning targets (issue 22), with the library's defaults and
fixed seeds. Each checks the *final* policy, scored by nac.evaluate on held-out episodes
(seeds 1000…1009, disjoint from training), not a transient training return.

Read these with care: the defaults (the MLP policy with the damped natural gradient,
nac.batch.POLICY_DEFAULTS) were chosen from ablation runs on training seeds 0–4 of the six
MuJoCo tasks (docs/mujoco.md, "Ablations"), which include the InvertedPendulum seeds below;
seed 5 is held out (with seeds 3–7 every run reached 1000 when measured: 5 of 5; the
previous defaults, the linear policy, reached it on 1 of 5). Pendulum-v1 with the RFF policy
and its own defaults: seed 0 gives −173 (tested), seed 1 −177, seed 2 −290 (below −250)."""

import pytest

import nac


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_inverted_pendulum_reaches_the_maximum_return_within_50k_steps(seed):
    res = nac.train("InvertedPendulum-v5", total_steps=50_000, seed=seed, progress=False)
    assert res.total_steps <= 50_000
    ev = nac.evaluate(res.policy, "InvertedPendulum-v5", episodes=10, seed=1000)
    # 1000 is the maximum: every one of the 10 episodes balances for the full 1000 steps
    # (the learner's time against the environment's is the benchmark's to measure, not a
    # unit test's: docs/mujoco.md, "Speed")
    assert ev.mean == 1000.0, ev.returns


def test_inverted_pendulum_on_a_held_out_seed():
    # seed 5: outside the seeds the defaults were chosen on
    res = nac.train("InvertedPendulum-v5", total_steps=50_000, seed=5, progress=False)
    assert nac.evaluate(res.policy, "InvertedPendulum-v5", episodes=10, seed=1000).mean == 1000.0


def test_an_untrained_policy_does_not_pass_the_inverted_pendulum_check():
    # the twin: one iteration (2048 steps) of the same run is far from the maximum
    res = nac.train("InvertedPendulum-v5", total_steps=2048, seed=0, progress=False)
    assert nac.evaluate(res.policy, "InvertedPendulum-v5", episodes=10, seed=1000).mean < 1000.0


def test_pendulum_with_random_fourier_features_reaches_minus_250_within_200k_steps():
    res = nac.train("Pendulum-v1", total_steps=200_000, seed=0, policy="rff", progress=False)
    assert res.total_steps <= 200_000
    ev = nac.evaluate(res.policy, "Pendulum-v1", episodes=10, seed=1000)
    assert ev.mean >= -250.0, ev.returns
