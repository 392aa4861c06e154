"""``nac.tune``: sweeps from Python and on a real local Ray instance (``ray.init`` with 2
CPUs). The trial directories that Ray writes are those of ``cargo xtask sweep`` (another
program), byte for byte, so the aggregates agree; the trainable reports every recorded
update; mapping Tune configs back to sweep trials covers every trial once."""

import csv
import pathlib

import pytest

import nac
import nac.tune
from conftest import ROOT, cargo

ray = pytest.importorskip("ray")


def tiny_sweep(tmp_path: pathlib.Path) -> pathlib.Path:
    """The shipped fig2-alpha sweep on a tiny grid: 2 step sizes × 2 samples per update × 2
    seeds, 4 000 steps (the axes, one of them inside an inline table, are the shipped ones)."""
    text = (ROOT / "docs" / "sweeps" / "fig2-alpha.toml").read_text()
    text = text.replace("max_steps = 36000", "max_steps = 4000").replace("seeds = 10", "seeds = 2")
    text = text.replace('"algorithm.alpha" = [10.0, 20.0, 30.0, 45.0]', '"algorithm.alpha" = [20.0, 45.0]')
    text = text.replace("[100, 200, 400]", "[100, 200]")
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return path


def tree(d: pathlib.Path) -> dict:
    """Every file under ``d`` but the manifests (timings) and Ray's own records."""
    return {
        str(p.relative_to(d)): p.read_bytes()
        for p in sorted(d.rglob("*"))
        if p.is_file() and p.name != "manifest.json" and not p.relative_to(d).parts[0] == "ray"
        and not any(part.startswith(".") for part in p.relative_to(d).parts)
    }


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def test_ray_writes_the_trials_and_aggregate_of_cargo_xtask_sweep(tmp_path, local_ray):
    sweep = tiny_sweep(tmp_path)
    # the command line, another program
    cli = tmp_path / "cli"
    cargo("-p", "xtask", "--", "sweep", str(sweep), "--out", str(cli))
    cargo("-p", "xtask", "--", "aggregate", str(cli))
    # locally from Python, in two shards
    local = tmp_path / "local"
    assert nac.tune.run_local(sweep, local, shard="0/2", threads=1)["ran"] == 4
    assert nac.tune.run_local(sweep, local, shard="1/2", threads=2)["ran"] == 4
    nac.tune.aggregate(local)
    # under Ray, into a directory where one local shard has already run: Ray skips those
    on_ray = tmp_path / "ray-sweep"
    nac.tune.run_local(sweep, on_ray, shard="0/4")
    results = nac.tune.run_ray(sweep, on_ray)
    assert len(results) == 8 and not results.errors
    skipped = sorted(r.metrics["trial"] for r in results if r.metrics["skipped"])
    assert skipped == [0, 4]
    markdown = nac.tune.aggregate(on_ray)
    assert "| 1 |" in markdown
    want = tree(cli)
    assert len(want) == 8 * 5 + 2 + 4  # 8 trials × 5 files (+ manifests), sweep.json/.toml, aggregate
    assert tree(local) == want
    assert tree(on_ray) == want
    # the metrics Ray saw, update by update, are the trial's curve
    spec = nac.tune.load(sweep)
    keys = {t["trial"]: t["key"] for t in spec.trials()}
    for r in results:
        k = r.metrics["trial"]
        if r.metrics["skipped"]:
            continue
        with open(on_ray / "trials" / keys[k] / "curve.csv") as f:
            rows = list(csv.DictReader(f))
        df = r.metrics_dataframe
        per_update = df[df["update"].notna() & df["termination"].isna()] if "termination" in df else df
        assert len(per_update) == len(rows), (k, len(per_update), len(rows))
        assert [int(u) for u in per_update["update"]] == [int(row["update"]) for row in rows]
        assert [float(j) for j in per_update["j"]] == [float(row["j"]) for row in rows]
        assert r.metrics["termination"] == "step_budget"
        assert 1.0 <= r.metrics["final_j_over_j_star"] < 1.1


def test_the_search_space_maps_back_to_every_trial_once(tmp_path):
    spec = nac.tune.load(tiny_sweep(tmp_path))
    space = nac.tune.search_space(spec)
    assert list(space) == ["algorithm.alpha", "algorithm.convergence.min_samples", "seed_index"]
    grids = [v["grid_search"] for v in space.values()]
    assert grids == [[20.0, 45.0], [100, 200], [0, 1]]
    import itertools

    seen = sorted(nac.tune.trial_of(spec, dict(zip(space, combo))) for combo in itertools.product(*grids))
    assert seen == list(range(spec.num_trials))
    with pytest.raises(nac.ConfigError, match="algorithm.alpha = 30.0 is not a value"):
        nac.tune.trial_of(spec, {"algorithm.alpha": 30.0, "algorithm.convergence.min_samples": 100, "seed_index": 0})
    with pytest.raises(nac.ConfigError, match="seed_index"):
        nac.tune.trial_of(spec, {"algorithm.alpha": 20.0, "algorithm.convergence.min_samples": 100, "seed_index": 2})


def test_the_callback_streams_rows_and_can_stop_a_trial(tmp_path):
    spec = nac.tune.load(tiny_sweep(tmp_path))
    out = tmp_path / "out"
    spec.open_dir(str(out))
    rows = []
    full = spec.run_trial(1, dir=str(out), callback=rows.append)
    assert full["written"] and not full["skipped"] and full["termination"] == "step_budget"
    assert rows[0]["update"] == 0 and rows[-1]["update"] == full["updates"] and rows[-1]["steps"] <= full["steps"]
    assert all(r["gap"] > 0 for r in rows) and rows[-1]["j_over_j_star"] == full["final_j_over_j_star"]
    with open(out / "trials" / full["key"] / "curve.csv") as f:
        assert len(list(csv.DictReader(f))) == len(rows)
    # a finished trial is not run again
    again = spec.run_trial(1, dir=str(out), callback=rows.append)
    assert again["skipped"] and again["termination"] == "step_budget"
    # stopping: the trial is not finished, so not written
    stopped = spec.run_trial(2, dir=str(out), callback=lambda r: r["update"] < 3)
    assert stopped["termination"] == "stopped" and not stopped["written"]
    assert not spec.is_finished(str(out), 2)

    def boom(row):
        if row["update"] == 2:
            raise RuntimeError("from the callback")

    with pytest.raises(RuntimeError, match="from the callback"):
        spec.run_trial(3, dir=str(out), callback=boom)
    assert not spec.is_finished(str(out), 3)


def test_bad_sweeps_are_refused_by_name(tmp_path):
    text = tiny_sweep(tmp_path).read_text().replace('"algorithm.alpha"', '"algorithm.alpah"')
    with pytest.raises(nac.ConfigError, match=r'sweep\.axes\."algorithm\.alpah"\[0\]: algorithm\.alpah: unknown field'):
        nac.tune.load(text)
    spec = nac.tune.load(tiny_sweep(tmp_path))
    with pytest.raises(nac.ConfigError, match="--shard 3/2"):
        nac.tune.run_local(spec, tmp_path / "x", shard="3/2")
    other = nac.tune.load(tiny_sweep(tmp_path).read_text().replace("seeds = 2", "seeds = 1"))
    other.open_dir(str(tmp_path / "y"))
    with pytest.raises(nac.NacError, match="another sweep"):
        spec.open_dir(str(tmp_path / "y"))


def test_the_python_blocks_of_docs_sweeps_run(tmp_path, monkeypatch, local_ray):
    """docs/sweeps.md's Python blocks run as written, on the tiny grid instead of the full
    sweep (``ray.init``/``shutdown`` are the fixture's) and into a temporary directory."""
    import re

    text = (ROOT / "docs" / "sweeps.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 2
    tiny = tiny_sweep(tmp_path)
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        code = block.replace("docs/sweeps/fig2-alpha.toml", str(tiny))
        code = code.replace("ray.init(num_cpus=2)", "").replace("ray.shutdown()", "")
        exec(compile(code, "docs/sweeps.md", "exec"), {})
    py, on_ray = tmp_path / "target/sweep/fig2-alpha-py", tmp_path / "target/sweep/fig2-alpha-ray"
    assert tree(py) == tree(on_ray) and len(tree(py)) == 46
