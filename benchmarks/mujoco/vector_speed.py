"""Sync against Async vector environments for `nac.train` (docs/mujoco.md, "Vector
environments"): the whole-run throughput of the batch learner with 1 or 2 copies stepped in
this process (`gymnasium.vector.SyncVectorEnv`) or 2 copies in worker processes
(`AsyncVectorEnv`), on the same tasks, seed and budget.

    python vector_speed.py [--steps N] [--repeats R] [--task T,…] [--out FILE]

Each configuration runs `repeats` times in turn (interleaved, so a change in the machine's
load hits every configuration alike); the table gives the median steps per second of the
whole call (environment + learner + the Python between them) and of the environment alone.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import statistics
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
OUT = HERE.parents[1] / "docs" / "mujoco" / "vector-speed.md"
TASKS = ["InvertedPendulum-v5", "Hopper-v5", "HalfCheetah-v5"]
CONFIGS = [("sync", 1), ("sync", 2), ("async", 2)]


def one(task: str, mode: str, n: int, steps: int) -> dict:
    import nac

    t = time.perf_counter()
    res = nac.train(task, total_steps=steps, seed=0, num_envs=n, vectorization=mode, progress=False)
    wall = time.perf_counter() - t
    return {"wall_s": wall, "env_s": res.env_seconds, "steps": int(res.history[-1]["step"])}


def cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_line() -> str:
    """The CPU, its logical CPU count and the load average now, for a results file's header."""
    load = os.getloadavg()
    return (f"CPU: {cpu_name()}, {os.cpu_count()} logical CPUs; load average at the end "
            f"{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (1 / 5 / 15 min).")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=40_960)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--task", default=",".join(TASKS))
    p.add_argument("--out", default=str(OUT))
    args = p.parse_args(argv)
    tasks = [t for t in args.task.split(",") if t]
    results: dict = {}
    for r in range(args.repeats):
        for task in tasks:
            for mode, n in CONFIGS:
                x = one(task, mode, n, args.steps)
                results.setdefault((task, mode, n), []).append(x)
                print(f"[{r + 1}/{args.repeats}] {task} {mode}×{n}: {x['steps'] / x['wall_s']:.0f} steps/s "
                      f"(env {x['env_s']:.1f} s of {x['wall_s']:.1f} s)", flush=True)
    lines = [
        "# Sync against Async vector environments (benchmarks/mujoco/vector_speed.py)",
        "",
        machine_line(),
        f"Budget {args.steps} steps, seed 0, the defaults otherwise; median of {args.repeats} interleaved runs.",
        "",
        "| task | vectorization | copies | steps/s (whole run) | env share of wall |",
        "|---|---|---|---|---|",
    ]
    for (task, mode, n), xs in results.items():
        sps = statistics.median(x["steps"] / x["wall_s"] for x in xs)
        share = statistics.median(x["env_s"] / x["wall_s"] for x in xs)
        lines.append(f"| {task} | {mode} | {n} | {sps:.0f} | {share:.2f} |")
    text = "\n".join(lines) + "\n"
    pathlib.Path(args.out).write_text(text)
    (pathlib.Path(args.out).with_suffix(".json")).write_text(
        json.dumps({f"{k[0]}|{k[1]}|{k[2]}": v for k, v in results.items()}, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
