"""Ctrl-C reaches the caller of a long run within a second, and nothing is half-written.

Each test starts a child Python that prints ``started`` and then runs for minutes; the test
sends it SIGINT and times how long the ``KeyboardInterrupt`` takes to come back. The bound
(5 s) is generous for a loaded machine; the run polls every 50 ms (``nac.run``) or checks
after every update (``nac.train``), so a second is the stated promise. Before the fix
``nac.run`` held the signal until the whole run returned (minutes), and this test timed out.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

CHILD_RUN = textwrap.dedent(
    """
    import sys, time
    import nac
    config = {
        "name": "long", "seed": 1, "trials": 2,
        "environment": {"kind": "cartpole_linear"},
        "policy": {"kind": "linear_gaussian", "gain_spread": 0.5, "sigma_range": [0.5, 1.0]},
        "basis": {"kind": "quadratic", "scale": 0.1},
        "algorithm": {"kind": "nac", "alpha": 30.0},
        "budget": {"max_steps": 10**10},
    }
    out = sys.argv[1]
    print("started", flush=True)
    t0 = time.monotonic()
    try:
        nac.run(config, out=out)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
        sys.exit(0)
    print("finished", flush=True)
    sys.exit(1)
    """
)

CHILD_TRAIN = textwrap.dedent(
    """
    import sys
    import gymnasium as gym
    import nac
    env = gym.make("nac/LQR-v0", max_episode_steps=200, A=[[1.0]], B=[[1.0]], Q=[[0.5]], R=[[0.05]],
                   gamma=0.95, mu0=[0.3], S0=[[0.01]])
    print("started", flush=True)
    try:
        nac.train(env, "nac", seed=1, features="linear", gamma=0.95, gain=[[-0.2]], sigma=[0.3],
                  max_steps=10**10)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
        sys.exit(0)
    print("finished", flush=True)
    sys.exit(1)
    """
)


def interrupt(script: str, *args: str) -> float:
    """Runs ``script``, sends SIGINT 1.5 s after it printed ``started`` and returns the
    seconds until it exited; asserts that it reported the ``KeyboardInterrupt``."""
    child = subprocess.Popen(
        [sys.executable, "-c", script, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout.readline().strip() == "started", child.stderr.read()
        time.sleep(1.5)  # well into the run
        assert child.poll() is None, "the run ended before the signal"
        t0 = time.monotonic()
        child.send_signal(signal.SIGINT)
        out, err = child.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == 0 and out.strip() == "interrupted", (child.returncode, out, err)
    return elapsed


@pytest.mark.skipif(os.name != "posix", reason="sends SIGINT")
def test_ctrl_c_interrupts_nac_run_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    elapsed = interrupt(CHILD_RUN, str(out))
    assert elapsed < 5.0, f"KeyboardInterrupt took {elapsed:.2f} s"
    # nothing half-written: the run was cancelled before any output
    assert not out.exists() or not any(out.iterdir()), sorted(p.name for p in out.iterdir())


@pytest.mark.skipif(os.name != "posix", reason="sends SIGINT")
def test_ctrl_c_interrupts_nac_train():
    elapsed = interrupt(CHILD_TRAIN)
    assert elapsed < 5.0, f"KeyboardInterrupt took {elapsed:.2f} s"
