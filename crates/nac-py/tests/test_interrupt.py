"""Ctrl-C reaches the caller of a long run within a second, and nothing is half-written.

Each test starts a child Python that runs for minutes; 1.5 s into the run a timer thread of
the child sends the child SIGINT (as Ctrl-C does) and notes the time; the child times how
long the ``KeyboardInterrupt`` takes to reach the caller of ``nac.run`` / ``nac.train`` and
prints it. The bound is the promise, 1 s; the parent only guards against a child that never
returns (30 s). ``nac.run`` runs its trials with the GIL released and polls Python's signal
handlers every 50 ms (``run_interruptible`` in ``src/experiment.rs``): with that poll removed
the ``nac.run`` test times out, as it did before the fix, when the signal waited for the
whole run. ``nac.train`` calls the gymnasium environment's Python ``step`` at every step, so
the interpreter raises the ``KeyboardInterrupt`` inside it and the run ends with it; the
check after every update in ``src/learn.rs`` is a second line this test does not reach (with
it removed the test still passes).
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
    import os, signal, sys, threading, time
    import nac
    sent = []
    def fire():
        sent.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)
    threading.Timer(1.5, fire).start()
    config = {
        "name": "long", "seed": 1, "trials": 2,
        "environment": {"kind": "cartpole_linear"},
        "policy": {"kind": "linear_gaussian", "gain_spread": 0.5, "sigma_range": [0.5, 1.0]},
        "basis": {"kind": "quadratic", "scale": 0.1},
        "algorithm": {"kind": "nac", "alpha": 30.0},
        "budget": {"max_steps": 10**10},
    }
    out = sys.argv[1]
    try:
        nac.run(config, out=out)
    except KeyboardInterrupt:
        print("interrupted", time.monotonic() - sent[0], flush=True)
        sys.exit(0)
    print("finished", flush=True)
    sys.exit(1)
    """
)

CHILD_TRAIN = textwrap.dedent(
    """
    import os, signal, sys, threading, time
    import gymnasium as gym
    import nac
    sent = []
    def fire():
        sent.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)
    env = gym.make("nac/LQR-v0", max_episode_steps=200, A=[[1.0]], B=[[1.0]], Q=[[0.5]], R=[[0.05]],
                   gamma=0.95, mu0=[0.3], S0=[[0.01]])
    threading.Timer(1.5, fire).start()
    try:
        nac.train(env, "nac", seed=1, features="linear", gamma=0.95, gain=[[-0.2]], sigma=[0.3],
                  max_steps=10**10)
    except KeyboardInterrupt:
        print("interrupted", time.monotonic() - sent[0], flush=True)
        sys.exit(0)
    print("finished", flush=True)
    sys.exit(1)
    """
)


def interrupt(script: str, *args: str) -> float:
    """Runs ``script`` (which interrupts itself 1.5 s into its run) and returns the seconds
    from the signal to the ``KeyboardInterrupt`` at the caller, as the child measured them;
    asserts that the child reported the ``KeyboardInterrupt``."""
    child = subprocess.Popen(
        [sys.executable, "-c", script, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        out, err = child.communicate(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    words = out.split()
    assert child.returncode == 0 and words[:1] == ["interrupted"], (child.returncode, out, err)
    return float(words[1])


@pytest.mark.skipif(os.name != "posix", reason="sends SIGINT")
def test_ctrl_c_interrupts_nac_run_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    elapsed = interrupt(CHILD_RUN, str(out))
    assert elapsed < 1.0, f"KeyboardInterrupt took {elapsed:.2f} s after the signal"
    # nothing half-written: the run was cancelled before any output
    assert not out.exists() or not any(out.iterdir()), sorted(p.name for p in out.iterdir())


@pytest.mark.skipif(os.name != "posix", reason="sends SIGINT")
def test_ctrl_c_interrupts_nac_train():
    elapsed = interrupt(CHILD_TRAIN)
    assert elapsed < 1.0, f"KeyboardInterrupt took {elapsed:.2f} s after the signal"
