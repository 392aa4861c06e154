#!/usr/bin/env bash
# The MuJoCo benchmark in one command (docs/mujoco.md):
#
#   benchmarks/mujoco/run.sh                       # every unfinished trial, then the report
#   benchmarks/mujoco/run.sh --learner trpo        # only the peer
#   benchmarks/mujoco/run.sh --shard 1/3           # one shard of the plan (k mod 3 = 1)
#   benchmarks/mujoco/run.sh ablate --task Hopper-v5  # the ablations (ablate.py), then their table
#
# Makes its own venv, target/bench-venv (gymnasium[mujoco], sb3-contrib with torch, and this
# project's package: pip install ./crates/nac-py), re-installing only what changed; then runs
# the unfinished trials at low priority (nice -n 19), one at a time, into docs/mujoco/runs/,
# and rewrites docs/mujoco/{table.md,table.csv,walltime.md,curves-*.svg,versions.txt}.
# Interrupt it at any moment and run it again: finished trials are kept, the interrupted one
# starts over. Arguments go to `bench.py run` (see `bench.py run --help`).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
VENV=$ROOT/target/bench-venv
PY=$VENV/bin/python
REQ=benchmarks/mujoco/requirements.txt

if [ ! -x "$PY" ]; then
    echo "== creating $VENV"
    "${NAC_PYTHON:-python3}" -m venv "$VENV"
fi
stamp_req=$(sha256sum "$REQ" | cut -c1-16)
if [ "$(cat "$VENV/.bench-req" 2>/dev/null)" != "$stamp_req" ]; then
    echo "== pip install -r $REQ (first time: about 3 min, 5.8 GB with torch's CUDA wheels)"
    "$PY" -m pip install --quiet --disable-pip-version-check -r "$REQ"
    echo "$stamp_req" > "$VENV/.bench-req"
fi
# the project's package, rebuilt when the Rust or Python sources changed
stamp_nac=$(git rev-parse HEAD:crates 2>/dev/null || echo none)$(git status --porcelain -- crates | sha256sum | cut -c1-8)
if [ "${BENCH_SKIP_NAC:-0}" != 1 ] && [ "$(cat "$VENV/.bench-nac" 2>/dev/null)" != "$stamp_nac" ]; then
    echo "== pip install ./crates/nac-py (maturin builds the Rust extension)"
    "$PY" -m pip install --quiet --disable-pip-version-check ./crates/nac-py
    echo "$stamp_nac" > "$VENV/.bench-nac"
fi

if [ "${1:-}" = ablate ]; then
    shift
    status=0
    nice -n 19 "$PY" benchmarks/mujoco/ablate.py run "$@" || status=$?
    "$PY" benchmarks/mujoco/ablate.py report
    exit $status
fi
nice -n 19 "$PY" benchmarks/mujoco/bench.py env > /dev/null
status=0
nice -n 19 "$PY" benchmarks/mujoco/bench.py run "$@" || status=$?
"$PY" benchmarks/mujoco/bench.py report
exit $status
