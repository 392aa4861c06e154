"""The MuJoCo benchmark: this project's learner against sb3-contrib TRPO (docs/mujoco.md).

    python bench.py run    [--out DIR] [--shard I/N] [--learner trpo,nac] [--task T,…] [--seed S,…] [--max-trials K] [--list]
    python bench.py report [--out DIR]
    python bench.py status [--out DIR]
    python bench.py env    [--out DIR]

Normally started through `benchmarks/mujoco/run.sh`, which makes the venv first.
A finished trial is never rerun; a killed one is rerun from scratch (its temporary directory
removed); `--shard I/N` runs the trials k with k mod N = I of the whole plan.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import platform
import subprocess
import sys
import time
import traceback

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import plan  # noqa: E402
import store  # noqa: E402

ROOT = HERE.parents[1]
DEFAULT_OUT = ROOT / "docs" / "mujoco"


def learner_hyperparams() -> dict:
    hps = {"trpo": plan.trpo_hyperparams}
    try:
        import ours

        if ours.available():
            hps["nac"] = ours.hyperparams
    except ImportError:
        pass
    return hps


def runner(learner: str):
    if learner == "trpo":
        import trpo

        return trpo.run
    import ours

    return ours.run


def select(args) -> list[plan.Trial]:
    trials = plan.plan(learner_hyperparams())
    i, n = plan.parse_shard(args.shard)
    trials = plan.shard_of(trials, i, n)
    if args.learner:
        want = set(args.learner.split(","))
        trials = [t for t in trials if t.learner in want]
    if args.task:
        want = set(args.task.split(","))
        unknown = want - set(plan.TASKS)
        if unknown:
            raise SystemExit(f"--task: unknown {', '.join(sorted(unknown))}; expected some of {', '.join(plan.TASKS)}")
        trials = [t for t in trials if t.task in want]
    if args.seed:
        want = {int(s) for s in args.seed.split(",")}
        trials = [t for t in trials if t.seed in want]
    return trials


def versions() -> dict:
    out = {"python": platform.python_version()}
    try:
        out["commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True, cwd=ROOT).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    from importlib import metadata

    for pkg in ("nac-rl", "nac", "gymnasium", "mujoco", "torch", "stable_baselines3", "sb3-contrib", "numpy"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    build = native_build()
    if build:
        out["nac_native_sha256"] = build
    return out


def native_build() -> str | None:
    """The first 16 hex digits of the SHA-256 of the imported `nac._native` library: which
    build ran, where the checkout's commit (`versions()["commit"]`) may not be what is
    installed (a venv that imports another copy of the package). None without the package."""
    import hashlib

    try:
        import nac._native as native
    except ImportError:
        return None
    with open(native.__file__, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()[:16]


def run_one(t: plan.Trial, runs: pathlib.Path) -> bool:
    removed = store.clean_leftovers(runs, t.name)
    for p in removed:
        print(f"  removed the unfinished {p.name}", flush=True)
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())

    def progress(row):
        print(f"  step {row['step']:>8}: eval {row['eval_mean']:10.1f}  (wall {row['wall_s']:.0f} s, env {row['env_s']:.0f} s)", flush=True)

    result = runner(t.learner)(t, progress=progress)
    rows = result["rows"]
    meta = {
        "name": t.name,
        "key": t.key,
        **t.spec(),
        "steps": result["steps"],
        "budget_independent": bool(result.get("budget_independent", False)),
        "totals": result["totals"],
        "started": started,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "versions": versions(),
        "notes": result.get("notes", ""),
    }
    expected = [c for c in range(0, t.budget + 1, plan.PROTOCOL["eval_every"])]
    if [r["step"] for r in rows] != expected:
        raise RuntimeError(f"{t.name}: evaluated at {[r['step'] for r in rows]}, not at {expected}")
    store.write_trial(runs, t.name, {store.CURVE_FILE: store.curve_text(rows), store.TRIAL_FILE: json.dumps(meta, indent=1, sort_keys=True) + "\n"})
    return True


def cmd_run(args) -> int:
    out = pathlib.Path(args.out)
    runs = out / "runs"
    trials = select(args)
    todo = [t for t in trials if not store.is_finished(runs, t.name)]
    print(f"{len(trials)} trial(s) selected, {len(trials) - len(todo)} finished, {len(todo)} to run", flush=True)
    if args.list:
        for t in todo:
            print(f"  {t.name}")
        return 0
    failed = 0
    for k, t in enumerate(todo[: args.max_trials] if args.max_trials else todo):
        print(f"[{k + 1}/{len(todo)}] {t.name}", flush=True)
        t0 = time.time()
        try:
            run_one(t, runs)
            print(f"  finished in {time.time() - t0:.0f} s", flush=True)
        except KeyboardInterrupt:
            raise
        except Exception:  # noqa: BLE001 — one failing trial must not stop the others
            failed += 1
            err = traceback.format_exc()
            print(err, file=sys.stderr, flush=True)
            (out / "errors").mkdir(parents=True, exist_ok=True)
            (out / "errors" / f"{t.name}.txt").write_text(err)
    return 1 if failed else 0


def cmd_status(args) -> int:
    runs = pathlib.Path(args.out) / "runs"
    trials = select(args)
    by = {}
    for t in trials:
        k = (t.learner, t.task, t.budget)
        d = by.setdefault(k, [0, 0])
        d[0] += store.is_finished(runs, t.name)
        d[1] += 1
    for (learner, task, budget), (f, n) in by.items():
        print(f"{learner:5} {task:20} {budget // 1000:>5}k  {f}/{n} finished")
    return 0


def cmd_env(args) -> int:
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    lines = ["# Versions and machine of the benchmark run", ""]
    for k, v in versions().items():
        lines.append(f"{k}=={v}")
    for cmd in (["rustc", "-V"], ["cargo", "-V"]):
        try:
            lines.append(subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT).stdout.strip())
        except (OSError, subprocess.CalledProcessError):
            lines.append(f"{cmd[0]}: not found")
    lines += ["", "## lscpu", ""]
    try:
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        keep = ("Architecture", "Model name", "CPU(s)", "Thread(s) per core", "Core(s) per socket", "L1d", "L2", "L3", "Hypervisor")
        lines += [ln for ln in lscpu.splitlines() if ln.startswith(keep)]
    except (OSError, subprocess.CalledProcessError):
        lines.append("lscpu: not available")
    (out / "versions.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


def cmd_report(args) -> int:
    import report

    out = pathlib.Path(args.out)
    files = report.write(out, planned=plan.plan(learner_hyperparams()))
    doc = out.parent / "mujoco.md"
    if out.resolve() == DEFAULT_OUT.resolve() and doc.exists():
        # the status counts trials under their keys; without an installed `nac` its
        # trials' keys are unknown, so none of its runs can be shown to be the plan's
        hps = learner_hyperparams()
        hps.setdefault("nac", lambda task: {"nac": "not installed"})
        planned = plan.plan(hps)
        report.update_doc(doc, out, planned)
        files.append(str(doc.relative_to(ROOT)))
    print((pathlib.Path(args.out) / "table.md").read_text())
    print("wrote", ", ".join(files))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    for name in ("run", "status", "report", "env"):
        s = sub.add_parser(name)
        s.add_argument("--out", default=str(DEFAULT_OUT), help="results directory (default docs/mujoco)")
        if name in ("run", "status"):
            s.add_argument("--shard", default="0/1", help="I/N: the trials k with k mod N = I")
            s.add_argument("--learner", default="", help="comma-separated: trpo, nac")
            s.add_argument("--task", default="", help="comma-separated task ids")
            s.add_argument("--seed", default="", help="comma-separated seeds")
        if name == "run":
            s.add_argument("--max-trials", type=int, default=0, help="stop after K trials (0: all)")
            s.add_argument("--list", action="store_true", help="list the trials that would run, run nothing")
    args = p.parse_args(argv)
    return {"run": cmd_run, "status": cmd_status, "report": cmd_report, "env": cmd_env}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
