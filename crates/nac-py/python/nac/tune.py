"""Sweeps from Python, and on Ray Tune: the same trials and trial directories as
``cargo xtask sweep``, so ``cargo xtask aggregate`` (or :func:`aggregate`) reads them
wherever they ran.

A sweep file (``docs/sweeps.md``) is an experiment config plus a ``[sweep]`` table of axes
over dotted config fields and a number of seeds. Here:

* :func:`load` validates one (a path or TOML text) into a :class:`nac._native.SweepSpec`;
* :func:`search_space` turns it into a Ray Tune search space: one ``tune.grid_search`` per
  axis (keyed by the dotted field) and one over ``seed_index``, so Tune's grid is the
  sweep's grid × seeds;
* :func:`trainable` is the Tune trainable: it maps a Tune config back to its sweep trial,
  runs it through the library (Rust, GIL released), reports its metrics after every recorded
  update with ``ray.tune.report``, and writes the trial's directory into the sweep directory;
* :func:`run_ray` opens the sweep directory and runs every trial under ``tune.Tuner``;
* :func:`run_local` runs the sweep here (rayon threads), as ``cargo xtask sweep`` does, and
  :func:`aggregate` writes the statistics across seeds, as ``cargo xtask aggregate`` does.

Ray is needed only by :func:`search_space`, :func:`trainable` and :func:`run_ray`.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
from typing import Any, Callable, Optional, Union

from ._native import ConfigError, SweepSpec, aggregate_sweep

SweepSource = Union[str, os.PathLike, SweepSpec]

__all__ = ["load", "search_space", "trainable", "trial_of", "run_ray", "run_local", "aggregate", "SEED_INDEX"]

#: The search-space key of the seed index.
SEED_INDEX = "seed_index"


def _text(sweep: Union[str, os.PathLike]) -> tuple[str, str]:
    """``(TOML text, label)`` of a path or of TOML text."""
    if isinstance(sweep, os.PathLike) or (isinstance(sweep, str) and "\n" not in sweep and sweep.endswith(".toml")):
        path = pathlib.Path(sweep)
        return path.read_text(), str(path)
    if isinstance(sweep, str):
        return sweep, "<sweep>"
    raise TypeError(f"sweep: expected a path or TOML text, got {type(sweep).__name__}")


def load(sweep: SweepSource) -> SweepSpec:
    """Validates a sweep file (a path, TOML text, or an already loaded spec); a bad file
    raises :class:`nac.ConfigError` naming the field and its line."""
    if isinstance(sweep, SweepSpec):
        return sweep
    text, label = _text(sweep)
    return SweepSpec(text, label)


def _axes(spec: SweepSpec) -> list:
    return json.loads(spec.axes_json())


def search_space(sweep: SweepSource) -> dict:
    """The Ray Tune search space of a sweep: ``{field: tune.grid_search(values), ...,
    "seed_index": tune.grid_search(range(seeds))}``."""
    from ray import tune

    spec = load(sweep)
    space = {a["path"]: tune.grid_search(a["values"]) for a in _axes(spec)}
    space[SEED_INDEX] = tune.grid_search(list(range(spec.seeds)))
    return space


def trial_of(spec: SweepSpec, config: dict) -> int:
    """The sweep trial index of a Tune config (one value per axis and a ``seed_index``)."""
    point = 0
    for a in _axes(spec):
        if a["path"] not in config:
            raise ConfigError(f"Tune config: missing the axis {a['path']!r}")
        try:
            i = a["values"].index(config[a["path"]])
        except ValueError:
            raise ConfigError(f"Tune config: {a['path']} = {config[a['path']]!r} is not a value of the axis") from None
        point = point * len(a["values"]) + i
    s = config.get(SEED_INDEX)
    if not isinstance(s, int) or not 0 <= s < spec.seeds:
        raise ConfigError(f"Tune config: seed_index must be an integer in [0, {spec.seeds}), got {s!r}")
    return point * spec.seeds + s


def _clean(v: Any) -> Any:
    """A metric value Tune can log: NaN for a missing or non-finite number."""
    if v is None:
        return math.nan
    return v


def trainable(sweep: SweepSource, out: Union[str, os.PathLike], *, report_every: int = 1) -> Callable[[dict], None]:
    """A Ray Tune function trainable for the sweep's trials: it runs the trial of its config,
    reports ``update, steps, j, j_estimate, step_norm, j_over_j_star, gap`` (NaN where absent)
    after every ``report_every``-th recorded update and once more at the end with
    ``termination`` and ``final_j_over_j_star``, and writes the trial directory into ``out``
    (which :func:`run_ray` opens first). A trial already finished in ``out`` is not run
    again: its final metrics are reported. The returned function holds the sweep's text, so
    Ray can ship it to workers on other machines (``out`` must be on a file system they
    share)."""
    if report_every < 1:
        raise ConfigError("report_every: must be at least 1")
    spec = load(sweep)
    text, label = spec.source, spec.label
    out = str(pathlib.Path(out).resolve())

    def run_trial(config: dict) -> None:
        from ray import tune

        local = SweepSpec(text, label)
        k = trial_of(local, config)
        rows = []

        def on_row(row: dict) -> None:
            rows.append(row)
            if row["update"] % report_every == 0:
                tune.report({key: _clean(v) for key, v in row.items()})

        result = local.run_trial(k, dir=out, callback=on_row)
        final = {key: _clean(v) for key, v in (rows[-1] if rows else {}).items()}
        final.update(
            trial=k,
            key=result["key"],
            termination=result["termination"],
            final_j_over_j_star=_clean(result.get("final_j_over_j_star")),
            skipped=result["skipped"],
        )
        tune.report(final)

    run_trial.__name__ = f"nac_sweep_{spec.name}".replace("-", "_")
    return run_trial


def run_ray(
    sweep: Union[str, os.PathLike],
    out: Union[str, os.PathLike],
    *,
    storage_path: Optional[Union[str, os.PathLike]] = None,
    max_concurrent_trials: Optional[int] = None,
    report_every: int = 1,
    resources_per_trial: Optional[dict] = None,
):
    """Runs every trial of the sweep under ``ray.tune.Tuner`` (on the cluster that
    ``ray.init`` connected to, or a local one) and writes the trial directories into ``out``,
    then returns Tune's ``ResultGrid``. ``storage_path`` is where Tune keeps its own records
    (default ``out/ray``)."""
    from ray import tune

    spec = load(sweep)
    out_path = pathlib.Path(out).resolve()
    spec.open_dir(str(out_path))
    train = trainable(sweep, out_path, report_every=report_every)
    if resources_per_trial is not None:
        train = tune.with_resources(train, resources_per_trial)
    tuner = tune.Tuner(
        train,
        param_space=search_space(spec),
        tune_config=tune.TuneConfig(max_concurrent_trials=max_concurrent_trials),
        run_config=tune.RunConfig(
            name=spec.name,
            storage_path=str(pathlib.Path(storage_path).resolve() if storage_path else out_path / "ray"),
            verbose=0,
        ),
    )
    return tuner.fit()


def run_local(sweep: SweepSource, out: Union[str, os.PathLike], *, shard: str = "0/1", threads: Optional[int] = None) -> dict:
    """Runs the sweep's unfinished trials of ``shard`` here, in parallel, into ``out`` (what
    ``cargo xtask sweep FILE --out OUT --shard I/N --threads T`` does); returns
    ``in_shard, skipped, ran, errors, seconds``."""
    return load(sweep).run(str(pathlib.Path(out).resolve()), shard=shard, threads=threads)


def aggregate(out: Union[str, os.PathLike], *, to: Optional[Union[str, os.PathLike]] = None, resamples: int = 2000) -> str:
    """Statistics across seeds of the sweep in ``out`` (``cargo xtask aggregate``), written
    into ``to`` (default ``out/aggregate``); returns the Markdown ranking."""
    return aggregate_sweep(str(out), None if to is None else str(to), resamples)
