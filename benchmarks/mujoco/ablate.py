"""Ablations of this project's learner: one hyperparameter changed at a time from the defaults
of 2026-12-24 (`REFERENCE_DEFAULTS`: the linear policy), scored by the benchmark's protocol at 300 000 steps
(docs/mujoco.md, "Ablations").

    python ablate.py run    [--variant V,…] [--task T,…] [--seed S,…] [--list]
    python ablate.py report

Normally started as `benchmarks/mujoco/run.sh ablate …`, which makes the venv first. Trials
are keyed like the benchmark's (plan.Trial: the protocol, the defaults, the overrides, task,
budget, seed) and stored in docs/mujoco/ablation/runs/: a finished trial is never rerun, an
interrupted one starts over, so the command resumes where it stopped.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import plan  # noqa: E402
import stats  # noqa: E402
import store  # noqa: E402

OUT = HERE.parents[1] / "docs" / "mujoco" / "ablation"
BUDGET = 300_000
SEEDS = [0, 1]

# The two MLP settings most variants start from (the package's defaults of their sessions):
# the relative ridge of 10, and TRPO's absolute damping (the current defaults). A variant's
# dict is its whole override, so its trial key is unchanged by writing it as one of these
# plus its own change.
_MLP_RIDGE10 = {"policy": "mlp", "fisher": "analytic", "ridge": 10.0, "epsilon": 0.01, "lam": 0.95, "baseline": "mlp"}
_MLP_DAMPED = {**_MLP_RIDGE10, "ridge": 0.0, "damping": 0.1}

#: One change each from the defaults; "defaults" is the reference row.
VARIANTS: dict[str, dict] = {
    "defaults": {},
    "gamma=0.995": {"gamma": 0.995},
    "epsilon=0.02": {"epsilon": 0.02},
    "init_std=0.5": {"init_std": 0.5},
    "policy=rff": {"policy": "rff"},
    "gamma=0.999": {"gamma": 0.999},
    "epsilon=0.01": {"epsilon": 0.01},
    "batch_steps=4096": {"batch_steps": 4096},
    "lam=0.95": {"lam": 0.95},
    "epsilon=0.1": {"epsilon": 0.1},
    "backtracking": {"backtracking": True},
    "fisher=analytic": {"fisher": "analytic"},
    # added with the options of the session of 2026-12-24 (names join changes with "+")
    "gamma=0.9999+lam=0.99": {"gamma": 0.9999, "lam": 0.99},
    "baseline_features=200": {"baseline_features": 200},
    "policy=mlp": {"policy": "mlp"},
    "policy=mlp+fisher=analytic+ridge=0.1": {"policy": "mlp", "fisher": "analytic", "ridge": 0.1},
    "policy=mlp+fisher=analytic+ridge=0.1+epsilon=0.01+lam=0.95": {
        "policy": "mlp", "fisher": "analytic", "ridge": 0.1, "epsilon": 0.01, "lam": 0.95,
    },
    "policy=mlp+fisher=analytic+ridge=1+epsilon=0.01+lam=0.95": {
        "policy": "mlp", "fisher": "analytic", "ridge": 1.0, "epsilon": 0.01, "lam": 0.95,
    },
    "policy=mlp+fisher=analytic+ridge=10+epsilon=0.01+lam=0.95": {
        "policy": "mlp", "fisher": "analytic", "ridge": 10.0, "epsilon": 0.01, "lam": 0.95,
    },
    "policy=mlp+fisher=analytic+ridge=30+epsilon=0.01+lam=0.95": {
        "policy": "mlp", "fisher": "analytic", "ridge": 30.0, "epsilon": 0.01, "lam": 0.95,
    },
    "policy=mlp+fisher=analytic+ridge=10+epsilon=0.01+lam=0.95+backtracking": {
        "policy": "mlp", "fisher": "analytic", "ridge": 10.0, "epsilon": 0.01, "lam": 0.95, "backtracking": True,
    },
    "policy=mlp+fisher=analytic+ridge=10+epsilon=0.01+lam=0.95+baseline=mlp": _MLP_RIDGE10,
    "policy=mlp+fisher=analytic+ridge=10+epsilon=0.01+lam=0.95+backtracking+baseline=mlp": {
        "policy": "mlp", "fisher": "analytic", "ridge": 10.0, "epsilon": 0.01, "lam": 0.95, "backtracking": True,
        "baseline": "mlp",
    },
    "policy=mlp+fisher=analytic+ridge=10+epsilon=0.01+lam=0.95+baseline=mlp+gamma=0.9999": {**_MLP_RIDGE10, "gamma": 0.9999},
    # the session of 2026-12-25 (second): TRPO's absolute damping (cg_damping 0.1) in place of
    # the relative ridge, and TRPO's two environment copies
    "policy=mlp+fisher=analytic+ridge=0+epsilon=0.01+lam=0.95+baseline=mlp+damping=0.1": _MLP_DAMPED,
    "policy=mlp+fisher=analytic+ridge=10+epsilon=0.01+lam=0.95+baseline=mlp+num_envs=2": {**_MLP_RIDGE10, "num_envs": 2},
    "policy=mlp+fisher=analytic+ridge=0+epsilon=0.01+lam=0.95+baseline=mlp+damping=0.1+damped_step": {
        **_MLP_DAMPED, "damped_step": True,
    },
    "policy=mlp+fisher=analytic+ridge=10+epsilon=0.01+lam=0.95+baseline=mlp+fisher_subsample=4": {
        **_MLP_RIDGE10, "fisher_subsample": 4,
    },
    "policy=mlp+fisher=analytic+ridge=0+epsilon=0.01+lam=0.95+baseline=mlp+damping=0.1+mlp_init=orthogonal": {
        **_MLP_DAMPED, "mlp_init": "orthogonal",
    },
    "policy=mlp+fisher=analytic+ridge=0+epsilon=0.01+lam=0.95+baseline=mlp+damping=0.1+fisher_subsample=4": {
        **_MLP_DAMPED, "fisher_subsample": 4,
    },
    "policy=mlp+fisher=analytic+ridge=0+epsilon=0.01+lam=0.95+baseline=mlp+damping=0.1+num_envs=2": {
        **_MLP_DAMPED, "num_envs": 2,
    },
    "policy=mlp+fisher=analytic+ridge=0+epsilon=0.01+lam=0.95+baseline=mlp+damping=0.1+gamma=0.9999": {
        **_MLP_DAMPED, "gamma": 0.9999,
    },
    "policy=mlp+fisher=analytic+ridge=0+epsilon=0.02+lam=0.95+baseline=mlp+damping=0.1": {**_MLP_DAMPED, "epsilon": 0.02},
    "policy=mlp+fisher=analytic+ridge=0+epsilon=0.01+lam=0.95+baseline=mlp+damping=0.1+cg_iterations=10": {
        **_MLP_DAMPED, "cg_iterations": 10,
    },
    # the zoo's HalfCheetah setting for TRPO (target_kl 0.04) on the current defaults
    "policy=mlp+fisher=analytic+ridge=0+epsilon=0.04+lam=0.95+baseline=mlp+damping=0.1": {**_MLP_DAMPED, "epsilon": 0.04},
    "baseline=mlp": {"baseline": "mlp"},
    "policy=mlp+fisher=analytic+ridge=0.1+epsilon=0.01+lam=0.95+baseline=mlp": {
        "policy": "mlp", "fisher": "analytic", "ridge": 0.1, "epsilon": 0.01, "lam": 0.95, "baseline": "mlp",
    },
}

#: The defaults every variant changes one thing from: the package's defaults when the
#: ablation was run (2026-12-24, the linear policy with the undamped empirical natural
#: gradient), pinned here so that new package defaults neither change the trials' keys nor
#: what they run (ours.run passes the trial's defaults explicitly).
REFERENCE_DEFAULTS: dict = {
    "backtracking": False,
    "baseline_ridge": 1e-05,
    "batch_steps": 2048,
    "cg_iterations": 25,
    "epsilon": 0.05,
    "features": 300,
    "fisher": "empirical",
    "gamma": 0.99,
    "init_std": 1.0,
    "lam": 0.97,
    "min_log_std": -5.0,
    "normalize_advantages": True,
    "num_envs": 1,
    "policy": "linear",
    "ridge": 0.0001,
    "solver": "auto",
    "vectorization": "sync",
}

#: The seeds the report reads (a variant may be run on more seeds than SEEDS, e.g. to see
#: whether a single seed's result holds).
REPORT_SEEDS = [0, 1, 2, 3, 4]

#: Seeds no choice was made on: the defaults were picked from REPORT_SEEDS, which are also
#: the benchmark's seeds, so a chosen variant is run on these too, and the report sets the two
#: side by side (`heldout.md`) — a choice that only fit its seeds shows as a gap.
HELD_OUT_SEEDS = [5, 6, 7, 8, 9]


def trials(variants=None, tasks=None, seeds=None, budget: int = BUDGET) -> list[tuple[str, plan.Trial]]:
    import ours

    out = []
    for v in variants or VARIANTS:
        if v not in VARIANTS:
            raise SystemExit(f"--variant: unknown {v!r}; expected some of {', '.join(VARIANTS)}")
        for task in tasks or plan.TASKS:
            base = {"nac_version": ours.package_version(), "defaults": REFERENCE_DEFAULTS}
            hp = {**base, "overrides": VARIANTS[v]} if VARIANTS[v] else base
            for s in seeds or SEEDS:
                out.append((v, plan.Trial("nac", task, budget, s, hp)))
    return out


def cmd_run(args) -> int:
    import bench

    runs = OUT / "runs"
    sel = trials(_split(args.variant), _split(args.task), [int(s) for s in _split(args.seed)] or None, args.budget)
    # variant by variant (in VARIANTS' order, most telling first), cheapest task first: a
    # partial run fills whole rows of the table
    sel.sort(key=lambda vt: (vt[1].seed, list(VARIANTS).index(vt[0]), plan.TASKS.index(vt[1].task)))
    todo = [(v, t) for v, t in sel if not store.is_finished(runs, t.name)]
    print(f"{len(sel)} ablation trial(s), {len(sel) - len(todo)} finished, {len(todo)} to run", flush=True)
    failed = 0
    for k, (v, t) in enumerate(todo):
        print(f"[{k + 1}/{len(todo)}] {v}: {t.name}", flush=True)
        if args.list:
            continue
        try:
            bench.run_one(t, runs)
        except KeyboardInterrupt:
            raise
        except Exception as e:  # noqa: BLE001 — one failing trial must not stop the others
            failed += 1
            print(f"  failed: {e!r}", file=sys.stderr, flush=True)
    return 1 if failed else 0


def _finals(runs: pathlib.Path, seeds) -> dict:
    """`(variant, task) → [return at BUDGET of each finished trial on seeds]`."""
    rows = {}
    for v, t in trials(seeds=seeds):
        d = runs / t.name
        if not store.is_finished(runs, t.name):
            continue
        curve = store.read_curve(d / store.CURVE_FILE)
        final = [r for r in curve if r["step"] == BUDGET]
        if final:
            rows.setdefault((v, t.task), []).append(float(final[0]["eval_mean"]))
    return rows


#: The longer budget some variants are also run at (`run --budget 1000000`): long.md.
LONG_BUDGET = 1_000_000


def long_table(runs: pathlib.Path) -> str:
    """Variants run at LONG_BUDGET on the report's seeds: IQM [95% bootstrap CI] at 300 000
    (read off the long run) and at LONG_BUDGET, per task that has such runs."""
    cells: dict = {}
    for v, t in trials(seeds=REPORT_SEEDS, budget=LONG_BUDGET):
        if not store.is_finished(runs, t.name):
            continue
        curve = store.read_curve(runs / t.name / store.CURVE_FILE)
        for at in (BUDGET, LONG_BUDGET):
            hit = [r for r in curve if r["step"] == at]
            if hit:
                cells.setdefault((v, t.task, at), []).append(float(hit[0]["eval_mean"]))
    keys = sorted({(v, task) for v, task, _ in cells}, key=lambda k: (list(VARIANTS).index(k[0]), plan.TASKS.index(k[1])))
    if not keys:
        return ""
    lines = [f"| variant | task | @ 300k (read off the {LONG_BUDGET // 1000}k run) | @ {LONG_BUDGET // 1000}k |",
             "|---|---|---|---|"]
    for v, task in keys:
        lines.append(f"| {v} | {task} | {_cell(cells.get((v, task, BUDGET)))} | {_cell(cells.get((v, task, LONG_BUDGET)))} |")
    return "\n".join(lines) + "\n"


def _cell(xs) -> str:
    if not xs:
        return "—"
    point, lo, hi = stats.stratified_bootstrap_ci([xs])
    return f"{point:.1f} [{lo:.1f}, {hi:.1f}] (n={len(xs)})"


def heldout_table(runs: pathlib.Path) -> str:
    """Each variant run on held-out seeds: its IQM [95% bootstrap CI] on the seeds the
    choice was made on and on the held-out ones, per task."""
    chosen, held = _finals(runs, REPORT_SEEDS), _finals(runs, HELD_OUT_SEEDS)
    variants = [v for v in VARIANTS if any(k[0] == v for k in held)]
    if not variants:
        return ""
    lines = ["| variant | seeds | " + " | ".join(plan.TASKS) + " |", "|---|---|" + "---|" * len(plan.TASKS)]
    for v in variants:
        for label, rows in (("0–4 (chosen on)", chosen), ("5–9 (held out)", held)):
            lines.append(f"| {v} | {label} | " + " | ".join(_cell(rows.get((v, t))) for t in plan.TASKS) + " |")
    return "\n".join(lines) + "\n"


def cmd_report(args) -> int:
    runs = OUT / "runs"
    rows = _finals(runs, REPORT_SEEDS)
    tasks = [t for t in plan.TASKS if any(k[1] == t for k in rows)]
    lines = [
        f"| variant | {' | '.join(tasks)} |",
        "|---|" + "---|" * len(tasks),
    ]
    for v in VARIANTS:
        cells = []
        for task in tasks:
            xs = rows.get((v, task))
            cells.append("—" if not xs else f"{stats.iqm(xs):.1f} (n={len(xs)})")
        if any(c != "—" for c in cells):
            lines.append(f"| {v} | {' | '.join(cells)} |")
    text = "\n".join(lines) + "\n"
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "table.md").write_text(text)
    (OUT / "variants.json").write_text(json.dumps(VARIANTS, indent=1) + "\n")
    held = heldout_table(runs)
    if held:
        (OUT / "heldout.md").write_text(held)
    long = long_table(runs)
    if long:
        (OUT / "long.md").write_text(long)
    print(text + ("\n" + held if held else "") + ("\n" + long if long else ""))
    return 0


def _split(s: str) -> list[str]:
    return [x for x in (s or "").split(",") if x]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--variant", default="")
    r.add_argument("--task", default="")
    r.add_argument("--seed", default="")
    r.add_argument("--list", action="store_true")
    r.add_argument("--budget", type=int, default=BUDGET,
                   help="training steps (300 000 unless given; the report's tables are of 300 000, "
                        "longer runs have their own table, long.md)")
    sub.add_parser("report")
    args = p.parse_args(argv)
    return {"run": cmd_run, "report": cmd_report}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
