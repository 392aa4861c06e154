"""``mypy --strict`` passes on the examples under examples/python/ against the package's type
stubs, and fails on a program that misuses the typed API (so the stubs carry types, not
``Any``); the stubs of the Python modules match the runtime (``mypy.stubtest``)."""

import subprocess
import sys

import pytest

from conftest import ROOT

pytest.importorskip("mypy")


def mypy(*paths):
    cmd = [sys.executable, "-m", "mypy", "--strict", "--config-file", str(ROOT / "examples/python/mypy.ini"),
           "--cache-dir", str(ROOT / "target/mypy-cache"), *map(str, paths)]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_mypy_strict_passes_on_the_examples():
    out = mypy(ROOT / "examples/python")
    assert out.returncode == 0, out.stdout + out.stderr


def test_mypy_strict_catches_a_misuse_of_the_oracle(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text(
        "import nac\n"
        "lqr = nac.Lqr(A=[[1.0]], B=[[1.0]], Q=[[1.0]], R=[[0.1]], gamma=0.9)\n"
        "ev = lqr.evaluate(K=[[-0.5]], sigma=[0.2])\n"
        "label: str = ev.J\n"                      # J is a float
        "lqr.optimal(precision=3)\n"              # optimal() takes no argument
    )
    out = mypy(bad)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "bad.py:4: error: Incompatible types in assignment" in out.stdout, out.stdout
    assert 'bad.py:5: error: Unexpected keyword argument "precision"' in out.stdout, out.stdout


def test_the_stubs_of_the_python_modules_match_the_runtime():
    # every public name, signature and dataclass field of nac's Python modules, as imported
    # (no --ignore-missing-stub: a public runtime name the stubs lack is an error)
    cmd = [sys.executable, "-m", "mypy.stubtest", "nac",
           "--allowlist", str(ROOT / "crates/nac-py/stubtest-allowlist.txt"),
           "--mypy-config-file", str(ROOT / "examples/python/mypy.ini")]
    out = subprocess.run(cmd, cwd=ROOT / "target", capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
