"""This project's learner in the benchmark: an adapter from the harness to the Python API
(`nac.train`, `res.policy.act`), scored by the same protocol as the peer (protocol.py).

The adapter is the only file that knows the API's shape; `available()` says whether the
installed `nac` has it (the batch natural-gradient `nac.train(env_id, total_steps=…, seed=…)`
of issue 22), so the plan lists this learner's trials only when it can run them.
"""

from __future__ import annotations

import inspect

from plan import Trial
from protocol import Recorder


def available() -> bool:
    try:
        import nac
    except ImportError:
        return False
    try:
        params = inspect.signature(nac.train).parameters
    except (AttributeError, TypeError, ValueError):
        return False
    return "total_steps" in params and "callback" in params


def hyperparams(task: str) -> dict:
    """The learner's defaults (what the key hashes): the package version and the defaults
    the API reports, so a change of defaults makes new trials."""
    import nac

    hp = {"nac_version": getattr(nac, "__version__", "unknown"), "defaults": "nac.train defaults"}
    describe = getattr(nac, "default_hyperparams", None)
    if callable(describe):
        hp["defaults"] = describe(task)
    return hp


def run(trial: Trial, progress=None) -> dict:
    import nac

    rec = Recorder(trial.task, trial.seed, trial.budget)
    state = {"env_s": 0.0}

    def on_iteration(info) -> None:
        state["env_s"] = float(info.env_seconds)
        n = len(rec.rows)
        rec.maybe_eval(int(info.step), info.policy.act, state["env_s"])
        if progress and len(rec.rows) > n:
            progress(rec.rows[-1])

    res = nac.train(trial.task, total_steps=trial.budget, seed=trial.seed, callback=on_iteration, progress=False)
    steps = int(res.history[-1]["step"]) if len(res.history) else 0
    return {"rows": rec.rows, "steps": steps, "totals": rec.totals(state["env_s"]), "budget_independent": True}
