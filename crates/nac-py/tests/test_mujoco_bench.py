"""The MuJoCo benchmark harness's pure parts (benchmarks/mujoco/): the IQM and the stratified
bootstrap against hand-computed and exactly enumerated cases, the trial keys, shards,
atomic trial directories and resumption, and the table's cells. No torch, no MuJoCo: numpy
only, a few seconds. Each check is also run on an injected fault (its twin) that it must
catch."""

import itertools
import json
import os
import pathlib
import sys

import numpy as np
import pytest

from conftest import ROOT

sys.path.insert(0, str(ROOT / "benchmarks" / "mujoco"))

import bench  # noqa: E402
import plan  # noqa: E402
import report  # noqa: E402
import stats  # noqa: E402
import store  # noqa: E402


# ---- IQM ---------------------------------------------------------------------------------


def iqm_is_right(f) -> bool:
    # hand-computed: sorted [1 2 3 4 5 7 8 100], drop 2 each side -> (3+4+5+7)/4 = 4.75
    ok = f([1, 2, 3, 4, 5, 100, 7, 8]) == 4.75
    ok &= f([3, 1, 2]) == 2.0  # n < 4: nothing dropped, the mean
    ok &= f([10, 0, 1, 2, -50]) == 1.0  # n = 5: drop 1 each side -> (0+1+2)/3
    ok &= f([0, 1, 3, 10]) == 2.0
    return bool(ok)


def test_iqm_hand_computed():
    assert iqm_is_right(stats.iqm)


def test_iqm_twin_wrong_trimming_is_caught():
    def trims_too_much(x):
        a = np.sort(x)
        k = len(a) // 4 + 1
        return float(a[k : len(a) - k].mean()) if len(a) > 2 * k else float(np.median(a))

    assert not iqm_is_right(trims_too_much)
    assert not iqm_is_right(lambda x: float(np.median(x)))
    assert not iqm_is_right(lambda x: float(np.mean(x)))


def test_iqm_of_nothing_is_an_error():
    with pytest.raises(ValueError):
        stats.iqm([])


# ---- bootstrap ---------------------------------------------------------------------------

X = [0.0, 1.0, 3.0, 10.0]


def exact_distribution():
    """All 4^4 equally likely resamples of X, each scored by the mean of its middle two
    (the IQM of four values, computed here by another route)."""
    counts = {}
    for idx in itertools.product(range(4), repeat=4):
        r = sorted(X[i] for i in idx)
        v = (r[1] + r[2]) / 2
        counts[v] = counts.get(v, 0) + 1
    return {v: c / 256 for v, c in counts.items()}


def bootstrap_matches_exact(resamples=4000) -> bool:
    values = stats.bootstrap_distribution([X], stats.iqm, resamples=resamples)
    exact = exact_distribution()
    for v, p in exact.items():
        freq = float(np.mean(values == v))
        sd = (p * (1 - p) / resamples) ** 0.5
        if abs(freq - p) > 5 * sd:  # 5 sigma at a fixed seed
            return False
    return set(np.unique(values)) <= set(exact)


def test_bootstrap_distribution_matches_exact_enumeration():
    assert exact_distribution()[0.0] == 13 / 256  # hand check of one entry: 1 + 4·3 resamples
    assert bootstrap_matches_exact()
    # the exact 2.5% and 97.5% quantiles are 0 and 10 (P(0) = P(10) = 13/256 > 2.5%)
    point, lo, hi = stats.stratified_bootstrap_ci([X], stats.iqm, resamples=4000)
    assert (point, lo, hi) == (2.0, 0.0, 10.0)


def test_bootstrap_twin_without_replacement_is_caught(monkeypatch):
    monkeypatch.setattr(stats, "_resample", lambda rng, s: rng.permutation(s))
    assert not bootstrap_matches_exact()


def test_stratified_resamples_each_task_on_its_own(monkeypatch):
    # two tasks of two seeds: every stratified resample pools two 0s and two 1s, so the IQM
    # (mean of the middle two of four) is always 0.5
    strata = [[0.0, 0.0], [1.0, 1.0]]
    assert stats.stratified_bootstrap_ci(strata, resamples=500) == (0.5, 0.5, 0.5)

    # twin: resampling the pooled values, ignoring the strata, gives other values
    def pooled(strata, stat=stats.iqm, resamples=500, seed=stats.BOOTSTRAP_SEED):
        return stats.bootstrap_distribution([np.concatenate([np.asarray(s) for s in strata])], stat, resamples, seed)

    assert np.ptp(pooled(strata)) > 0


def test_bootstrap_is_a_function_of_the_data():
    a = stats.stratified_bootstrap_ci([[1.0, 5.0, 2.0, 8.0, 3.0]], resamples=300)
    b = stats.stratified_bootstrap_ci([[1.0, 5.0, 2.0, 8.0, 3.0]], resamples=300)
    assert a == b and a[1] <= a[0] <= a[2]


# ---- plan, keys, shards ------------------------------------------------------------------


def test_trpo_hyperparameters_are_the_zoo_mujoco_defaults():
    hp = plan.trpo_hyperparams("Hopper-v5")
    assert (hp["n_envs"], hp["n_steps"], hp["batch_size"], hp["cg_max_steps"], hp["n_critic_updates"]) == (2, 1024, 128, 25, 20)
    assert plan.trpo_hyperparams("HalfCheetah-v5")["target_kl"] == 0.04
    assert plan.trpo_hyperparams("Swimmer-v5")["gamma"] == 0.9999
    assert "target_kl" not in hp and hp["gamma"] == 0.99
    with pytest.raises(ValueError):
        plan.trpo_hyperparams("Ant-v5")


def test_keys_are_stable_and_distinguish_trials():
    t = plan.Trial("trpo", "InvertedPendulum-v5", 300_000, 0, plan.trpo_hyperparams("InvertedPendulum-v5"))
    # the committed results are filed under this key: changing the protocol, the
    # hyperparameters or the key's recipe must be deliberate (it reruns everything)
    assert t.key == "03e7e632596adf92405fa90b"
    assert t.name == "trpo-InvertedPendulum-v5-300k-s0-03e7e632596adf92405fa90b"
    other = plan.Trial("trpo", "InvertedPendulum-v5", 300_000, 1, t.hyperparams)
    assert other.key != t.key
    hp = dict(t.hyperparams, n_steps=2048)
    assert plan.Trial("trpo", "InvertedPendulum-v5", 300_000, 0, hp).key != t.key


def test_plan_order_and_shards_partition_it():
    trials = plan.plan()
    assert len(trials) == 6 * 5
    assert [t.task for t in trials[:5]] == ["InvertedPendulum-v5"] * 5  # cheapest first
    shards = [plan.shard_of(trials, i, 4) for i in range(4)]
    names = [t.name for s in shards for t in s]
    assert sorted(names) == sorted(t.name for t in trials) and len(set(names)) == len(trials)
    assert plan.parse_shard("2/3") == (2, 3)
    for bad in ("3/3", "-1/2", "1", "a/b", "0/0"):
        with pytest.raises(ValueError):
            plan.parse_shard(bad)


# ---- trial directories and resumption ------------------------------------------------------


def fake_rows(budget, seed):
    return [
        {"step": c, "at_step": c + 2, "eval_mean": float(seed * 10 + c / 50_000), "eval_returns": [float(seed)] * 10,
         "wall_s": 1.0, "env_s": 0.5, "learner_s": 0.5, "eval_s": 0.1}
        for c in range(0, budget + 1, 50_000)
    ]


@pytest.fixture
def fake_runner(monkeypatch):
    calls = []

    def run(trial, progress=None):
        calls.append(trial.name)
        if os.environ.get("FAKE_FAIL") == trial.name:
            raise KeyboardInterrupt  # as a kill in the middle of this trial
        return {"rows": fake_rows(trial.budget, trial.seed), "steps": trial.budget + 1000, "totals": {"wall_s": 2.0, "env_s": 1.5, "learner_s": 0.5, "eval_s": 0.2}}

    monkeypatch.setattr(bench, "runner", lambda learner: run)
    monkeypatch.setattr(bench, "learner_hyperparams", lambda: {"trpo": plan.trpo_hyperparams})
    return calls


def run_cli(out, *extra):
    return bench.main(["run", "--out", str(out), "--learner", "trpo", "--task", "InvertedPendulum-v5,Reacher-v5", *extra])


def test_resume_runs_only_what_is_unfinished(tmp_path, fake_runner, monkeypatch):
    trials = [t for t in plan.plan() if t.task in ("InvertedPendulum-v5", "Reacher-v5")]
    # a kill in the middle of the third trial: nothing of it is on disk
    monkeypatch.setenv("FAKE_FAIL", trials[2].name)
    with pytest.raises(KeyboardInterrupt):
        run_cli(tmp_path)
    runs = tmp_path / "runs"
    assert sorted(p.name for p in runs.iterdir()) == sorted(t.name for t in trials[:2])
    # a process killed while writing left a temporary directory (its pid is dead)
    leftover = runs / f".tmp-{trials[3].name}-999999999"
    leftover.mkdir()
    (leftover / "curve.csv").write_text("step,eval_mean\n0,")
    assert not store.is_finished(runs, trials[3].name)
    monkeypatch.delenv("FAKE_FAIL")
    fake_runner.clear()
    assert run_cli(tmp_path) == 0
    assert fake_runner == [t.name for t in trials[2:]]  # the finished two were not rerun
    assert not leftover.exists()
    assert sorted(p.name for p in runs.iterdir()) == sorted(t.name for t in trials)
    fake_runner.clear()
    assert run_cli(tmp_path) == 0 and fake_runner == []  # nothing left to do
    meta = json.loads((runs / trials[0].name / "trial.json").read_text())
    assert meta["key"] == trials[0].key and meta["seed"] == trials[0].seed


def test_shards_together_run_everything_once(tmp_path, fake_runner):
    for i in range(3):
        assert run_cli(tmp_path, "--shard", f"{i}/3") == 0
    # two tasks, five TRPO seeds each: every trial once
    assert len(fake_runner) == 10 and len(set(fake_runner)) == 10


def test_a_live_writers_temporary_directory_is_left_alone(tmp_path):
    live = tmp_path / f".tmp-x-{os.getppid()}"
    live.mkdir()
    dead = tmp_path / ".tmp-x-999999999"
    dead.mkdir()
    assert store.clean_leftovers(tmp_path, "x") == [dead]
    assert live.exists()


def test_a_finished_trial_is_never_overwritten(tmp_path):
    store.write_trial(tmp_path, "t", {"trial.json": json.dumps({"name": "t"})})
    with pytest.raises(FileExistsError):
        store.write_trial(tmp_path, "t", {"trial.json": "{}"})
    with pytest.raises(ValueError):
        store.write_trial(tmp_path, "u", {"curve.csv": ""})
    assert [m["name"] for m in store.finished_trials(tmp_path)] == ["t"]


def test_curve_round_trips(tmp_path):
    rows = fake_rows(100_000, 3)
    (tmp_path / "c.csv").write_text(store.curve_text(rows))
    back = store.read_curve(tmp_path / "c.csv")
    assert [r["eval_mean"] for r in back] == [r["eval_mean"] for r in rows]
    assert back[1]["eval_returns"] == [3.0] * 10 and back[1]["at_step"] == 50_002


# ---- the table ---------------------------------------------------------------------------


def meta(learner, task, budget, seed, independent=False):
    return {"learner": learner, "task": task, "budget": budget, "seed": seed, "budget_independent": independent}


def test_score_at_reads_off_only_budget_independent_runs():
    rows = fake_rows(1_000_000, 1)
    assert report.score_at(meta("nac", "Hopper-v5", 1_000_000, 1), rows, 1_000_000) == rows[-1]["eval_mean"]
    assert report.score_at(meta("nac", "Hopper-v5", 1_000_000, 1), rows, 300_000) is None
    assert report.score_at(meta("nac", "Hopper-v5", 1_000_000, 1, True), rows, 300_000) == rows[6]["eval_mean"]
    assert report.score_at(meta("trpo", "Hopper-v5", 300_000, 1), fake_rows(300_000, 1), 1_000_000) is None


def test_table_cells_and_missing_cells():
    trials = [(meta("trpo", "Hopper-v5", 300_000, s), fake_rows(300_000, s)) for s in range(4)]
    rows = report.table(trials, resamples=200)
    hop = next(r for r in rows if r["task"] == "Hopper-v5")
    c = hop[("trpo", 300_000)]
    # final evals are 10·s + 6 for s = 0..3: the IQM drops one each side -> (16 + 26)/2
    assert c["n"] == 4 and c["iqm"] == 21.0 and c["lo"] <= 21.0 <= c["hi"]
    assert hop[("nac", 300_000)]["n"] == 0 and hop["published_trpo_1m"] == 3372
    md = report.table_markdown(rows)
    assert "| Hopper-v5 | 21.0 [" in md and "— |" in md


def test_the_doc_blocks_are_replaced_and_nothing_else(tmp_path):
    doc = "intro\n<!-- table:start -->\nold\n<!-- table:end -->\nmiddle\n<!-- walltime:start -->\n<!-- walltime:end -->\nend\n"
    assert report.splice(doc, "table", "NEW\n") == doc.replace("old\n", "NEW\n")
    with pytest.raises(ValueError):
        report.splice("no markers", "table", "x")


def test_speed_table_compares_the_same_steps():
    def rows(wall, env):
        f = [r["step"] / 300_000 for r in fake_rows(1_000_000, 0)]
        return [dict(r, wall_s=wall * x, env_s=env * x, learner_s=(wall - env) * x) for r, x in zip(fake_rows(1_000_000, 0), f)]

    trials = [(meta("trpo", "Swimmer-v5", 300_000, 0), [r for r in rows(900.0, 300.0) if r["step"] <= 300_000]),
              (meta("nac", "Swimmer-v5", 1_000_000, 0, True), rows(150.0, 140.0))]
    md = report.speed_markdown(trials)
    line = next(ln for ln in md.splitlines() if ln.startswith("| Swimmer-v5"))
    # TRPO: 900 s, learner/env (900-300)/300 = 2; nac at its 300k row: 150 s, 10/140; ratio 1/6
    assert line == "| Swimmer-v5 | 900 (n=1) | 2.00 | 150 (n=1) | 0.07 | 0.17 |"


def test_the_nac_adapter_evaluates_every_checkpoint_even_after_a_short_last_batch(monkeypatch):
    """ours.py against a stand-in for nac.train that, like the real one, makes only full
    batches (3 × 40 000 = 120 000 of a 150 000 budget) and calls back after each: the
    checkpoints 0, 50k, 100k are evaluated in the callbacks, 150k (which the last batch falls
    short of) with the final policy. Pendulum-v1 stands in for MuJoCo."""
    import types

    import ours

    class Policy:
        def __init__(self, k):
            self.k = k

        def act(self, obs):
            return np.array([self.k])

    calls = []

    def train(env, *, total_steps, seed, callback, progress):
        calls.append((env, total_steps, seed, progress))
        for i in range(1, total_steps // 40_000 + 1):
            callback(types.SimpleNamespace(step=40_000 * i, policy=Policy(0.1 * i), env_seconds=float(i)))
        return types.SimpleNamespace(policy=Policy(-0.5), history=[{}] * 3)

    monkeypatch.setitem(sys.modules, "nac", types.SimpleNamespace(train=train))
    out = ours.run(plan.Trial("nac", "Pendulum-v1", 150_000, 0, {}))
    rows = out["rows"]
    assert calls == [("Pendulum-v1", 150_000, 0, False)]
    assert [r["step"] for r in rows] == [0, 50_000, 100_000, 150_000]
    assert [r["at_step"] for r in rows] == [40_000, 80_000, 120_000, 120_000]
    assert out["steps"] == 120_000 and out["budget_independent"]
    assert all(len(r["eval_returns"]) == 10 for r in rows)
    # 150k is scored with the final policy (torque -0.5), not the last callback's (0.3)
    assert rows[3]["eval_mean"] != rows[2]["eval_mean"]
    assert [r["env_s"] for r in rows] == [1.0, 2.0, 3.0, 3.0]


def test_targets_are_stated_from_the_cells():
    def at(v, budget):
        return [dict(r, eval_mean=v, wall_s=r["step"] / 1000, env_s=r["step"] / 2000, learner_s=r["step"] / 2000) for r in fake_rows(budget, 0)]

    trials = [(meta("trpo", "Hopper-v5", 300_000, 0), at(100.0, 300_000)),
              (meta("nac", "Hopper-v5", 1_000_000, 0, True), at(50.0, 1_000_000)),
              (meta("trpo", "Swimmer-v5", 300_000, 0), at(10.0, 300_000)),
              (meta("nac", "Swimmer-v5", 1_000_000, 0, True), at(400.0, 1_000_000))]
    md = report.targets_markdown(report.table(trials, resamples=50), trials)
    assert "1 of the 2 tasks measured so far (ahead or equal: Swimmer-v5); behind: Hopper-v5; 4 task(s) not measured yet" in md
    assert "Swimmer-v5 at 1M ≥ published TRPO 359:** met (IQM 400, n=1)" in md
    assert "Hopper-v5 at 1M ≥ published TRPO 3372:** not met (IQM 50, n=1)" in md
    # learner/env = 1 (over 0.10) and the wall ratio 1 (over 1/3) on both tasks
    assert "0 of 2 measured tasks within; over: Swimmer-v5 1.00, Hopper-v5 1.00" in md
    # and the timings name the builds that made them (none recorded in these metas)
    assert "(the trials' own timings; nac trials run by commit unrecorded, TRPO's by unrecorded)" in md
    trials[1][0]["versions"] = {"commit": "abc1234"}
    md = report.targets_markdown(report.table(trials, resamples=50), trials)
    assert "nac trials run by commit abc1234, unrecorded, TRPO's by unrecorded" in md


def test_trials_of_an_old_plan_are_not_aggregated():
    planned = plan.plan()
    old = dict(meta("trpo", "Hopper-v5", 300_000, 0), key="not-a-current-key", name="old")
    now = dict(meta("trpo", "Hopper-v5", 300_000, 0), key=next(t.key for t in planned if t.task == "Hopper-v5" and t.seed == 0))
    other = dict(meta("nac", "Hopper-v5", 1_000_000, 0), key="whatever")  # learner not in this plan: kept
    kept, stale = report.current([(old, []), (now, []), (other, [])], planned)
    assert [m for m, _ in kept] == [now, other] and [m for m, _ in stale] == [old]


def test_the_status_counts_a_trial_only_under_its_own_key():
    """A finished run of the same learner, task, budget and seed made with other
    hyperparameters (e.g. older defaults) is stale: the status must not count it as the
    plan's trial (it did, matching on learner/task/budget/seed, and showed this project's
    runs of old defaults as finished)."""
    planned = [t for t in plan.plan() if t.task == "Hopper-v5"]
    key0 = next(t.key for t in planned if t.seed == 0)
    stale = dict(meta("trpo", "Hopper-v5", 300_000, 1), key="an-older-key")
    current = dict(meta("trpo", "Hopper-v5", 300_000, 0), key=key0)
    text = report.status_markdown([(stale, []), (current, [])], planned)
    assert "| trpo | Hopper-v5 | 300k | 1/5 |" in text, text


def test_a_trial_keyed_before_an_option_joined_the_defaults_runs_what_its_key_says(monkeypatch):
    """ours.run passes a trial's recorded defaults to nac.train; an option the package added
    to its defaults later (``baseline``, now "mlp" for the MLP policy) is passed at the value
    it had when the trial was keyed ("linear"; ``damping`` 0), and a recorded value is passed
    as it is."""
    import types

    import ours

    seen = []

    def train(env, *, total_steps, seed, callback, progress, **kw):
        seen.append(kw)
        callback(types.SimpleNamespace(step=total_steps, policy=types.SimpleNamespace(act=lambda o: np.zeros(1)), env_seconds=1.0))
        return types.SimpleNamespace(policy=types.SimpleNamespace(act=lambda o: np.zeros(1)), history=[{}])

    monkeypatch.setitem(sys.modules, "nac", types.SimpleNamespace(train=train))
    old = {"defaults": {"policy": "mlp", "ridge": 10.0}, "overrides": {"epsilon": 0.02}}
    new = {"defaults": {"policy": "mlp", "ridge": 0.0, "damping": 0.1, "baseline": "mlp"}}
    for hp in (old, new):
        ours.run(plan.Trial("nac", "Pendulum-v1", 50_000, 0, hp))
    assert seen == [
        {"policy": "mlp", "ridge": 10.0, "baseline": "linear", "damping": 0.0, "epsilon": 0.02},
        {"policy": "mlp", "ridge": 0.0, "damping": 0.1, "baseline": "mlp"},
    ]


def test_a_speed_only_default_does_not_change_a_trials_key(monkeypatch):
    """``concurrent_baseline`` joined the package's defaults after the benchmark's trials were
    keyed; it changes a run's speed, not its bits, so the key leaves it out and those trials
    stay the plan's (with it in the key, every trial of the plan went stale and the report
    showed no results for this project). A default that changes the run still changes it."""
    import types

    import ours

    base = {"policy": "mlp", "epsilon": 0.01}

    def keys(defaults):
        monkeypatch.setitem(sys.modules, "nac", types.SimpleNamespace(default_hyperparams=lambda task: dict(defaults)))
        monkeypatch.setattr(ours, "package_version", lambda: "0.1.0")
        return {t.key for t in plan.plan({"nac": ours.hyperparams}) if t.learner == "nac"}

    assert keys(dict(base, concurrent_baseline=True)) == keys(base) == keys(dict(base, concurrent_baseline=False))
    assert keys(dict(base, epsilon=0.02)).isdisjoint(keys(base))


def test_the_heldout_table_sets_the_chosen_seeds_beside_the_heldout_ones(monkeypatch, tmp_path):
    """ablate.heldout_table: a variant run on seeds 5–9 gets two rows, its returns on the
    seeds its choice was made on and on the held-out ones, each from its own seeds (never
    pooled); a variant without held-out trials gets none."""
    import ablate

    v = "baseline=mlp"
    finals = {
        tuple(ablate.REPORT_SEEDS): {(v, "Hopper-v5"): [1.0, 2.0, 3.0, 4.0, 5.0], ("defaults", "Hopper-v5"): [9.0]},
        tuple(ablate.HELD_OUT_SEEDS): {(v, "Hopper-v5"): [100.0, 100.0, 100.0]},
    }
    monkeypatch.setattr(ablate, "_finals", lambda runs, seeds: finals[tuple(seeds)])
    rows = [r for r in ablate.heldout_table(tmp_path).splitlines() if r.startswith(f"| {v} |")]
    hopper = 2 + plan.TASKS.index("Hopper-v5")
    cells = [r.split(" | ")[hopper] for r in rows]
    assert len(rows) == 2 and "(held out)" in rows[1]
    assert cells[0].startswith("3.0 [") and cells[0].endswith("(n=5)")
    assert cells[1] == "100.0 [100.0, 100.0] (n=3)"
    assert "| defaults |" not in ablate.heldout_table(tmp_path)


def test_the_versions_name_the_imported_native_build():
    import hashlib

    import nac._native

    with open(nac._native.__file__, "rb") as f:
        want = hashlib.sha256(f.read()).hexdigest()[:16]
    assert bench.versions()["nac_native_sha256"] == want
