"""This project's wall time against TRPO's for the same training steps, measured side by
side (docs/mujoco.md, "Speed at equal steps"): issue 22's target is ≤ ⅓.

    python wall_ratio.py [--steps N] [--repeats R] [--task T,…] [--out FILE]
    python wall_ratio.py --nac-only [--steps N] [--task T,…|all] [--out FILE]

The benchmark's own runs (bench.py) also time both learners, but at different moments of a
shared machine's load; here each task trains `nac.train` with its defaults and sb3-contrib's
TRPO with the zoo's hyperparameters (plan.trpo_hyperparams, one torch thread) for the same
budget, seed 0, with no evaluation, in turn (interleaved `repeats` times, so a change of the
machine's load hits both alike). nac runs twice: with its default of fitting the value
baseline on a second thread while the next batch is collected and its passes over a batch
in two halves on rayon's pool, and on one thread (`concurrent_baseline=False` and
`RAYON_NUM_THREADS=1`, in a process of its own: the pool's size is fixed when it starts), as
TRPO's one torch thread; the two give the same bits. The table gives the median wall time
of each, their ratio, and nac's learner/env (the time the run waited for the learner over
the environment's time, from its history). Run it inside the benchmark's venv (run.sh
makes it).

`--nac-only` times this project's learner alone (no TRPO), one run at a time, for the
learner/env target on every task: nac's wall time and learner/env with the defaults and on
one thread, into docs/mujoco/learner-env.md (`--task all`: the benchmark's six tasks).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import plan  # noqa: E402
from bench import versions  # noqa: E402
from vector_speed import machine_line  # noqa: E402

OUT = HERE.parents[1] / "docs" / "mujoco" / "wall-ratio.md"
OUT_NAC = HERE.parents[1] / "docs" / "mujoco" / "learner-env.md"
TASKS = ["InvertedPendulum-v5", "Hopper-v5", "HalfCheetah-v5"]


def nac_wall(task: str, steps: int, concurrent: bool = True) -> tuple[float, int, float, dict]:
    """Wall time, steps, learner/env, and the learner's parts over the environment's time
    (`parts`: the per-step crossing, the update less its solve, the solve for the natural
    gradient; the conjugate-gradient steps per update and the solve's milliseconds per
    iteration), from the run's history."""
    import nac

    t = time.perf_counter()
    res = nac.train(task, total_steps=steps, seed=0, progress=False, concurrent_baseline=concurrent)
    wall = time.perf_counter() - t
    h = res.history
    total = lambda k: sum(r[k] for r in h)  # noqa: E731
    env, learner, update, solve = (total(k) for k in ("env_seconds", "learner_seconds", "update_seconds", "solve_seconds"))
    parts = {
        "crossing": (learner - update) / env,
        "update_rest": (update - solve) / env,
        "solve": solve / env,
        "cg_steps": total("cg_iterations") / len(h),
        "solve_ms": 1e3 * solve / len(h),
        "env_ms": 1e3 * env / len(h),
    }
    return wall, int(res.total_steps), learner / env, parts


def nac_one_thread(task: str, steps: int) -> tuple[float, int, float, dict]:
    """`nac_wall` without the concurrent fit, in a child process whose rayon pool has one
    thread (timed inside the child, so its start-up is not counted)."""
    import os
    import subprocess

    env = dict(os.environ, RAYON_NUM_THREADS="1")
    cmd = [sys.executable, str(pathlib.Path(__file__).resolve()), "--one-thread-run", task, str(steps)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    wall, n, ratio, parts = json.loads(out.stdout.strip().splitlines()[-1])
    return float(wall), int(n), float(ratio), parts


def trpo_wall(task: str, steps: int) -> tuple[float, int, float]:
    import torch
    from sb3_contrib import TRPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    hp = dict(plan.trpo_hyperparams(task))
    normalize, n_envs, policy = hp.pop("normalize"), hp.pop("n_envs"), hp.pop("policy")
    t = time.perf_counter()
    venv = make_vec_env(task, n_envs=n_envs, seed=0)
    if normalize:
        venv = VecNormalize(venv, gamma=hp["gamma"])
    model = TRPO(policy, venv, seed=0, device="cpu", verbose=0, **hp).learn(total_timesteps=steps)
    return time.perf_counter() - t, int(model.num_timesteps), float("nan")


def measure(tasks: list[str], steps: int, repeats: int, runners) -> dict:
    """Each `(name, fn)` of `runners` on each task, `repeats` times interleaved (so a change
    of the machine's load hits all alike): `{(task, name): [fn's result, …]}`."""
    runs: dict = {}
    for r in range(repeats):
        for task in tasks:
            for name, fn in runners:
                got = fn(task, steps)
                runs.setdefault((task, name), []).append(got)
                w, n, ratio = got[:3]
                shown = f", learner/env {ratio:.3f}" if ratio == ratio else ""  # TRPO's is NaN
                print(f"[{r + 1}/{repeats}] {task} {name}: {w:.1f} s for {n} steps{shown}", flush=True)
    return runs


def median(runs: dict, task: str, name: str, i: int) -> float:
    """The median over the repeats of entry `i` of `name`'s results on `task`."""
    return statistics.median(x[i] for x in runs[(task, name)])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=50_000)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--task", default=",".join(TASKS))
    p.add_argument("--out", default=None, help="default docs/mujoco/wall-ratio.md (learner-env.md with --nac-only)")
    p.add_argument("--nac-only", action="store_true", help="time this project's learner alone")
    p.add_argument("--one-thread-run", nargs=2, metavar=("TASK", "STEPS"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.one_thread_run:
        task, steps = args.one_thread_run
        print(json.dumps(nac_wall(task, int(steps), concurrent=False)))
        return 0
    tasks = plan.TASKS if args.task == "all" else [t for t in args.task.split(",") if t]
    if args.nac_only:
        return nac_only(tasks, args.steps, args.repeats, pathlib.Path(args.out or OUT_NAC))
    args.out = args.out or str(OUT)
    walls = measure(tasks, args.steps, args.repeats, (("nac", nac_wall), ("nac-1", nac_one_thread), ("trpo", trpo_wall)))
    lines = [
        "# This project's wall time against TRPO's, side by side (benchmarks/mujoco/wall_ratio.py)",
        "",
        machine_line(),
        f"Budget {args.steps} training steps, seed 0, no evaluation; median of {args.repeats} interleaved runs; "
        "nac with its defaults (the baseline's fit on a second thread, the passes over a batch in two halves "
        "on rayon's pool) and on one thread (`concurrent_baseline=False`, `RAYON_NUM_THREADS=1`), "
        "TRPO with the zoo's hyperparameters (one torch thread).",
        "Versions: " + ", ".join(f"{k} {v}" for k, v in versions().items()) + ".",
        "",
        "Each learner makes whole batches: nac's last batch ends at or before the budget, TRPO's at or",
        "after it, so the ratio is of the wall time per step.",
        "",
        "| task | nac wall s (steps) | nac, one thread | TRPO wall s (steps) | nac / TRPO per step | "
        "nac one thread / TRPO | nac learner/env | one thread |",
        "|---|---|---|---|---|---|---|---|",
    ]
    med = lambda task, k, i: median(walls, task, k, i)  # noqa: E731
    for task in tasks:
        (a, na), (a1, _), (b, nb) = ((med(task, k, 0), walls[(task, k)][0][1]) for k in ("nac", "nac-1", "trpo"))
        lines.append(
            f"| {task} | {a:.1f} ({na}) | {a1:.1f} | {b:.1f} ({nb}) | {(a / na) / (b / nb):.3f} | "
            f"{(a1 / na) / (b / nb):.3f} | {med(task, 'nac', 2):.2f} | {med(task, 'nac-1', 2):.2f} |"
        )
    text = "\n".join(lines) + "\n"
    pathlib.Path(args.out).write_text(text)
    pathlib.Path(args.out).with_suffix(".json").write_text(
        json.dumps({f"{k[0]}|{k[1]}": v for k, v in walls.items()}, indent=1) + "\n")
    print(text)
    return 0


def nac_only(tasks: list[str], steps: int, repeats: int, out: pathlib.Path) -> int:
    """This project's learner alone on `tasks`: the median over `repeats` of the wall time
    and learner/env, with the defaults and on one thread, one run at a time."""
    runs = measure(tasks, steps, repeats, (("nac", nac_wall), ("nac-1", nac_one_thread)))
    med = lambda task, k, i: median(runs, task, k, i)  # noqa: E731
    lines = [
        "# This project's learner time against the environment's (benchmarks/mujoco/wall_ratio.py --nac-only)",
        "",
        machine_line(),
        f"Budget {steps} training steps, seed 0, no evaluation, one run at a time; median of {repeats} "
        "interleaved runs; nac with its defaults (the baseline's fit on a second thread, the passes over a "
        "batch in two halves on rayon's pool) and on one thread (`concurrent_baseline=False`, "
        "`RAYON_NUM_THREADS=1`). Issue 22's target: learner/env ≤ 0.10 on every task.",
        "Versions: " + ", ".join(f"{k} {v}" for k, v in versions().items()) + ".",
        "",
        "| task | nac wall s (steps) | nac learner/env | one thread: wall s | one thread: learner/env |",
        "|---|---|---|---|---|",
    ]
    for task in tasks:
        lines.append(
            f"| {task} | {med(task, 'nac', 0):.1f} ({runs[(task, 'nac')][0][1]}) | {med(task, 'nac', 2):.2f} | "
            f"{med(task, 'nac-1', 0):.1f} | {med(task, 'nac-1', 2):.2f} |"
        )
    part = lambda task, k, p: statistics.median(x[3][p] for x in runs[(task, k)])  # noqa: E731
    lines += [
        "",
        "The learner's time in parts, over the environment's time (medians; the history's "
        "`learner_seconds`, `update_seconds`, `solve_seconds`): the per-step crossing (actions and "
        "observations), the update less its solve, and the solve for the natural gradient (the "
        "conjugate gradient's Fisher products), with the conjugate-gradient steps per update and the "
        "solve's and the environment's milliseconds per iteration.",
        "",
        "| task | crossing | update less solve | solve | CG steps | solve ms | env ms | "
        "one thread: crossing | update less solve | solve | solve ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for task in tasks:
        a = [part(task, "nac", p) for p in ("crossing", "update_rest", "solve", "cg_steps", "solve_ms", "env_ms")]
        b = [part(task, "nac-1", p) for p in ("crossing", "update_rest", "solve", "solve_ms")]
        lines.append(
            f"| {task} | {a[0]:.3f} | {a[1]:.3f} | {a[2]:.3f} | {a[3]:.1f} | {a[4]:.1f} | {a[5]:.0f} | "
            f"{b[0]:.3f} | {b[1]:.3f} | {b[2]:.3f} | {b[3]:.1f} |"
        )
    text = "\n".join(lines) + "\n"
    out.write_text(text)
    out.with_suffix(".json").write_text(json.dumps({f"{k[0]}|{k[1]}": v for k, v in runs.items()}, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
