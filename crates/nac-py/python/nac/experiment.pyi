"""Type stubs of nac.experiment (``cargo xtask run`` configs from Python)."""

import pathlib
from dataclasses import dataclass
from typing import Any, Optional, Union

import numpy as np
from numpy.typing import NDArray

@dataclass(frozen=True)
class Trial:
    trial: int
    termination: str
    detail: Optional[str]
    steps: int
    updates: int
    initial_params: NDArray[np.float64]
    final_params: NDArray[np.float64]
    final_j: Optional[float]
    final_policy_stable: Optional[bool]
    curve: dict[str, NDArray[np.float64]]
    diagnostics: dict[str, Any]

@dataclass(frozen=True)
class RunResult:
    name: str
    j_star: Optional[float]
    trials: list[Trial]

def run(config: Union[str, dict[str, Any], pathlib.Path], *,
        out: Optional[Union[str, pathlib.Path]] = None) -> RunResult: ...
