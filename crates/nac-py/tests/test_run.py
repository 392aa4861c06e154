"""``nac.run``: the shipped configs from Python against ``cargo xtask run`` (another
program), dicts against TOML, config errors, and the GIL released while Rust runs."""

import json
import threading
import time
import tomllib

import numpy as np
import pytest

import nac
from conftest import ROOT, cargo

CONFIGS = ["true-gradient-fig1.toml", "policy-gradient-lqr.toml", "tabular-natural-garnet.toml"]


@pytest.mark.parametrize("name", CONFIGS)
def test_a_shipped_config_gives_the_bits_of_cargo_xtask_run(name, tmp_path):
    path = ROOT / "docs" / "configs" / name
    cargo("-p", "xtask", "--", "run", str(path), "--out", str(tmp_path / "cli"))
    cli = json.loads((tmp_path / "cli" / "summary.json").read_text())
    res = nac.run(path, out=tmp_path / "py")
    assert res.name == cli["name"] and res.j_star == cli["j_star"]
    assert len(res.trials) == len(cli["results"])
    for ours, theirs in zip(res.trials, cli["results"]):
        assert ours.termination == theirs["termination"]
        assert ours.updates == theirs["updates"] and ours.steps == theirs["steps"]
        np.testing.assert_array_equal(ours.final_params, np.array(theirs["final_params"]))
        assert ours.final_j == theirs["final_j"]
    # the files written from Python are the CLI's (the manifest holds timings and differs)
    for f in ["summary.json", "curve.csv", "curve.svg"]:
        assert (tmp_path / "py" / f).read_bytes() == (tmp_path / "cli" / f).read_bytes(), f


def test_a_dict_config_is_the_toml_config():
    text = (ROOT / "docs" / "configs" / "policy-gradient-lqr.toml").read_text()
    a = nac.run(text)
    b = nac.run(tomllib.loads(text))
    for x, y in zip(a.trials, b.trials):
        np.testing.assert_array_equal(x.final_params, y.final_params)
        np.testing.assert_array_equal(x.curve["j"], y.curve["j"])


def test_config_errors_name_the_field():
    cfg = tomllib.loads((ROOT / "docs" / "configs" / "policy-gradient-lqr.toml").read_text())
    cfg["algorithm"]["alpha"] = -1.0
    with pytest.raises(nac.ConfigError, match="algorithm.alpha"):
        nac.run(cfg)
    with pytest.raises(nac.ConfigError, match="line"):
        nac.run("seed = 1\n[environment]\nkind = 'moon'\n")
    with pytest.raises(nac.ConfigError, match="config"):
        nac.run({"seed": float("nan")})
    with pytest.raises(TypeError, match="config"):
        nac.run(42)


def test_the_gil_is_released_while_the_trials_run():
    cfg = tomllib.loads((ROOT / "docs" / "configs" / "nac-cartpole.toml").read_text())
    cfg["budget"]["max_steps"] = 400_000  # about a second of Rust
    span = {}

    def work():
        span["start"] = time.perf_counter()
        nac.run(cfg)
        span["end"] = time.perf_counter()

    t = threading.Thread(target=work)
    ticks = []
    t.start()
    while t.is_alive():
        ticks.append(time.perf_counter())
        time.sleep(0.001)
    t.join()
    inside = [x for x in ticks if span["start"] + 0.05 < x < span["end"] - 0.05]
    # with the GIL held for the whole call, this thread could not have run inside it
    assert span["end"] - span["start"] > 0.2 and len(inside) > 10, (span, len(inside))
