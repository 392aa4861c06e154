#!/usr/bin/env bash
# A Slurm job array over one sweep: task I of N runs `--shard I/N`, writing into one
# directory on the shared file system; no coordinator, and a task that is killed or
# preempted is simply resubmitted (finished trials are skipped). See docs/sweeps.md.
#
#   cargo build --release -p xtask                      # once, on the login node
#   sbatch --array=0-7 docs/sweeps/slurm-array.sh       # 8 tasks: shards 0/8 … 7/8
#   target/release/xtask aggregate "$OUT"               # when they are done (or while they run)
#
#SBATCH --job-name=nac-sweep
#SBATCH --cpus-per-task=2
#SBATCH --time=00:30:00
#SBATCH --output=nac-sweep-%A_%a.out
set -euo pipefail

SWEEP=${SWEEP:-docs/sweeps/fig2-alpha.toml}
OUT=${OUT:-$HOME/nac-sweeps/$(basename "$SWEEP" .toml)}   # on the shared file system
XTASK=${NAC_XTASK:-target/release/xtask}                  # the binary built above

I=${SLURM_ARRAY_TASK_ID:?run me with sbatch --array=0-(N-1)}
N=${SLURM_ARRAY_TASK_COUNT:-$((SLURM_ARRAY_TASK_MAX - SLURM_ARRAY_TASK_MIN + 1))}

exec "$XTASK" sweep "$SWEEP" --out "$OUT" --shard "$I/$N" --threads "${SLURM_CPUS_PER_TASK:-1}"
