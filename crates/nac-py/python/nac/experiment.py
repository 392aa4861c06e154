"""``nac.run(config)``: a ``cargo xtask run`` experiment from Python.

``config`` is TOML text (what ``cargo xtask run FILE.toml`` reads; a ``pathlib.Path`` is
read as such a file) or a dict of the same schema (``docs/configs.md``). The trials run in
Rust, in parallel, with the GIL released; the result holds every trial's per-update curve
and final parameters, and the same seed gives the same bits as ``cargo xtask run``.
"""

from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass
from typing import Optional, Union

import numpy as np

from ._native import ConfigError
from ._native import run_config as _run_config


@dataclass(frozen=True)
class Trial:
    """One trial of a run."""

    trial: int
    termination: str
    detail: Optional[str]
    steps: int
    updates: int
    initial_params: np.ndarray
    final_params: np.ndarray
    final_j: Optional[float]
    """The oracle's ``J`` at the end (``None`` without an oracle)."""
    final_policy_stable: Optional[bool]
    """Whether the final policy is stable by the oracle (discounted spectral radius of the
    closed loop below 1; ``None`` without an oracle). An unstable final policy always ends
    the trial ``"diverged"``, whatever the budget."""
    curve: dict
    """Columns ``update, steps, j, j_estimate, step_norm`` (numpy arrays; NaN where absent),
    the initial policy first."""
    diagnostics: dict


@dataclass(frozen=True)
class RunResult:
    """What :func:`run` returns."""

    name: str
    j_star: Optional[float]
    """The optimum's ``J*`` where an oracle exists."""
    trials: list


def run(config: Union[str, dict, pathlib.Path], *, out: Optional[Union[str, pathlib.Path]] = None) -> RunResult:
    """Runs an experiment config (TOML text, a path of a TOML file, or a dict) and returns its
    trials; with ``out``, also writes the ``cargo xtask run`` files there.

    Ctrl-C raises ``KeyboardInterrupt`` within about 0.1 s, however long the run: the trials
    stop at their next update and nothing is written to ``out``."""
    label = "<config>"
    if isinstance(config, pathlib.Path):
        label = str(config)
        config = config.read_text()
    if isinstance(config, str):
        d = _run_config(toml=config, label=label, out=None if out is None else str(out))
    elif isinstance(config, dict):
        try:
            text = json.dumps(config, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"config: not representable as the config schema ({exc})") from None
        d = _run_config(json=text, label="<dict>", out=None if out is None else str(out))
    else:
        raise TypeError(f"config: expected TOML text, a pathlib.Path or a dict, got {type(config).__name__}")
    trials = []
    for t in d["trials"]:
        curve = {k: np.asarray(v) for k, v in t.pop("curve").items()}
        diagnostics = json.loads(t.pop("diagnostics_json"))
        trials.append(Trial(curve=curve, diagnostics=diagnostics, **t))
    return RunResult(name=d["name"], j_star=d["j_star"], trials=trials)
