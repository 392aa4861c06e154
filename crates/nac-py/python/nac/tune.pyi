"""Type stubs of nac.tune (sweeps from Python and on Ray Tune)."""

import os
from typing import Any, Callable, Optional, Union

from ._native import SweepSpec

SweepSource = Union[str, os.PathLike[str], SweepSpec]
SEED_INDEX: str

def load(sweep: SweepSource) -> SweepSpec: ...
def search_space(sweep: SweepSource) -> dict[str, Any]: ...
def trial_of(spec: SweepSpec, config: dict[str, Any]) -> int: ...
def trainable(sweep: SweepSource, out: Union[str, os.PathLike[str]], *,
              report_every: int = 1) -> Callable[[dict[str, Any]], None]: ...
def run_ray(
    sweep: Union[str, os.PathLike[str]],
    out: Union[str, os.PathLike[str]],
    *,
    storage_path: Optional[Union[str, os.PathLike[str]]] = None,
    max_concurrent_trials: Optional[int] = None,
    report_every: int = 1,
    resources_per_trial: Optional[dict[str, Any]] = None,
) -> Any: ...
def run_local(sweep: SweepSource, out: Union[str, os.PathLike[str]], *, shard: str = "0/1",
              threads: Optional[int] = None) -> dict[str, Any]: ...
def aggregate(out: Union[str, os.PathLike[str]], *, to: Optional[Union[str, os.PathLike[str]]] = None,
              resamples: int = 2000) -> str: ...

__all__ = ["load", "search_space", "trainable", "trial_of", "run_ray", "run_local", "aggregate", "SEED_INDEX"]
