"""The Python examples run (short versions) and say what docs/python.md says they say."""

import subprocess
import sys

from conftest import ROOT


def run(*args):
    out = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_check_fvp_example_passes_the_correct_product_and_catches_the_bug():
    out = run("examples/python/check_fvp.py")
    assert "correct FVP: passed=True" in out
    assert "buggy FVP: passed=False" in out and "(σ)" in out


def test_pendulum_example_runs_and_reports_its_curve(tmp_path):
    out = run("examples/python/pendulum.py", "--seeds", "2", "--updates", "4", "--every", "2", "--episodes", "2",
              "--json", str(tmp_path / "curve.json"))
    assert "improvement over the initial policy" in out
    assert (tmp_path / "curve.json").exists()


def test_batch_example_trains_saves_loads_and_evaluates(tmp_path):
    policy = tmp_path / "pendulum.nacpol"
    out = run("examples/python/batch_pendulum.py", "--steps", "4096", "--out", str(policy))
    assert "step_budget after 4096 steps" in out, out
    assert "loaded policy: mean return" in out and "over 10 episodes" in out, out
    assert policy.stat().st_size > 0
