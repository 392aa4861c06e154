"""This project's learner in the benchmark: an adapter from the harness to the Python API
(`nac.train`, `info.policy.act`; /work/notes/ng.md, docs/python.md), scored by the same
protocol and the same evaluation code as the peer (protocol.py).

The adapter is the only file that knows the API's shape; `available()` says whether the
installed `nac` has it (the batch natural-gradient `nac.train(env_id, total_steps=…, seed=…,
callback=…)` of issue 22), so the plan lists this learner's trials only when it can run them.
"""

from __future__ import annotations

import inspect
import sys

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
    return "total_steps" in params and "callback" in params and callable(getattr(nac, "default_hyperparams", None))


#: Options that were not among the package's defaults when earlier trials were keyed, and
#: the value they had then: a trial whose recorded defaults lack one runs with that value,
#: so it runs what its key says ("baseline" joined the defaults on 2026-12-25, as "mlp" for
#: the MLP policy; "damping" later that day, as 0.1 for the MLP policy).
OPTIONS_BEFORE_DEFAULTS = {"baseline": "linear", "damping": 0.0}


#: Defaults that change how fast a run goes but not its bits (tested in the package: the
#: concurrent baseline fit gives the bits of the fit in place), so they are not part of a
#: trial's key: a trial keyed before one joined the defaults stays the plan's trial, and a
#: trial runs at the installed package's value.
SPEED_ONLY_OPTIONS = ("concurrent_baseline",)


def hyperparams(task: str) -> dict:
    """What the key hashes for this learner: the package version and the defaults the API
    reports for the task (less the speed-only ones), so new defaults make new trials."""
    import nac

    defaults = {k: v for k, v in nac.default_hyperparams(task).items() if k not in SPEED_ONLY_OPTIONS}
    return {"nac_version": package_version(), "defaults": defaults}


def package_version() -> str:
    """The installed package's version (its distribution is `nac-rl` since issue 24, `nac`
    before)."""
    from importlib import metadata

    for dist in ("nac-rl", "nac"):
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    import nac

    return str(getattr(nac, "__version__", "unknown"))


def _fit_seconds(history) -> float:
    return sum(r.get("baseline_seconds") or 0.0 for r in history)


def _concurrent(kwargs) -> bool:
    """Whether the run fitted its baseline concurrently (the package's default unless the
    trial says; a run through the batch learner has imported nac.batch)."""
    if "concurrent_baseline" in kwargs:
        return bool(kwargs["concurrent_baseline"])
    batch = sys.modules.get("nac.batch")
    return bool(batch is not None and batch.default_hyperparams().get("concurrent_baseline", False))


def run(trial: Trial, progress=None) -> dict:
    import nac

    rec = Recorder(trial.task, trial.seed, trial.budget)
    state = {"env_s": 0.0, "step": 0, "policy": None}

    def record(step: int) -> None:
        n = len(rec.rows)
        rec.maybe_eval(step, state["policy"].act, state["env_s"])
        if progress:
            for row in rec.rows[n:]:
                progress(row)

    def on_iteration(info) -> None:
        # `info.policy` is the policy after this iteration's update: the one in force from
        # step `info.step` on. The step-0 checkpoint is evaluated with the first policy the
        # API shows (before the first update if it calls back at iteration 0; `at_step`
        # says which).
        state.update(env_s=float(info.env_seconds), step=int(info.step), policy=info.policy)
        record(state["step"])

    # the trial's defaults (part of its key) are passed explicitly, so the trial runs what
    # its key says whatever the installed package's defaults; an ablation (ablate.py)
    # changes some of them, and the changes are part of the key too
    kwargs = dict(trial.hyperparams.get("defaults", {}))
    # options that joined the defaults after a trial was keyed ran at their value then
    if kwargs:
        for name, then in OPTIONS_BEFORE_DEFAULTS.items():
            kwargs.setdefault(name, then)
    kwargs.update(trial.hyperparams.get("overrides", {}))
    res = nac.train(trial.task, total_steps=trial.budget, seed=trial.seed, callback=on_iteration, progress=False, **kwargs)
    # the API makes only full batches (never more than total_steps): the final policy is in
    # force at the budget's last checkpoints when the last batch ends short of them
    state["policy"] = res.policy
    rec.schedule.pending = [c for c in rec.schedule.pending if c <= trial.budget]
    n = len(rec.rows)
    for c in list(rec.schedule.pending):
        rec.maybe_eval(c, res.policy.act, state["env_s"])
        rec.rows[-1]["at_step"] = state["step"]
    if progress:
        for row in rec.rows[n:]:
            progress(row)
    return {
        "rows": rec.rows,
        "steps": state["step"],
        "totals": rec.totals(state["env_s"]),
        "budget_independent": True,  # ng: the defaults do not depend on total_steps
        # the value baseline's fits, timed on their own thread when concurrent (then hidden
        # behind the environment's time where a core was free, so not all in learner_s)
        "notes": f"iterations: {len(res.history)}; baseline fits {_fit_seconds(res.history):.1f} s"
                 f"{' (concurrent)' if _concurrent(kwargs) else ''}",
    }
