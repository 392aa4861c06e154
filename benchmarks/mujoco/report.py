"""The benchmark's aggregate: from the finished trials to the table (IQM and 95% bootstrap
interval per task, learner and budget), the wall times, and the learning-curve figures.
numpy only (no torch, no MuJoCo), so CI tests it."""

from __future__ import annotations

import csv
import io
import math
import pathlib

import numpy as np

import plan
import stats
import store
import svg

LABELS = {"trpo": "sb3-contrib TRPO", "nac": "nac (this project)"}


def score_at(meta: dict, rows: list[dict], step: int) -> float | None:
    """The run's evaluation at checkpoint `step`: from a run of that budget, or read off a
    longer run whose learner does not depend on its budget (`budget_independent`)."""
    if step > meta["budget"] or (step != meta["budget"] and not meta.get("budget_independent", False)):
        return None
    for r in rows:
        if r["step"] == step:
            return r["eval_mean"]
    return None


def load(runs: pathlib.Path) -> list[tuple[dict, list[dict]]]:
    out = []
    for meta in store.finished_trials(runs):
        out.append((meta, store.read_curve(meta["dir"] / store.CURVE_FILE)))
    return out


def cell(values: list[float], resamples: int) -> dict:
    if not values:
        return {"n": 0}
    p, lo, hi = stats.stratified_bootstrap_ci([values], stats.iqm, resamples=resamples)
    return {"n": len(values), "iqm": p, "lo": lo, "hi": hi, "values": values}


#: The table's columns: (learner, budget), the peer at the budget it runs, this project at both.
CELLS = (("trpo", 300_000), ("nac", 300_000), ("nac", 1_000_000))


def table(trials, cells=CELLS, resamples: int = 2000) -> list[dict]:
    """One row per task: for each (learner, budget) the IQM cell over seeds."""
    rows = []
    for task in plan.TASKS:
        row = {"task": task, "published_trpo_1m": plan.PUBLISHED_TRPO_1M.get(task)}
        for learner, b in cells:
            vals = []
            for meta, curve in trials:
                if meta["learner"] == learner and meta["task"] == task:
                    v = score_at(meta, curve, b)
                    if v is not None:
                        vals.append(v)
            row[(learner, b)] = cell(vals, resamples)
        rows.append(row)
    return rows


def _budget(b: int) -> str:
    return f"{b // 1000}k" if b < 1_000_000 else f"{b / 1e6:g}M"


def _fmt(c: dict) -> str:
    if c["n"] == 0:
        return "—"
    d = 1 if max(abs(c["iqm"]), abs(c["lo"]), abs(c["hi"])) < 100 else 0
    if c["n"] == 1:  # one seed: no interval to speak of
        return f"{c['iqm']:.{d}f} (n=1)"
    return f"{c['iqm']:.{d}f} [{c['lo']:.{d}f}, {c['hi']:.{d}f}] (n={c['n']})"


def table_markdown(rows, cells=CELLS) -> str:
    cols = list(cells)
    head = ["task"] + [f"{LABELS[learner]} @ {_budget(b)}" for learner, b in cols] + ["published TRPO @ 1M (reference)"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        pub = r["published_trpo_1m"]
        out.append("| " + " | ".join([r["task"]] + [_fmt(r[c]) for c in cols] + [str(pub) if pub is not None else "—"]) + " |")
    return "\n".join(out) + "\n"


def table_csv(rows, cells=CELLS) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["task", "learner", "budget", "n", "iqm", "ci_lo", "ci_hi", "values", "published_trpo_1m"])
    for r in rows:
        for learner, b in cells:
            c = r[(learner, b)]
            if c["n"]:
                w.writerow([r["task"], learner, b, c["n"], repr(c["iqm"]), repr(c["lo"]), repr(c["hi"]), " ".join(repr(v) for v in c["values"]), r["published_trpo_1m"] or ""])
            else:
                w.writerow([r["task"], learner, b, 0, "", "", "", "", r["published_trpo_1m"] or ""])
    return buf.getvalue()


def walltime_markdown(trials) -> str:
    """Per finished run: steps, wall time split into env / learner (evaluation apart), and
    environment steps per second of training wall time."""
    out = [
        "| learner | task | budget | seed | steps | wall s | env s | learner s | learner/env | eval s | steps/s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    order = {t: i for i, t in enumerate(plan.TASKS)}
    for meta, _ in sorted(trials, key=lambda t: (order.get(t[0]["task"], 99), t[0]["learner"], t[0]["budget"], t[0]["seed"])):
        tt = meta["totals"]
        ratio = tt["learner_s"] / tt["env_s"] if tt["env_s"] > 0 else math.inf
        out.append(
            f"| {meta['learner']} | {meta['task']} | {_budget(meta['budget'])} | {meta['seed']} | {meta['steps']} | "
            f"{tt['wall_s']:.0f} | {tt['env_s']:.0f} | {tt['learner_s']:.0f} | {ratio:.2f} | {tt['eval_s']:.0f} | {meta['steps'] / tt['wall_s']:.0f} |"
        )
    return "\n".join(out) + "\n"


def _row_at(curve: list[dict], step: int) -> dict | None:
    return next((r for r in curve if r["step"] == step), None)


def speed_markdown(trials, step: int = 300_000) -> str:
    """Per task, at the same number of steps: the median over seeds of the training wall time
    (evaluation excluded) and of the learner's time over the environment's, for each learner,
    and this project's wall time over TRPO's (issue 22's targets: learner/env <= 0.1, wall
    ratio <= 1/3)."""
    out = [
        f"| task | TRPO wall s @ {_budget(step)} | TRPO learner/env | nac wall s @ {_budget(step)} | nac learner/env | nac wall / TRPO wall |",
        "|---|---|---|---|---|---|",
    ]
    for task in plan.TASKS:
        med = {}
        for learner in ("trpo", "nac"):
            walls, ratios = [], []
            for meta, curve in trials:
                row = _row_at(curve, step) if meta["learner"] == learner and meta["task"] == task else None
                if row is not None:
                    walls.append(row["wall_s"])
                    ratios.append(row["learner_s"] / row["env_s"] if row["env_s"] > 0 else math.inf)
            med[learner] = (float(np.median(walls)), float(np.median(ratios)), len(walls)) if walls else None
        cells = []
        for learner in ("trpo", "nac"):
            m = med[learner]
            cells += [f"{m[0]:.0f} (n={m[2]})", f"{m[1]:.2f}"] if m else ["—", "—"]
        both = med["trpo"] and med["nac"]
        cells.append(f"{med['nac'][0] / med['trpo'][0]:.2f}" if both else "—")
        out.append("| " + " | ".join([task] + cells) + " |")
    return "\n".join(out) + "\n"


def targets_markdown(rows, trials, step: int = 300_000) -> str:
    """Issue 22's targets, each stated as met, not met, or not measured yet, from the table
    and the runs (nothing here is typed by hand)."""
    out = []
    both = [r for r in rows if r[("trpo", step)]["n"] and r[("nac", step)]["n"]]
    wins = [r["task"] for r in both if r[("nac", step)]["iqm"] >= r[("trpo", step)]["iqm"]]
    losses = [r["task"] for r in both if r["task"] not in wins]
    out.append(
        f"- **Equal steps ({_budget(step)}), nac IQM ≥ TRPO IQM on at least 4 of 6 tasks:** "
        f"{len(wins)} of the {len(both)} tasks measured so far"
        + (f" (ahead or equal: {', '.join(wins)})" if wins else "")
        + (f"; behind: {', '.join(losses)}" if losses else "")
        + ("" if len(both) == 6 else f"; {6 - len(both)} task(s) not measured yet")
        + "."
    )
    for task in ("Swimmer-v5", "Hopper-v5"):
        r = next(x for x in rows if x["task"] == task)
        c = r[("nac", 1_000_000)]
        pub = r["published_trpo_1m"]
        verdict = "not measured yet" if not c["n"] else ("met" if c["iqm"] >= pub else "not met")
        shown = f" (IQM {c['iqm']:.0f}, n={c['n']})" if c["n"] else ""
        out.append(f"- **{task} at 1M ≥ published TRPO {pub}:** {verdict}{shown}.")
    ratios, walls = [], []
    commits: dict[str, set] = {}
    for task in plan.TASKS:
        lr, tw, nw = [], [], []
        for meta, curve in trials:
            row = _row_at(curve, step) if meta["task"] == task else None
            if row is None:
                continue
            commits.setdefault(meta["learner"], set()).add((meta.get("versions") or {}).get("commit", "unrecorded"))
            if meta["learner"] == "nac" and row["env_s"] > 0:
                lr.append(row["learner_s"] / row["env_s"])
                nw.append(row["wall_s"])
            elif meta["learner"] == "trpo":
                tw.append(row["wall_s"])
        if lr:
            ratios.append((task, float(np.median(lr))))
        if nw and tw:
            walls.append((task, float(np.median(nw)) / float(np.median(tw))))
    def listing(pairs, limit):
        bad = [f"{t} {v:.2f}" for t, v in pairs if v > limit]
        return f"{len(pairs) - len(bad)} of {len(pairs)} measured tasks within" + (f"; over: {', '.join(bad)}" if bad else "")
    # the timings are the trials' own, as they ran (two at a time, under the machine's load
    # then), by the builds that ran them: a later build with the same bits is timed elsewhere
    built = lambda k: ", ".join(sorted(commits.get(k, ()))) or "none"  # noqa: E731
    source = f" (the trials' own timings; nac trials run by commit {built('nac')}, TRPO's by {built('trpo')})"
    out.append(f"- **nac learner time ≤ 0.10 × env time (median over seeds, to {_budget(step)}):** " + (listing(ratios, 0.10) + source if ratios else "not measured yet") + ".")
    out.append(f"- **nac wall time ≤ ⅓ of TRPO's for the same {_budget(step)} steps:** " + (listing(walls, 1 / 3) + source if walls else "not measured yet") + ".")
    return "\n".join(out) + "\n"


def curve_series(trials, task: str, resamples: int = 1000) -> list[dict]:
    """Per (learner, budget) group: at each checkpoint, the IQM over the seeds that have it,
    with its bootstrap band."""
    groups: dict[tuple, list] = {}
    for meta, curve in trials:
        if meta["task"] == task:
            groups.setdefault((meta["learner"], meta["budget"]), []).append(curve)
    series = []
    order = {"trpo": 0, "nac": 1}
    for (learner, budget), curves in sorted(groups.items(), key=lambda g: (order.get(g[0][0], 9), g[0])):
        steps = sorted({r["step"] for c in curves for r in c})
        xs, ys, los, his = [], [], [], []
        for s in steps:
            vals = [r["eval_mean"] for c in curves for r in c if r["step"] == s]
            p, lo, hi = stats.stratified_bootstrap_ci([vals], stats.iqm, resamples=resamples)
            xs.append(s), ys.append(p), los.append(lo), his.append(hi)
        short = {"trpo": "sb3-contrib TRPO", "nac": "nac"}.get(learner, learner)
        series.append({"label": f"{short}\n{_budget(budget)} runs, {len(curves)} seed{'s' if len(curves) > 1 else ''}", "x": xs, "y": ys, "lo": los, "hi": his})
    return series


def current(trials, planned) -> tuple[list, list]:
    """(kept, stale): a finished trial is kept unless the plan has its learner under other
    keys (its hyperparameters or the protocol changed since it ran)."""
    if planned is None:
        return list(trials), []
    keys = {t.key for t in planned}
    learners = {t.learner for t in planned}
    kept = [t for t in trials if t[0]["learner"] not in learners or t[0]["key"] in keys]
    stale = [t for t in trials if t not in kept]
    return kept, stale


def write(out: pathlib.Path, resamples: int = 2000, planned=None) -> list[str]:
    """Writes table.md, table.csv, walltime.md, speed.md, targets.md and curves-<task>.svg
    into `out` from the finished trials in `out/runs` that belong to `planned` (see
    `current`); returns the files written."""
    trials, stale = current(load(out / "runs"), planned)
    for meta, _ in stale:
        print(f"not aggregated (not in the current plan): {meta['name']}")
    rows = table(trials, resamples=resamples)
    files = {
        "table.md": table_markdown(rows),
        "table.csv": table_csv(rows),
        "walltime.md": walltime_markdown(trials),
        "speed.md": speed_markdown(trials),
        "targets.md": targets_markdown(rows, trials),
    }
    for task in plan.TASKS:
        series = curve_series(trials, task)
        if series:
            pub = plan.PUBLISHED_TRPO_1M.get(task)
            refs = [(f"published sb3-contrib TRPO at 1M: {pub}", pub)] if pub is not None else []
            files[f"curves-{task}.svg"] = svg.curves(task, series, refs)
    for name, text in files.items():
        tmp = out / f".{name}.tmp"
        tmp.write_text(text)
        tmp.replace(out / name)
    return sorted(files)


def splice(doc: str, marker: str, text: str) -> str:
    """Replaces what lies between `<!-- marker:start -->` and `<!-- marker:end -->` in `doc`."""
    start, end = f"<!-- {marker}:start -->", f"<!-- {marker}:end -->"
    i, j = doc.find(start), doc.find(end)
    if i < 0 or j < i:
        raise ValueError(f"no {start} … {end} block")
    return doc[: i + len(start)] + "\n" + text + doc[j:]


def status_markdown(trials, planned) -> str:
    """Which planned trials have finished, per learner, task and budget. A trial counts only
    under its own key: a finished run of the same learner, task, budget and seed with other
    hyperparameters (older defaults) is stale, not finished."""
    done = {m["key"] for m, _ in trials}
    groups: dict[tuple, list] = {}
    for t in planned:
        groups.setdefault((t.learner, t.task, t.budget), []).append(t.key in done)
    out = ["| learner | task | budget | finished seeds |", "|---|---|---|---|"]
    for (learner, task, budget), flags in groups.items():
        out.append(f"| {learner} | {task} | {_budget(budget)} | {sum(flags)}/{len(flags)} |")
    return "\n".join(out) + "\n"


def update_doc(doc_path: pathlib.Path, out: pathlib.Path, planned=None) -> None:
    """Copies table.md, speed.md, walltime.md, the figures and the status into the marked
    blocks of docs/mujoco.md."""
    doc = doc_path.read_text()
    if planned is not None:
        doc = splice(doc, "status", status_markdown(load(out / "runs"), planned))
    doc = splice(doc, "table", (out / "table.md").read_text())
    doc = splice(doc, "walltime", (out / "walltime.md").read_text())
    doc = splice(doc, "speed", (out / "speed.md").read_text())
    doc = splice(doc, "targets", (out / "targets.md").read_text())
    figs = [f"![{t}]({out.name}/curves-{t}.svg)\n" for t in plan.TASKS if (out / f"curves-{t}.svg").exists()]
    doc = splice(doc, "figures", "\n".join(figs) if figs else "(no finished run yet)\n")
    tmp = doc_path.with_name(f".{doc_path.name}.tmp")
    tmp.write_text(doc)
    tmp.replace(doc_path)
