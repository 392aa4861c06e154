"""Trial directories, written so that a directory under a trial's name is a finished trial
and nothing else ever is (the sweep machinery's rule, docs/sweeps.md).

A trial is written into `RUNS/.tmp-<name>-<pid>/`, every file synced, then renamed to
`RUNS/<name>/`. A run killed at any moment leaves at most a `.tmp-…` directory, which the
next run of the same trial removes before it starts again. Pure Python, no numpy.
"""

from __future__ import annotations

import csv
import io
import json
import os
import pathlib
import shutil

TRIAL_FILE = "trial.json"
CURVE_FILE = "curve.csv"
CURVE_COLUMNS = ["step", "at_step", "eval_mean", "eval_returns", "wall_s", "env_s", "learner_s", "eval_s"]


def is_finished(runs: pathlib.Path, name: str) -> bool:
    d = runs / name
    return d.is_dir() and (d / TRIAL_FILE).is_file()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_leftovers(runs: pathlib.Path, name: str) -> list[pathlib.Path]:
    """Removes the temporary directories of `name` left by dead processes; returns them."""
    removed = []
    if not runs.is_dir():
        return removed
    prefix = f".tmp-{name}-"
    for p in runs.iterdir():
        if p.name.startswith(prefix):
            pid = p.name[len(prefix):]
            if pid.isdigit() and int(pid) != os.getpid() and _pid_alive(int(pid)):
                continue  # another live process is writing it
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def curve_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CURVE_COLUMNS)
    for r in rows:
        w.writerow(
            [
                int(r["step"]),
                int(r["at_step"]),
                repr(float(r["eval_mean"])),
                " ".join(repr(float(x)) for x in r["eval_returns"]),
                *(f"{float(r[c]):.3f}" for c in ("wall_s", "env_s", "learner_s", "eval_s")),
            ]
        )
    return buf.getvalue()


def read_curve(path: pathlib.Path) -> list[dict]:
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            rows.append(
                {
                    "step": int(r["step"]),
                    "at_step": int(r["at_step"]),
                    "eval_mean": float(r["eval_mean"]),
                    "eval_returns": [float(x) for x in r["eval_returns"].split()],
                    **{c: float(r[c]) for c in ("wall_s", "env_s", "learner_s", "eval_s")},
                }
            )
    return rows


def _write_synced(path: pathlib.Path, text: str) -> None:
    with open(path, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


def write_trial(runs: pathlib.Path, name: str, files: dict[str, str]) -> pathlib.Path:
    """Writes `files` (name → text; must include trial.json) as the finished trial `name`,
    atomically. Refuses to overwrite a finished trial."""
    if TRIAL_FILE not in files:
        raise ValueError(f"a trial needs {TRIAL_FILE}")
    runs.mkdir(parents=True, exist_ok=True)
    final = runs / name
    if final.exists():
        raise FileExistsError(f"{final}: already a finished trial")
    tmp = runs / f".tmp-{name}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    # trial.json last: it is what marks the directory finished
    for fname in sorted(files, key=lambda n: n == TRIAL_FILE):
        _write_synced(tmp / fname, files[fname])
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.rename(tmp, final)
    return final


def finished_trials(runs: pathlib.Path) -> list[dict]:
    """The trial.json of every finished trial under `runs` (with its directory as `dir`)."""
    out = []
    if not runs.is_dir():
        return out
    for d in sorted(runs.iterdir()):
        if d.name.startswith(".") or not (d / TRIAL_FILE).is_file():
            continue
        meta = json.loads((d / TRIAL_FILE).read_text())
        if meta.get("name") != d.name:
            raise ValueError(f"{d / TRIAL_FILE}: names {meta.get('name')!r}, not its directory")
        meta["dir"] = d
        out.append(meta)
    return out
