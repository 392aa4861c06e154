"""The MLP policy from Python (``policy="mlp"``, two tanh layers of ``hidden`` units): a short
run, its actions, the policy file and checkpoint + resume. (The score's finite-difference
tests are Rust's: crates/nac-policy/src/batch/.)"""

import numpy as np
import pytest

import nac

SMALL = dict(batch_steps=512, progress=False, policy="mlp", hidden=(8, 6))


def test_a_short_mlp_run_acts_finitely_and_its_file_round_trips_to_the_bits(tmp_path):
    res = nac.train("Pendulum-v1", total_steps=3 * 512, seed=3, **SMALL)
    pi = res.policy
    assert pi.kind == "mlp" and pi.hidden == (8, 6) and len(res.history) == 3
    # θ = [W (1 × 7), log σ, W₁ (8 × 3), b₁, W₂ᵀ (8 × 6), b₂]
    assert pi.params.shape == (7 + 1 + 24 + 8 + 48 + 6,) and np.all(np.isfinite(pi.params))
    assert all(np.isfinite(r["kl"]) and r["kl"] > 0 for r in res.history)
    obs = np.random.default_rng(0).normal(size=(64, 3)) * 3.0
    a = pi.act(obs)
    assert a.shape == (64, 1) and np.all(np.isfinite(a)) and np.ptp(a) > 0
    assert pi.act(obs[0]).tobytes() == a[0].tobytes()
    path = tmp_path / "mlp.nacpol"
    pi.save(path)
    back = nac.load_policy(path)
    assert back == pi and back.kind == "mlp" and back.hidden == (8, 6)
    assert back.act(obs).tobytes() == a.tobytes()
    assert nac.Policy.from_bytes(pi.to_bytes()).act(obs).tobytes() == a.tobytes()
    # the twin: another seed's policy acts differently (the comparison can fail)
    other = nac.train("Pendulum-v1", total_steps=3 * 512, seed=4, **SMALL).policy
    assert other.act(obs).tobytes() != a.tobytes()
    # a corrupt file is the named error
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 1
    (tmp_path / "bad").write_bytes(bytes(data))
    with pytest.raises(nac.PolicyFileError, match="corrupt"):
        nac.load_policy(tmp_path / "bad")
    # the linear policy has no layers
    lin = nac.train("Pendulum-v1", total_steps=512, seed=3, batch_steps=512, policy="linear", progress=False)
    assert lin.policy.kind == "linear" and lin.policy.hidden is None
    # and the MLP is the default policy, with its layers
    assert nac.train("Pendulum-v1", total_steps=512, seed=3, batch_steps=512, progress=False).policy.hidden == (64, 64)


def test_mlp_checkpoint_and_resume_give_the_bits_of_an_uninterrupted_run(tmp_path):
    kw = dict(seed=5, num_envs=2, **SMALL)
    full = nac.train("Pendulum-v1", total_steps=5 * 512, **kw)
    ck = tmp_path / "run.ckpt"
    part = nac.train("Pendulum-v1", total_steps=5 * 512, checkpoint=ck, checkpoint_every=2,
                     callback=lambda info: info.iteration < 3, **kw)
    assert part.termination == "stopped" and len(part.history) == 3
    resumed = nac.train("Pendulum-v1", total_steps=5 * 512, resume=ck, **kw)
    assert len(resumed.history) == 5
    assert resumed.policy.params.tobytes() == full.policy.params.tobytes()
    assert resumed.policy == full.policy
    keys = ["step", "mean_return", "kl", "entropy", "step_norm"]
    assert [[r[k] for k in keys] for r in resumed.history] == [[r[k] for k in keys] for r in full.history]
    # the twin: another seed does not give these bits
    other = nac.train("Pendulum-v1", total_steps=5 * 512, **dict(kw, seed=6))
    assert other.policy.params.tobytes() != full.policy.params.tobytes()


def test_bad_mlp_settings_are_named_errors():
    with pytest.raises(nac.ConfigError, match="hidden"):
        nac.train("Pendulum-v1", total_steps=512, **dict(SMALL, hidden=(8,)))
    with pytest.raises(nac.ConfigError, match="hidden"):
        nac.train("Pendulum-v1", total_steps=512, **dict(SMALL, hidden="64"))
    with pytest.raises(nac.NacError, match="hidden"):
        nac.train("Pendulum-v1", total_steps=512, **dict(SMALL, hidden=(0, 4)))
    with pytest.raises(nac.ConfigError, match="'linear', 'rff' or 'mlp'"):
        nac.train("Pendulum-v1", total_steps=512, policy="cnn", batch_steps=512, progress=False)


def test_the_analytic_fisher_of_the_mlp_runs_and_is_not_the_empirical_one():
    # the linear policy's step settings (the MLP's defaults damp the solve: damping 0.1)
    kw = dict(SMALL, seed=4, backtracking=True, **nac.batch.POLICY_DEFAULTS["linear"])
    del kw["fisher"]
    emp = nac.train("Pendulum-v1", total_steps=4 * 512, fisher="empirical", **kw)
    ana = nac.train("Pendulum-v1", total_steps=4 * 512, fisher="analytic", **kw)
    assert len(ana.history) == 4 and np.all(np.isfinite(ana.policy.params))
    # the same batches up to the first step; the step differs with the Fisher
    assert ana.history[0]["mean_return"] == emp.history[0]["mean_return"]
    assert ana.policy.params.tobytes() != emp.policy.params.tobytes()
    # with backtracking every step keeps the sampled KL within 1.5 ε (without it, an exact
    # solve with the small default ridge overshoots: KL 2.7-12.6 against ε = 0.05 here)
    eps = kw["epsilon"]
    assert all(r["kl"] <= 1.5 * eps for r in ana.history if r["stepped"])
    assert any(r["stepped"] for r in ana.history)


def test_a_subsampled_fisher_is_an_option_of_the_mlps_analytic_fisher():
    kw = dict(SMALL, seed=4, fisher="analytic")
    every = nac.train("Pendulum-v1", total_steps=3 * 512, **kw)
    sub = nac.train("Pendulum-v1", total_steps=3 * 512, fisher_subsample=4, **kw)
    assert np.all(np.isfinite(sub.policy.params))
    # the same first batch, another Fisher for its step (the Rust tests check which one)
    assert sub.history[0]["mean_return"] == every.history[0]["mean_return"]
    assert sub.policy.params.tobytes() != every.policy.params.tobytes()
    with pytest.raises(nac.NacError, match="fisher_subsample"):
        nac.train("Pendulum-v1", total_steps=512, batch_steps=512, policy="linear", fisher_subsample=2, progress=False)
    with pytest.raises(nac.NacError, match="fisher_subsample"):
        nac.train("Pendulum-v1", total_steps=512, fisher_subsample=0, **kw)


def test_an_absolute_damping_adds_to_the_relative_ridge_and_is_reported():
    kw = dict(SMALL, seed=4, fisher="analytic", ridge=10.0)
    plain = nac.train("Pendulum-v1", total_steps=2 * 512, damping=0.0, **kw)
    damped = nac.train("Pendulum-v1", total_steps=2 * 512, damping=0.5, **kw)
    # the same first batch and Fisher: the reported λ differs by the damping alone
    first, second = plain.history[0], damped.history[0]
    assert second["mean_return"] == first["mean_return"]
    assert first["damping"] > 0 and abs(second["damping"] - first["damping"] - 0.5) <= 1e-12
    assert damped.policy.params.tobytes() != plain.policy.params.tobytes()
    for bad in (-0.1, float("nan")):
        with pytest.raises(nac.NacError, match="damping"):
            nac.train("Pendulum-v1", total_steps=512, damping=bad, **kw)


def test_a_damped_step_predicts_less_than_epsilon():
    kw = dict(SMALL, seed=4, fisher="analytic", damping=0.5, epsilon=0.01)
    plain = nac.train("Pendulum-v1", total_steps=512, **kw)
    damped = nac.train("Pendulum-v1", total_steps=512, damped_step=True, **kw)
    a, b = plain.history[0], damped.history[0]
    assert a["damping"] == b["damping"] and abs(a["predicted_kl"] - 0.01) <= 1e-12
    # the same w, a shorter step: its predicted KL scales with the squared length
    assert b["step_norm"] < a["step_norm"]
    assert abs(b["predicted_kl"] / a["predicted_kl"] - (b["step_norm"] / a["step_norm"]) ** 2) <= 1e-9


def test_an_orthogonal_init_draws_scaled_semi_orthogonal_layers():
    kw = dict(SMALL, seed=4)
    ortho = nac.train("Pendulum-v1", total_steps=512, mlp_init="orthogonal", **kw)
    lecun = nac.train("Pendulum-v1", total_steps=512, **kw)
    assert ortho.policy.params.tobytes() != lecun.policy.params.tobytes()
    assert np.all(np.isfinite(ortho.policy.params))
    with pytest.raises(nac.ConfigError, match="mlp_init"):
        nac.train("Pendulum-v1", total_steps=512, mlp_init="xavier", **kw)


def test_one_thread_and_two_give_the_same_run():
    """The update's passes over a batch run in two halves of the rows on rayon's pool; with a
    pool of one thread (RAYON_NUM_THREADS=1, a process of its own: the pool's size is fixed
    when it starts) and of two, the trained policy is the same to the bit (batches of 1 024
    rows, past the split's 256; without the concurrent fit in one, with it in the other)."""
    import os
    import subprocess
    import sys

    code = (
        "import sys, numpy as np, nac\n"
        "res = nac.train('Pendulum-v1', total_steps=4096, seed=2, progress=False, batch_steps=1024,"
        " concurrent_baseline=sys.argv[1] == '1')\n"
        "print(np.asarray(res.policy.params, dtype=np.float64).tobytes().hex())\n"
    )
    runs = []
    for threads, concurrent in (("1", "0"), ("2", "1")):
        env = dict(os.environ, RAYON_NUM_THREADS=threads)
        out = subprocess.run([sys.executable, "-c", code, concurrent], env=env, capture_output=True, text=True, check=True)
        runs.append(out.stdout.strip().splitlines()[-1])
    # the MLP's thousands of parameters, 16 hex digits each (not an empty or failed run)
    assert len(runs[0]) > 16 * 4000
    assert runs[0] == runs[1]
