"""The results table across runs: tasks x methods, mean ± std over seeds, with its two figures."""
from __future__ import annotations

import csv
import glob
import json
import shutil
from collections import defaultdict
from pathlib import Path

import numpy as np
from matplotlib.patches import Patch

from torchrl_ebm.checkpoint import atomic_write_text
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.tasks import get_task
from torchrl_ebm.viz.figures import plt, save_figure

__all__ = ["build_table", "collect", "summarise", "representation", "shortcuts", "validation_lines", "pipeline_runs"]


def _runs(paths: list[str], size: str | None = None):
    """``(path, results)`` of each results.json in ``paths``, those of ``size`` only when it is given."""
    for path in paths:
        res = json.loads(Path(path).read_text())
        if size is None or res.get("size") == size:
            yield path, res


def collect(paths: list[str], size: str | None = None, *, names: dict[str, str]) -> dict:
    """``{(task, method): {seed: overall success}}`` from results.json files (last file wins per key),
    for the methods in ``names``.

    Runs of one budget only: ``size`` keeps those of that size; without it, files of several sizes
    are refused (their seeds would be mixed in one cell).
    """
    table = defaultdict(dict)
    sizes = {}
    for path, res in _runs(paths, size):
        sizes.setdefault(res.get("size"), path)
        evaluation = res.get("evaluation") or res.get("final") or {}
        for method, ev in evaluation.items():
            if method in names and isinstance(ev, dict) and "overall" in ev:
                table[(get_task(res["task"]).name, method)][int(res["seed"])] = 100.0 * ev["overall"]
    if len(sizes) > 1:
        raise OGBenchInputError(f"results of several sizes {sorted(map(str, sizes))} (e.g. {list(sizes.values())[:2]}); "
                                f"pass only_size=<one of them>")
    return table


def representation(paths: list[str], size: str | None = None) -> dict[str, dict[int, float]]:
    """``{task: {seed: Spearman}}``: the rank correlation between each HILP encoder's latent distances
    and the maze's shortest-path distances (``latent_maze_correlation``, measured on dataset states at
    the end of HILP's training), from HILP runs' results.json and pipeline summaries
    (``latent_maze_spearman``); last file wins per task and seed, as in :func:`collect`. Whether the
    encoder's geometry collapses on stitch datasets and giant mazes is read from it."""
    out: dict[str, dict[int, float]] = defaultdict(dict)
    for path, res in _runs(paths, size):
        rho = res.get("latent_maze_spearman")
        if rho is None and res.get("agent") == "hilp":
            rho = ((res.get("final") or {}).get("latent_maze_correlation") or {}).get("spearman")
        if rho is not None and "seed" in res:
            out[get_task(res["task"]).name][int(res["seed"])] = float(rho)
    return dict(out)


def shortcuts(paths: list[str], size: str | None = None) -> dict[str, dict[int, float]]:
    """``{task: {seed: relative}}``: each HILP encoder's most wall-crossing cell pair, as
    :func:`~torchrl_ebm.evaluation.latent_shortcuts` measured it at the end of HILP's training (the pair's latent
    distance over the median of the pairs at its maze distance: 1 where the geometry is even, near 0 where the
    latent space cuts through a wall), from HILP runs' results.json and pipeline summaries; runs older than that
    measurement (or measured per hop over all pairs, before 2026-12-22's second session) have none. Last file wins per task and seed, as in :func:`representation`."""
    out: dict[str, dict[int, float]] = defaultdict(dict)
    for path, res in _runs(paths, size):
        found = res.get("latent_shortcuts")
        if found is None and res.get("agent") == "hilp":
            found = (res.get("final") or {}).get("latent_shortcuts")
        # only the measurement against pairs at the same maze distance (the first, per hop over all pairs, let
        # the discount's saturation put far pairs first on large mazes)
        if found and found.get("pairs") and found.get("reference") == "same_maze_distance" and "seed" in res:
            out[get_task(res["task"]).name][int(res["seed"])] = float(found["pairs"][0]["relative"])
    return dict(out)


def descents(paths: list[str], size: str | None = None) -> dict[str, dict[int, float]]:
    """``{task: {seed: reach}}``: the fraction of cell pairs from which greedy descent of each HILP encoder's
    latent distance reaches the goal (:func:`~torchrl_ebm.evaluation.latent_descent`, measured at the end of
    HILP's training), from HILP runs' results.json and pipeline summaries; runs older than that measurement have
    none. Last file wins per task and seed, as in :func:`representation`."""
    out: dict[str, dict[int, float]] = defaultdict(dict)
    for path, res in _runs(paths, size):
        found = res.get("latent_descent")
        if found is None and res.get("agent") == "hilp":
            found = (res.get("final") or {}).get("latent_descent")
        if found and "reach" in found and "seed" in res:
            out[get_task(res["task"]).name][int(res["seed"])] = float(found["reach"])
    return dict(out)


def profiles(paths: list[str], size: str | None = None) -> dict[str, dict[int, dict]]:
    """``{task: {seed: profile}}``: each HILP encoder's latent distance by maze distance
    (:func:`~torchrl_ebm.evaluation.latent_profile`, measured at the end of HILP's training), from HILP runs'
    results.json and pipeline summaries; runs older than that measurement have none. Last file wins per task and
    seed, as in :func:`representation`."""
    out: dict[str, dict[int, dict]] = defaultdict(dict)
    for path, res in _runs(paths, size):
        prof = res.get("latent_profile")
        if prof is None and res.get("agent") == "hilp":
            prof = (res.get("final") or {}).get("latent_profile")
        if prof and prof.get("maze_distance") and "seed" in res:
            out[get_task(res["task"]).name][int(res["seed"])] = prof
    return dict(out)


def plot_profiles(prof: dict[str, dict[int, dict]]):
    """The median latent distance against the maze distance per OGBench task (the mean of its seeds' medians at
    each distance every seed has), navigate solid, stitch dashed, explore dotted; one colour per maze and agent
    (pointmaze dots, antmaze squares). Where a line goes flat, that task's encoders no longer order cells that far
    apart. A task whose seeds share no distance is left out."""
    fig, ax = plt.subplots(figsize=(8, 4.8), layout="constrained")
    styles = {"navigate": "-", "stitch": "--", "explore": ":"}
    colours = {}
    for t in sorted(prof, key=_task_order):
        task = get_task(t)
        runs = list(prof[t].values())
        common = sorted(set.intersection(*(set(r["maze_distance"]) for r in runs)))
        if not common:
            continue
        medians = np.array([[r["median"][r["maze_distance"].index(d)] for d in common] for r in runs])
        colour = colours.setdefault((task.agent, task.maze), f"C{len(colours) % 10}")
        ax.plot(common, medians.mean(0), ls=styles.get(task.dataset_type, "-."), color=colour,
                marker="s" if task.agent == "ant" else "o", ms=2.5, lw=1.3,
                label=f"{t} ({len(runs)} seed{'s' if len(runs) > 1 else ''})")
    ax.set_xlabel("BFS maze distance between cell centres (cells)")
    ax.set_ylabel("median latent distance")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("HILP encoders: latent distance by maze distance")
    return fig


def representation_lines(rho: dict[str, dict[int, float]], cells: dict, names: dict[str, str],
                         shortcut: dict[str, dict[int, float]] | None = None,
                         descent: dict[str, dict[int, float]] | None = None) -> list[str]:
    """The markdown table of :func:`representation` beside HILP's and the energy planner's success, then
    :func:`shortcuts`'s most wall-crossing pair and :func:`descents`'s greedy-descent reach."""
    if not rho:
        return []
    shortcut, descent = shortcut or {}, descent or {}
    shown = [m for m in ("hilp", "hilp_plan", "ebm") if m in names]

    def fmt(c):
        return f"{c[0]:.1f} ± {c[1]:.1f} ({c[2]})" if c else "–"

    lines = ["## Latent geometry: HILP's latent distances against maze distances", "",
             "| dataset | Spearman (latent vs shortest-path distance) | " +
             " | ".join(f"{names[m]} success" for m in shown) + " | most wall-crossing pair (x median) | "
             "greedy latent descent reaches (% of cell pairs) |",
             "|---" * (4 + len(shown)) + "|"]
    ogbench = sorted((t for t in rho if get_task(t).source == "ogbench"), key=_task_order)
    for t in ogbench + sorted((t for t in rho if t not in ogbench), key=_task_order):  # others below, marked
        v = np.array(list(rho[t].values()))
        label = t if t in ogbench else f"{t} ({get_task(t).source}, not OGBench)"
        w = np.array(list(shortcut.get(t, {}).values()))
        worst = f"{w.mean():.2f} ± {w.std():.2f} ({len(w)})" if len(w) else "–"
        r = 100 * np.array(list(descent.get(t, {}).values()))
        reach = f"{r.mean():.1f} ± {r.std():.1f} ({len(r)})" if len(r) else "–"
        lines.append(f"| {label} | {v.mean():.3f} ± {v.std():.3f} ({len(v)}) | " +
                     " | ".join(fmt(cells.get((t, m))) for m in shown) + f" | {worst} | {reach} |")
    lines += ["", "Spearman rank correlation between the latent distance of the HILP encoder and the BFS "
              "distance in the maze between dataset states (1: the latent space orders state pairs exactly as "
              "the maze does), mean ± std over the encoders' seeds (number of seeds). The last column: the cell "
              "pair with the shortest latent distance for its maze distance, over the median of the pairs as far apart "
              "in the maze (`latent_shortcuts`; 1: no pair is closer in latent space than its maze distance says, "
              "near 0: the latent space cuts through a wall there; '–' for runs before that measurement). Greedy latent "
              "descent: from each free cell, step to the neighbouring cell closest to the goal in latent space while "
              "that gets closer; the share of (start, goal) cell pairs where that arrives (`latent_descent`; 100: no "
              "dead end a local latent planner can stall in; '–' for runs before that measurement)."]
    return lines


def plot_representation(rho: dict[str, dict[int, float]]):
    """The latent/maze Spearman per OGBench task (mean over seeds, each seed a dot), coloured by dataset type."""
    tasks = sorted(rho, key=_task_order)
    fig, ax = plt.subplots(figsize=(max(4.0, 0.9 * len(tasks) + 1.5), 4))
    colours = {"navigate": "C0", "stitch": "C1", "explore": "C2"}
    for i, t in enumerate(tasks):
        v = np.array(list(rho[t].values()))
        kind = get_task(t).dataset_type
        ax.bar(i, v.mean(), 0.7, color=colours.get(kind, "C7"), alpha=0.8)
        ax.scatter(np.full(len(v), i), v, color="k", s=10, zorder=3)
    handles = [Patch(color=colour, alpha=0.8, label=kind) for kind, colour in colours.items()
               if any(get_task(t).dataset_type == kind for t in tasks)]
    ax.set_xticks(np.arange(len(tasks)), [t.replace("-", "\n", 1) for t in tasks], fontsize=7)
    ax.set_ylabel("Spearman (latent vs maze distance)")
    ax.set_ylim(min(0.0, min(min(v.values()) for v in rho.values()) - 0.05), 1.0)
    ax.set_title("HILP encoder geometry per task (dots: seeds)")
    ax.legend(handles=handles, fontsize=7, loc="lower left")
    return fig


def budgets(paths: list[str], size: str | None = None, *, names: dict[str, str]) -> dict[str, list[str]]:
    """``{method: ["steps x batch, N episodes/task (size)", ...]}``: the distinct budgets behind each
    measured method (a pipeline file's methods take their stage's budget)."""
    out: dict[str, set] = defaultdict(set)
    for path, res in _runs(paths, size):
        if "final" not in res or "steps" not in res:  # a pipeline summary: its stage files carry the budgets
            continue
        for method, ev in res["final"].items():
            # a method's budget is that of the run whose agent owns it (hilp, hilp_plan: the HILP run, not
            # the energy model's run that re-evaluates HILP on its episodes)
            own = method == res.get("agent") or method.startswith(f"{res.get('agent')}_")
            if method in names and own and isinstance(ev, dict) and "overall" in ev:
                out[method].add(f"{res['steps']} steps x batch {res.get('batch_size')}, "
                                f"{ev.get('episodes_per_task')} episodes/task ({res.get('size')})")
    return {m: sorted(v) for m, v in out.items()}


def pipeline_runs(paths: list[str], size: str | None = None) -> list[dict]:
    """One entry per pipeline summary among ``paths`` (the runs behind the table's cells, in task and seed
    order): its task, seed, each stage's steps x batch (``config.<stage>.train``), the evaluations' episodes
    per task, each stage's training seconds (as the stage's results.json recorded it), the wall time of the
    invocation that wrote the summary, the stages it did not train itself (reused, or merged from an earlier
    published run: that wall time leaves them out), the machine and the commit."""
    rows = []
    for path, res in _runs(paths, size):
        if "wall_seconds" not in res or "stages" not in res:  # train.py runs and stage files
            continue
        stages = [*res["stages"], *(res.get("other_stages") or {})]
        config, train = res.get("config") or {}, dict(res.get("train_seconds") or {})
        budget = {}
        for s in stages:
            stage_file = Path(path).parent / s / "results.json"  # the stage's own record, beside the summary
            own = json.loads(stage_file.read_text()) if stage_file.is_file() else {}
            if train.get(s) is None:  # summaries older than their train_seconds field
                train[s] = own.get("train_seconds_this_run")
            cfg = (config.get(s) or {}).get("train") or {}
            budget[s] = (cfg.get("steps", own.get("steps")), cfg.get("batch_size", own.get("batch_size")))
        episodes = sorted({ev.get("episodes_per_task") for ev in (res.get("evaluation") or {}).values()
                           if isinstance(ev, dict) and ev.get("episodes_per_task") is not None})
        reused = res.get("reused_stages")
        if reused is None:  # older summaries: a reused stage's wall time is only its check (well under a second)
            reused = [s for s in res["stages"] if res["wall_seconds"].get(s, 0.0) < 1.0]
        earlier = [*reused, *(res.get("other_stages") or {})]
        rows.append({"task": get_task(res["task"]).name, "seed": int(res["seed"]), "budget": budget,
                     "episodes_per_task": episodes, "train_seconds": {s: train.get(s) for s in stages},
                     "wall_minutes": sum(res["wall_seconds"].values()) / 60, "earlier_stages": earlier,
                     "machine": res.get("machine"), "commit": res.get("code")})
    return sorted(rows, key=lambda r: (_task_order(r["task"]), r["seed"]))


def pipeline_run_lines(rows: list[dict]) -> list[str]:
    """:func:`pipeline_runs` as a markdown table (empty without pipeline runs)."""
    if not rows:
        return []

    def k(n):
        return "?" if n is None else (f"{n // 1000}k" if n % 1000 == 0 else str(n))

    lines = ["Pipeline runs behind the cells (each stage's steps x batch and training seconds as its results.json "
             "recorded them; wall time: the invocation that wrote the summary, without the stages it did not train "
             "itself):", "",
             "| task | seed | steps x batch | episodes/task | training s | wall (min) | stages not trained here "
             "| machine | commit |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        budget = ", ".join(f"{s} {k(n)} x {b or '?'}" for s, (n, b) in r["budget"].items())
        train = " / ".join(f"{s} {v:.0f}" for s, v in r["train_seconds"].items() if v is not None) or "–"
        m = r["machine"]
        machine = f"{m.get('cpu')}, {m.get('cores')} cores, {m.get('isa')}" if m else "–"
        c = r["commit"]
        commit = f"{c['commit'][:7]}{' (dirty)' if c.get('dirty') else ''}" if c and c.get("commit") else "–"
        lines.append(f"| {r['task']} | {r['seed']} | {budget} | {', '.join(map(str, r['episodes_per_task'])) or '–'} "
                     f"| {train} | {r['wall_minutes']:.0f} | {', '.join(r['earlier_stages']) or '–'} | {machine} "
                     f"| {commit} |")
    return lines


def costs(paths: list[str], size: str | None = None) -> dict[tuple[str, str], list[float]]:
    """``{(task, stage): [seconds per seed, ...]}``: the measured training time of every run (a seed
    stack's time split evenly over its seeds; a pipeline's dataset generation and figures as stages of
    their own), the cost of each table cell on the machine the runs ran on."""
    out: dict[tuple[str, str], list[float]] = defaultdict(list)
    stacks_seen = set()
    for path, res in _runs(paths, size):
        task = get_task(res["task"]).name
        if "wall_seconds" in res:  # a pipeline summary: dataset and figures (its stages have their own files)
            for stage in ("dataset", "figures"):
                # a run that found the dataset on disk did not generate it (older files: no flag, ~0 s)
                found = res.get("dataset_generated") is False or (
                    "dataset_generated" not in res and res["wall_seconds"].get("dataset", 0.0) < 1.0)
                if stage in res["wall_seconds"] and not (stage == "dataset" and found):
                    out[(task, f"pipeline {stage}")].append(float(res["wall_seconds"][stage]))
            continue
        stack = (res.get("trained_with") or {}).get("seed_stack")
        if stack:
            key = (task, res.get("agent"), tuple(stack), res["trained_with"]["train_seconds_all_seeds"])
            if key in stacks_seen:
                continue
            stacks_seen.add(key)
            out[(task, res.get("agent"))] += [float(key[3]) / len(stack)] * len(stack)
        elif "train_seconds_this_run" in res:
            out[(task, res.get("agent"))].append(float(res["train_seconds_this_run"]))
    return dict(out)


def write_costs(out: Path, cost: dict) -> None:
    """``cost.md``: seconds per seed of each stage per task, and each stage's share of the total."""
    total = sum(sum(v) for v in cost.values())
    lines = ["| task | stage | runs | mean seconds per seed | total seconds | share of all |", "|---|---|---|---|---|---|"]
    for (task, stage), v in sorted(cost.items()):
        lines.append(f"| {task} | {stage} | {len(v)} | {np.mean(v):.0f} | {sum(v):.0f} | {100 * sum(v) / max(total, 1e-9):.0f}% |")
    lines += ["", f"All runs: {total:.0f} s ({total / 3600:.2f} h): each run's training time (evaluation "
              "excluded), as measured on the machine it ran on; a seed stack's time is split over its seeds."]
    lines += ["", *full_table_cost_lines(cost)]
    atomic_write_text(out / "cost.md", "\n".join(lines))


# The results table's OGBench navigation tasks per maze family (medium/large/giant x navigate/stitch,
# plus antmaze's medium/large explore).
TABLE_TASKS_PER_FAMILY = {"pointmaze": 6, "antmaze": 8}


def table_family(task: str) -> str | None:
    """The results table's family of ``task`` (``"pointmaze"`` / ``"antmaze"``), ``None`` outside OGBench."""
    t = get_task(task)
    return f"{t.agent}maze" if t.source == "ogbench" else None


def full_table_cost(cost: dict, seeds: int = 3) -> dict[str, dict]:
    """The cost of the whole table from the measured one: per stage, the mean seconds per seed of
    each maze family's measured runs (a family with none measured borrows the other's, and says so)
    times the family's table tasks and ``seeds`` (dataset generation once per task, not per seed).

    Returns ``{stage: {"seconds": total, "basis": {family: (mean, n_runs, measured_on)}}}``; an
    estimate: evaluation time is not in it and maze size is assumed not to change training time.
    """
    per: dict[tuple[str, str], list[float]] = defaultdict(list)
    for (task, stage), v in cost.items():
        family = table_family(task)
        if family in TABLE_TASKS_PER_FAMILY:
            per[(family, stage)] += v
    out = {}
    for stage in sorted({s for _, s in per}):
        total, basis = 0.0, {}
        for family, n_tasks in TABLE_TASKS_PER_FAMILY.items():
            source = family if per.get((family, stage)) else next(f for f in TABLE_TASKS_PER_FAMILY if per.get((f, stage)))
            v = per[(source, stage)]
            total += float(np.mean(v)) * n_tasks * (1 if stage == "pipeline dataset" else seeds)
            basis[family] = (float(np.mean(v)), len(v), source)
        out[stage] = {"seconds": total, "basis": basis}
    return out


def full_table_cost_lines(cost: dict, seeds: int = 3) -> list[str]:
    est = full_table_cost(cost, seeds)
    if not est:
        return []
    families = list(TABLE_TASKS_PER_FAMILY)
    lines = [f"## The full table at these costs ({' + '.join(f'{n} {f}' for f, n in TABLE_TASKS_PER_FAMILY.items())} "
             f"tasks x {seeds} seeds)", "",
             "| stage | " + " | ".join(f"{f}: s per seed (runs)" for f in families) + " | table total (h) | share |",
             "|---" * (len(families) + 3) + "|"]
    grand = sum(e["seconds"] for e in est.values())
    for stage, e in est.items():
        cells = [f"{m:.0f} ({n})" + ("" if src == f else f" from {src}") for f, (m, n, src) in e["basis"].items()]
        lines.append(f"| {stage} | " + " | ".join(cells) + f" | {e['seconds'] / 3600:.1f} | "
                     f"{100 * e['seconds'] / max(grand, 1e-9):.0f}% |")
    lines += ["", f"Estimated total: {grand / 3600:.1f} h of training on the machines these runs ran on (dataset "
              "generation once per task; evaluation excluded; a family with no run of a stage borrows the other's "
              "mean, as marked; maze size assumed not to change training time). A lower bound where a family "
              "borrows: antmaze's datasets (the ant expert; explore's 5M transitions) and its 50k-step HILP cost "
              "more than pointmaze's."]
    return lines


def _task_order(name: str) -> tuple:
    t = get_task(name)
    return t.agent, t.dataset_type, ("medium", "large", "giant").index(t.maze)


def summarise(table: dict, names: dict[str, str]) -> tuple[list[str], list[str], dict]:
    tasks = sorted({t for t, _ in table}, key=_task_order)
    methods = [m for m in names if any(mm == m for _, mm in table)]
    cells = {}
    for key, seeds in table.items():
        v = np.array(list(seeds.values()))
        cells[key] = (v.mean(), v.std(), len(v))
    return tasks, methods, cells


def write_table(out: Path, tasks, methods, cells, published: dict, names: dict[str, str],
                budget: dict[str, list[str]] | None = None, rho: dict | None = None,
                shortcut: dict | None = None, descent: dict | None = None, runs: list[dict] | None = None) -> None:
    pub_methods = sorted({m for t in tasks for m in published.get(t, {})})
    header = ["dataset"] + [f"{names[m]} (ours)" for m in methods] + [f"{m} (published)" for m in pub_methods]
    # tasks outside OGBench (gymnasium-robotics mazes) get rows below the average, which is OGBench's alone
    others = [t for t in tasks if get_task(t).source != "ogbench"]
    tasks = [t for t in tasks if t not in others]
    rows = []
    for t in tasks:
        row = [t]
        for m in methods:
            c = cells.get((t, m))
            row.append(f"{c[0]:.1f} ± {c[1]:.1f} ({c[2]})" if c else "–")
        for m in pub_methods:
            p = published.get(t, {}).get(m)
            row.append(f"{p[0]} ± {p[1]}" if p else "–")
        rows.append(row)
    avg = ["average"] + [
        f"{np.mean([cells[(t, m)][0] for t in tasks if (t, m) in cells]):.1f}"
        if any((t, m) in cells for t in tasks) else "–" for m in methods
    ] + [f"{np.mean([published[t][m][0] for t in tasks if m in published.get(t, {})]):.1f}" for m in pub_methods]
    rows.append(avg)
    for t in others:
        rows.append([f"{t} ({get_task(t).source}, not OGBench)"] + [
            f"{cells[(t, m)][0]:.1f} ± {cells[(t, m)][1]:.1f} ({cells[(t, m)][2]})" if (t, m) in cells else "–"
            for m in methods] + ["–"] * len(pub_methods))
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + ["| " + " | ".join(r) + " |" for r in rows]
    md += ["", "Success rate (%), mean ± std over seeds (number of seeds), measured with this project's code; "
           "published columns: OGBench paper, 8 seeds, 1M steps x batch 1024."]
    if budget:
        md += ["", "Budgets of the measured columns:", ""]
        md += [f"- {names[m]}: " + "; ".join(budget[m]) for m in methods if m in budget]
    if rho:
        md += ["", *representation_lines(rho, cells, names, shortcut, descent)]
    if runs:
        md += ["", *pipeline_run_lines(runs)]
    atomic_write_text(out / "table.md", "\n".join(md))
    with open(out / "table.csv", "w", newline="") as f:
        csv.writer(f).writerows([header] + rows)


def plot_maze_size(tasks, methods, cells, names, published: dict | None = None):
    """Success vs maze size (paper Fig. 3): one panel per family and dataset type (pointmaze navigate,
    pointmaze stitch, ...; the families are never averaged together), one line per measured method
    (mean over seeds, the seeds' std as error bars) and, dashed with open markers, each published method
    of ``published`` (``{task: {label: [mean, std]}}``) in the colour of the measured method of the same
    label (GCBC beside our GCBC), so a column of ours can be read against the paper's at each size."""
    mazes = ["medium", "large", "giant"]
    present = {(table_family(t), get_task(t).dataset_type) for t in tasks}
    families = sorted({f for f, _ in present}, key=lambda f: (f != "pointmaze", f))  # rows: pointmaze first
    dtypes = [d for d in ("navigate", "stitch", "explore") if any(d == dt for _, dt in present)]  # columns
    published = published or {}
    pub_labels = sorted({m for t in published for m in published[t]})
    colour = {m: f"C{i % 10}" for i, m in enumerate(methods)}
    by_label = {names[m]: colour[m] for m in methods}
    extra = iter(f"C{i % 10}" for i in range(len(methods), len(methods) + len(pub_labels)))
    pub_colour = {lab: by_label.get(lab) or next(extra) for lab in pub_labels}
    rows, cols = max(1, len(families)), max(1, len(dtypes))
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols + 2.6, 3.2 * rows + 0.4), sharey=True, squeeze=False)
    handles = {}
    for (r, family), (c, dtype) in ((rf, cd) for rf in enumerate(families) for cd in enumerate(dtypes)):
        ax = axes[r][c]
        if (family, dtype) not in present:
            ax.set_axis_off()
            continue
        in_group = {maze: [t for t in tasks if get_task(t).maze == maze and get_task(t).dataset_type == dtype
                           and table_family(t) == family] for maze in mazes}
        x = np.arange(len(mazes))
        for m in methods:
            ys = np.array([np.mean([cells[(t, m)][0] for t in in_group[z] if (t, m) in cells] or [np.nan])
                           for z in mazes])
            es = np.array([np.mean([cells[(t, m)][1] for t in in_group[z] if (t, m) in cells] or [np.nan])
                           for z in mazes])
            if not np.isnan(ys).all():
                h = ax.errorbar(x, ys, yerr=es, marker="o", color=colour[m], capsize=3, label=f"{names[m]} (ours)")
                handles.setdefault(f"{names[m]} (ours)", h)
        # the published values of the same family and dataset type (every maze size OGBench reports)
        pub_group = {maze: [t for t in published if t in _ogbench_names() and get_task(t).maze == maze
                            and get_task(t).dataset_type == dtype and table_family(t) == family] for maze in mazes}
        for lab in pub_labels:
            ys = np.array([np.mean([published[t][lab][0] for t in pub_group[z] if lab in published[t]] or [np.nan])
                           for z in mazes], dtype=float)
            if not np.isnan(ys).all():
                (h,) = ax.plot(x, ys, marker="o", markerfacecolor="none", linestyle="--", color=pub_colour[lab],
                               alpha=0.8, label=f"{lab} (published)")
                handles.setdefault(f"{lab} (published)", h)
        ax.set_xticks(x, mazes)
        ax.set_xlabel("maze size")
        ax.set_title(f"{family} {dtype}")
        ax.set_ylim(0, 100)
    for row in axes:
        row[0].set_ylabel("success rate (%)")
    order = [k for k in handles if k.endswith("(ours)")] + [k for k in handles if k.endswith("(published)")]
    fig.legend([handles[k] for k in order], order, fontsize=7, loc="upper left", bbox_to_anchor=(0.995, 0.95))
    fig.suptitle("success vs maze size (solid: measured here; dashed: OGBench paper, 1M steps x 1024)", fontsize=9)
    fig.tight_layout()
    return fig


def _ogbench_names() -> set[str]:
    from torchrl_ebm.tasks import list_tasks

    return {t for t in list_tasks() if get_task(t).source == "ogbench"}


def plot_categories(tasks, methods, cells, names, published: dict | None = None):
    """Mean success per dataset category (navigate / stitch / explore), per method (paper Fig. 4), every
    method of a category over the same tasks (those all of them were run on; the label gives their count
    when it is not every task of the category). A black tick on a bar: the published mean of the method
    of the same label (``published``: ``{task: {label: [mean, std]}}``) over the same tasks as the bar."""
    published = published or {}
    # one group per (point / ant, category): the two families are never averaged together
    cats = [(a, c) for a in ("point", "ant") for c in ("navigate", "stitch", "explore")
            if any(get_task(t).agent == a and get_task(t).dataset_type == c for t in tasks)]
    # within a category every method is averaged over the same tasks: those that every method with a value
    # in the category has (a method run on more mazes would otherwise be averaged over other tasks); when
    # they share none, each over its own, and the label says so
    groups, labels = [], []
    for a, c in cats:
        in_cat = [t for t in tasks if get_task(t).agent == a and get_task(t).dataset_type == c]
        have = [m for m in methods if any((t, m) in cells for t in in_cat)]
        common = [t for t in in_cat if all((t, m) in cells for m in have)]
        groups.append(common or None)
        note = "" if len(common) == len(in_cat) else (
            f"\n({len(common)} of {len(in_cat)} tasks)" if common else "\n(tasks differ)")
        labels.append(f"{a}maze\n{c}{note}")
    fig, ax = plt.subplots(figsize=(6, 4))
    width = 0.8 / max(1, len(methods))
    ticked = False
    for i, m in enumerate(methods):
        ys = []
        for (a, c), common in zip(cats, groups):
            pool = common if common is not None else [t for t in tasks if get_task(t).agent == a
                                                      and get_task(t).dataset_type == c]
            ys.append(np.mean([cells[(t, m)][0] for t in pool if (t, m) in cells] or [np.nan]))
            mine = [t for t in pool if (t, m) in cells]
            if mine and all(names[m] in published.get(t, {}) for t in mine):  # the paper's, over the same tasks
                ref = np.mean([published[t][names[m]][0] for t in mine])
                x = len(ys) - 1 + i * width
                ax.plot([x - width / 2, x + width / 2], [ref, ref], color="black", linewidth=1.5,
                        label="published (OGBench), same tasks" if not ticked else None)
                ticked = True
        ax.bar(np.arange(len(cats)) + i * width, ys, width, label=names[m])
    ax.set_xticks(np.arange(len(cats)) + width * (len(methods) - 1) / 2, labels)
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 100)
    ax.set_title("success per dataset category")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the axes: never over a bar
    return fig


def build_table(run_globs: list[str], out: str | Path, size: str | None = None, *, names: dict[str, str],
                published: dict | None = None) -> dict:
    """Collects the results.json files matching ``run_globs`` into ``out``: ``table.md``, ``table.csv``,
    the success-vs-maze-size and per-category plots, and (when the runs hold HILP encoders) their
    latent/maze Spearman per task (a table in ``table.md`` and ``latent_spearman.png``) and, where measured, their
    latent distance by maze distance (``latent_profiles.png``). ``names``: ``{method: label}`` of the measured
    methods (the agent registry's :func:`~torchrl_ebm.agents.method_names`); ``published``:
    ``{task: {method: [mean, std]}}`` reference columns."""
    paths = sorted({p for g in run_globs for p in glob.glob(g, recursive=True)})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tasks, methods, cells = summarise(collect(paths, size, names=names), names)
    rho = representation(paths, size)
    ogbench_rho = {t: v for t, v in rho.items() if get_task(t).source == "ogbench"}
    write_table(out, tasks, methods, cells, published or {}, names, budgets(paths, size, names=names), rho,
                shortcuts(paths, size), descents(paths, size), pipeline_runs(paths, size))
    write_costs(out, costs(paths, size))
    ogbench_tasks = [t for t in tasks if get_task(t).source == "ogbench"]  # the plots are OGBench's figures
    plotted = [m for m in methods if any((t, m) in cells for t in ogbench_tasks)]
    save_figure(plot_maze_size(ogbench_tasks, plotted, cells, names, published), out / "success_vs_maze_size.png")
    save_figure(plot_categories(ogbench_tasks, plotted, cells, names, published), out / "success_per_category.png")
    if ogbench_rho:  # the plot is OGBench's tasks' (the table lists the others too, marked)
        save_figure(plot_representation(ogbench_rho), out / "latent_spearman.png")
    else:  # none among these runs: no figure left from an earlier build of this folder
        (out / "latent_spearman.png").unlink(missing_ok=True)
    prof = {t: v for t, v in profiles(paths, size).items() if get_task(t).source == "ogbench"}
    if prof:
        save_figure(plot_profiles(prof), out / "latent_profiles.png")
    else:
        (out / "latent_profiles.png").unlink(missing_ok=True)
    return {"files": paths, "tasks": tasks, "methods": methods,
            "cells": {f"{t}/{m}": c for (t, m), c in cells.items()}, "spearman": rho}


def validation_lines(paths: list[str]) -> list[str]:
    """The settings compared on the validation pairs: one row per ``recipes/evaluate.py pairs=validation``
    file (``eval_<policy>_validation*.json``), grouped by task, model, policy and episodes, the best of each
    group in bold.
    Settings are chosen here, never on the five evaluation tasks the results table reports."""
    rows = []
    for path in sorted(paths):
        res = json.loads(Path(path).read_text())
        pairs = res.get("pairs")
        if not pairs or "per_task" not in res:
            raise OGBenchInputError(f"{path} is not a validation-pairs evaluation (no 'pairs'): "
                                    "evaluate.py pairs=validation writes them")
        config = res.get("config") or {}
        overrides = list(config.get("agent_overrides") or [])
        if config.get("goal_pose") not in (None, "env"):  # an evaluation-time setting outside the agent's config
            overrides.append(f"goal_pose={config['goal_pose']}")
        rows.append({"task": get_task(res["task"]).name, "model": str(res.get("checkpoint")),
                     "policy": res.get("policy"), "settings": ", ".join(overrides) or "defaults",
                     "rate": 100.0 * res["overall"], "episodes": res.get("episodes_per_task"), "pairs": len(pairs),
                     "file": Path(path).name})
    if not rows:
        return []
    def group(r):  # settings compete only on the same model, policy and episodes
        return r["task"], r["model"], r["policy"], r["episodes"], r["pairs"]

    best = {}
    for r in rows:
        best[group(r)] = max(best.get(group(r), -1.0), r["rate"])
    lines = ["| task | model | policy | evaluation-time settings | success on the validation pairs (%) | episodes |",
             "|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (_task_order(r["task"]), r["model"], str(r["policy"]), -r["rate"])):
        rate = f"{r['rate']:.1f}"
        if r["rate"] == best[group(r)]:
            rate = f"**{rate}**"
        lines.append(f"| {r['task']} | `{r['model']}` | {r['policy']} | {r['settings']} | {rate} | "
                     f"{r['pairs']} pairs x {r['episodes']} |")
    return lines


DOCS_BEGIN, DOCS_END = "<!-- results-table:begin -->", "<!-- results-table:end -->"


def write_docs_section(doc: str | Path, out: str | Path, runs: list[str]) -> Path:
    """Replace the text between ``<!-- results-table:begin -->`` and ``<!-- results-table:end -->``
    in the markdown file ``doc`` by ``out``'s ``table.md`` and its plots (and the latent-geometry one when
    the runs have HILP encoders), copied to
    ``<doc folder>/figures/`` (so the docs site shows them), with the command that regenerates it.
    The file must already hold both markers, in that order (nothing else is touched)."""
    doc, out = Path(doc), Path(out)
    text = doc.read_text()
    begin, end = text.find(DOCS_BEGIN), text.find(DOCS_END)
    if begin < 0 or end < begin:
        raise OGBenchInputError(f"{doc} has no '{DOCS_BEGIN}' ... '{DOCS_END}' section to write the table into")
    figures = doc.parent / "figures"
    figures.mkdir(exist_ok=True)
    links = []
    for name in ("success_vs_maze_size.png", "success_per_category.png", "latent_spearman.png", "latent_profiles.png"):
        if name.startswith("latent_") and not (out / name).exists():  # no HILP encoder (or profile) among the runs
            continue
        target = figures / f"results_{name}"
        shutil.copyfile(out / name, target)
        links.append(f"![{name[:-4].replace('_', ' ')}]({target.relative_to(doc.parent).as_posix()})")
    quoted = ",".join(runs)
    body = [DOCS_BEGIN, "",
            f"Generated by `python recipes/table.py 'runs=[{quoted}]' docs={doc.as_posix()}` from the committed "
            "`results.json` files; do not edit by hand.", "", (out / "table.md").read_text().strip(), "",
            *links, "", DOCS_END]
    atomic_write_text(doc, text[:begin] + "\n".join(body) + text[end + len(DOCS_END):])
    return doc
