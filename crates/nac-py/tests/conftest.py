"""Shared helpers: the repository root and the Rust programs the tests compare with."""

import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]


def cargo(*args: str, stdin: str | None = None) -> str:
    """Runs ``cargo run --release -q ARGS`` at the repository root and returns stdout."""
    cmd = [os.environ.get("CARGO", "cargo"), "run", "--release", "-q", *args]
    out = subprocess.run(cmd, cwd=ROOT, input=stdin, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{out.stderr}")
    return out.stdout


def rust_trajectory(spec: dict) -> list:
    """The Rust environment's trajectory for a script (crates/nac-env/examples/trajectory.rs)."""
    return json.loads(cargo("-p", "nac-env", "--example", "trajectory", stdin=json.dumps(spec)))


def xtask_analyze(path: pathlib.Path) -> dict:
    return json.loads(cargo("-p", "xtask", "--", "analyze", str(path)))


@pytest.fixture(scope="session")
def root() -> pathlib.Path:
    return ROOT
