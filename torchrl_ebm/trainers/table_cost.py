"""What the results table costs on this machine, measured here and now (``recipes/table_cost.py``).

For each task of the table and each method (``pipeline.py agent=<method>``: the same stage configs,
so the same steps and networks), the cost of one cell (one task x one seed): the dataset's
generation (once per task, shared by every seed and method), each training stage of the method's
:func:`~torchrl_ebm.trainers.pipeline.agent_chain` and each evaluation a stage runs; then the
table's total over tasks x seeds x methods (a stage two methods share, HILP under ``ebm`` and
``ebm_paper``, counted once) and each part's share.

:func:`~torchrl_ebm.viz.table.costs` reads the same figures from committed runs instead: the
training time each run took on the machine it ran on, beside whatever else ran there. This module
measures one machine in one sitting, so a user can price the table before running it.

What is measured, and what is modelled from it:

- **An update step**, timed as ``recipes/benchmark.py`` times it (the trainer's own step on a
  synthetic batch of the task's shapes), once per stage and agent family (``point`` / ``ant``):
  per-task settings change scalars (alpha, discount, goal probabilities), never the networks.
  Stage cost = ``train.steps`` x seconds per step.
- **An evaluation**, timed with :func:`~torchrl_ebm.evaluation.evaluate_goal_policy` and the stage's
  untrained policy (:meth:`~torchrl_ebm.agents.Agent.benchmark_policies`) at the protocol's batch
  (5 tasks x ``episodes_per_task`` rows), for two short horizons: their difference gives the seconds
  per env step (policy call and env step, per row), the rest is the fixed cost (env creation,
  resets). A full evaluation runs 5 x N x T x f env steps, T the task's episode length and f the
  fraction of them that the committed runs of this method on this task ran (episodes stop at their
  goal; ``results``), or f = 1 (every episode to its time limit: an upper bound) without one. The
  untrained policy's rows all keep running, so the per-row rate is the full batch's; as episodes
  finish, a batched policy's cost per row grows a little (smaller batches), which this ignores.
- **Dataset generation**: the task family's generator with one worker, for two small episode counts
  (their difference: seconds per transition, start-up cancelled); scaled to
  the task's transitions (train + val) over the workers ``generate_dataset`` would start
  (``min(cores, 8)`` for a full dataset), assuming collection scales linearly over workers.

Not in it: the energy model's relabelling set-up and basin statistics, HILP's representation
statistics, figures, validation losses, checkpoints, the dataset's memmap cache, compilation (each
seconds in the committed runs, against hundreds to thousands for training).
"""
from __future__ import annotations

import json
import os
import platform
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from glob import glob
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from torchrl_ebm.agents import get_agent
from torchrl_ebm.data.generation import generate_dataset
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.evaluation import evaluate_goal_policy
from torchrl_ebm.tasks import get_task
from torchrl_ebm.trainers.benchmark import bench_update, matmul_peak_gflops
from torchrl_ebm.trainers.pipeline import agent_chain, stage_overrides

__all__ = ["run_table_cost", "evaluation_fractions", "to_markdown"]

NUM_EVAL_TASKS = 5


def evaluation_fractions(patterns: list[str]) -> dict[tuple[str, str], list[float]]:
    """``{(task, method): [f, ...]}`` from results files (``results.json`` of ``train.py`` or the
    pipeline): f = env steps run / (tasks x episodes per task x the task's episode length), the share
    of the time limit the evaluation's episodes used. Each file counted once."""
    out: dict[tuple[str, str], list[float]] = defaultdict(list)
    seen = set()
    for pattern in patterns:
        for path in sorted(glob(str(pattern), recursive=True)):
            if path in seen:
                continue
            seen.add(path)
            try:
                res = json.loads(Path(path).read_text())
                task = get_task(res["task"])
            except (OSError, ValueError, KeyError, OGBenchInputError):
                continue
            if "wall_seconds" in res:  # a pipeline summary repeats its stage files' evaluations
                continue
            for method, ev in (res.get("final") or {}).items():
                if not isinstance(ev, dict) or "env_steps" not in ev or "per_task" not in ev:
                    continue
                limit = len(ev["per_task"]) * int(ev["episodes_per_task"]) * task.eval_episode_length
                out[(task.name, method)].append(float(ev["env_steps"]) / limit)
    return dict(out)


def _agent(stage_cfg: DictConfig):
    torch.manual_seed(0)
    cls = get_agent(stage_cfg.agent.name, stage_cfg.agent.get("module"))
    return cls.for_benchmark(cls.make_config(stage_cfg.agent), stage_cfg.task, stage_cfg.size)


def _time_evaluation(policy, task: str, episodes: int, horizons: tuple[int, int]) -> dict:
    """Fixed seconds and seconds per env step of a batched evaluation (two horizons' difference)."""
    runs = [evaluate_goal_policy(policy, task, episodes_per_task=episodes, max_episode_steps=int(h), progress=False)
            for h in horizons]
    (s1, n1), (s2, n2) = [(r["seconds"], r["env_steps"]) for r in runs]
    if n2 > n1 and s2 > s1:
        rate = (s2 - s1) / (n2 - n1)
        fixed = max(0.0, s1 - rate * n1)
    else:  # a burst or episodes ending at once: no fixed part
        rate, fixed = s2 / max(n2, 1), 0.0
    return {"seconds_per_env_step": rate, "fixed_seconds": fixed, "horizons": list(horizons),
            "env_steps": [n1, n2], "seconds": [s1, s2]}


def _time_generation(task, episodes: tuple[int, int], episode_length: int | None) -> dict:
    """Seconds per transition of the task's generator with one worker: two small datasets (``episodes``
    episodes each, plus their tenth for validation) in a temporary folder, their difference (start-up
    and env creation cancel)."""
    runs = []
    for n in episodes:
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            train_path, _ = generate_dataset(task, tmp, seed=0, num_episodes=int(n), episode_length=episode_length,
                                             workers=1, progress=False)
            seconds = time.perf_counter() - start
            meta = json.loads(train_path.with_suffix(".json").read_text())
        runs.append(((int(meta["num_episodes"]) + int(meta["val_episodes"])) * int(meta["episode_length"]), seconds))
    (n1, s1), (n2, s2) = runs
    rate = (s2 - s1) / (n2 - n1) if s2 > s1 else s2 / n2  # a burst in the first run: no fixed part
    return {"seconds_per_transition": rate, "fixed_seconds": max(0.0, s1 - rate * n1), "transitions": [n1, n2],
            "seconds": [s1, s2], "measured_on": get_task(task).name}


def _dataset_transitions(task) -> tuple[int, int]:
    """(train + val transitions of the task's OGBench dataset, collection workers generate_dataset would use)."""
    task = get_task(task)
    n_total = task.num_episodes + task.num_episodes // 10
    workers = 1 if n_total * (task.episode_length + 1) < 200_000 else min(os.cpu_count() or 1, 8)
    return n_total * task.episode_length, workers


def _evaluations(stage_cfg: DictConfig) -> int:
    """Evaluations a stage runs: one at the end, and one every ``eval.interval`` steps before it."""
    steps, interval = int(stage_cfg.train.steps), int(stage_cfg.eval.interval or 0)
    return 1 + (len(range(interval, steps, interval)) if interval > 0 else 0)


def _check(cfg: DictConfig) -> None:
    if not cfg.tasks or not cfg.methods:
        raise OGBenchInputError("table_cost needs at least one task (tasks=[...]) and one method (methods=[...])")
    for task in cfg.tasks:
        get_task(task)  # an unknown task names itself
    for method in cfg.methods:
        get_agent(method)  # an unknown agent names the registered ones
    e = list(cfg.generation.episodes)
    if len(e) != 2 or not 0 < int(e[0]) < int(e[1]):
        raise OGBenchInputError(f"generation.episodes must be two increasing positive episode counts, got {e}")
    if int(cfg.seeds) < 1 or int(cfg.evaluation.episodes_per_task) < 1:
        raise OGBenchInputError(f"seeds and evaluation.episodes_per_task must be >= 1, got {cfg.seeds} and "
                                f"{cfg.evaluation.episodes_per_task}")
    h = list(cfg.evaluation.horizons)
    if len(h) != 2 or not 0 < int(h[0]) < int(h[1]):
        raise OGBenchInputError(f"evaluation.horizons must be two increasing positive step counts, got {h}")


def run_table_cost(cfg: DictConfig, compose_pipeline: Callable[[list[str]], DictConfig],
                   compose_stage: Callable[[list[str]], DictConfig], progress: bool = True) -> dict:
    """Measures and totals the table's cost (module docstring); ``compose_pipeline(overrides)`` gives the
    pipeline config (``pipeline.yaml``), ``compose_stage(overrides)`` a stage's (``train.yaml``)."""
    _check(cfg)
    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    timing = OmegaConf.create({"warmup_steps": int(cfg.timing.warmup_steps), "timed_steps": int(cfg.timing.timed_steps),
                               "timed_rounds": int(cfg.timing.timed_rounds)})
    fractions = evaluation_fractions(list(cfg.results or []))
    peak = matmul_peak_gflops()
    updates, evaluations, generation = {}, {}, {}
    cells, stage_costs, dataset_costs = {}, {}, {}
    log = print if progress else (lambda *a, **k: None)
    for task_name in cfg.tasks:
        task = get_task(task_name)
        family = task.agent
        if family not in generation:
            log(f"timing the {family} generator ({task.name}) ...")
            generation[family] = _time_generation(task, cfg.generation.episodes, cfg.generation.episode_length)
        transitions, workers = _dataset_transitions(task)
        dataset_costs[task.name] = {"transitions": transitions, "workers": workers,
                                    "seconds": generation[family]["seconds_per_transition"] * transitions / workers}
        for method in cfg.methods:
            pipe = compose_pipeline([f"task={task.name}", f"agent={method}", *list(cfg.pipeline_overrides or [])])
            cell = {"stages": {}, "seconds": 0.0}
            for stage, overrides in stage_overrides(pipe, "/nonexistent-run").items():
                if (task.name, stage) not in stage_costs:
                    scfg = compose_stage(overrides)
                    key = f"{stage}/{family}"
                    if key not in updates:
                        log(f"timing the {stage} update ({family}) ...")
                        updates[key] = {"seconds_per_step": 1.0 / bench_update(scfg, timing, str(scfg.train.precision))[
                            "steps_per_second"]}
                    n_evals = _evaluations(scfg)
                    entry = {"steps": int(scfg.train.steps), "train_seconds": int(scfg.train.steps)
                             * updates[key]["seconds_per_step"], "evaluations": n_evals, "methods": {}}
                    agent = _agent(scfg).eval()
                    for name, policy in agent.benchmark_policies():
                        ekey = f"{name}/{family}"
                        if ekey not in evaluations:
                            log(f"timing the {name} evaluation ({family}) ...")
                            evaluations[ekey] = _time_evaluation(policy, task.name,
                                                                 int(cfg.evaluation.episodes_per_task),
                                                                 tuple(cfg.evaluation.horizons))
                        measured = fractions.get((task.name, name))
                        f = sum(measured) / len(measured) if measured else 1.0
                        e = evaluations[ekey]
                        steps = NUM_EVAL_TASKS * int(cfg.evaluation.episodes_per_task) * task.eval_episode_length * f
                        one = e["fixed_seconds"] + e["seconds_per_env_step"] * steps
                        entry["methods"][name] = {"fraction_of_time_limit": f, "fraction_from_runs": len(measured or []),
                                                  "seconds_per_evaluation": one, "seconds": n_evals * one}
                    entry["eval_seconds"] = sum(m["seconds"] for m in entry["methods"].values())
                    entry["seconds"] = entry["train_seconds"] + entry["eval_seconds"]
                    stage_costs[(task.name, stage)] = entry
                cell["stages"][stage] = stage_costs[(task.name, stage)]["seconds"]
                cell["seconds"] += cell["stages"][stage]
            cells[f"{task.name}/{method}"] = cell
    seeds = int(cfg.seeds)
    parts: dict[str, float] = defaultdict(float)
    for (task_name, stage), e in stage_costs.items():
        parts[f"{stage} training"] += seeds * e["train_seconds"]
        for name, m in e["methods"].items():
            parts[f"{name} evaluation"] += seeds * m["seconds"]
    parts["dataset generation"] = sum(d["seconds"] for d in dataset_costs.values())
    total = sum(parts.values())
    return {
        "machine": {"platform": platform.platform(), "processor": platform.processor(), "cores": os.cpu_count(),
                    "torch_threads": torch.get_num_threads(), "torch": torch.__version__},
        "matmul_peak_gflops": peak, "matmul_peak_gflops_after": matmul_peak_gflops(),
        "size": str(compose_pipeline([f"task={cfg.tasks[0]}", *list(cfg.pipeline_overrides or [])]).size.name),
        "seeds": seeds, "episodes_per_task": int(cfg.evaluation.episodes_per_task), "tasks": list(cfg.tasks),
        "methods": list(cfg.methods),
        "measured": {"updates": updates, "evaluations": evaluations, "generation": generation},
        "datasets": dataset_costs,
        "stages": {f"{t}/{s}": e for (t, s), e in stage_costs.items()},
        "cells": cells,
        "parts": {k: {"seconds": v, "share": v / total if total else 0.0}
                  for k, v in sorted(parts.items(), key=lambda kv: -kv[1])},
        "total_seconds": total,
    }


def to_markdown(res: dict) -> str:
    m = res["machine"]
    lines = [f"# The results table's cost on {m['processor'] or m['platform']} ({m['cores']} cores, "
             f"{m['torch_threads']} torch threads; matmul peak {res['matmul_peak_gflops']:.0f} GFLOP/s before, "
             f"{res['matmul_peak_gflops_after']:.0f} after)", "",
             f"{len(res['tasks'])} tasks x {res['seeds']} seeds x {len(res['methods'])} methods, size "
             f"`{res['size']}`, 5 tasks x {res['episodes_per_task']} evaluation episodes; one job at a time.", "",
             "## One cell (one task, one seed): hours", "",
             "| task | dataset (once per task) | " + " | ".join(res["methods"]) + " |",
             "|---" * (len(res["methods"]) + 2) + "|"]
    for task in res["tasks"]:
        name = get_task(task).name
        row = [name, f"{res['datasets'][name]['seconds'] / 3600:.2f}"]
        row += [f"{res['cells'][f'{name}/{meth}']['seconds'] / 3600:.2f}" for meth in res["methods"]]
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "A method's cell is every stage of its chain (ebm: HILP, then the energy model; each stage's "
              "training and evaluations).", "", "## The whole table", "", "| part | hours | share |", "|---|---|---|"]
    for part, v in res["parts"].items():
        lines.append(f"| {part} | {v['seconds'] / 3600:.1f} | {100 * v['share']:.0f}% |")
    lines += ["", f"Total: **{res['total_seconds'] / 3600:.1f} h** of one job at a time on this machine.", "",
              "## Measured", "", "| update | ms per step |", "|---|---|"]
    lines += [f"| {k} | {1000 * v['seconds_per_step']:.1f} |" for k, v in res["measured"]["updates"].items()]
    lines += ["", "| evaluation (5 x N rows) | ms per env step (per row) | fixed s |", "|---|---|---|"]
    lines += [f"| {k} | {1000 * v['seconds_per_env_step']:.3f} | {v['fixed_seconds']:.1f} |"
              for k, v in res["measured"]["evaluations"].items()]
    lines += ["", "| generator (1 worker) | us per transition | measured on |", "|---|---|---|"]
    lines += [f"| {k} | {1e6 * v['seconds_per_transition']:.1f} | {v['measured_on']} "
              f"({' and '.join(map(str, v['transitions']))} transitions) |" for k, v in res["measured"]["generation"].items()]
    upper = defaultdict(list)
    for key, e in res["stages"].items():
        for name, x in e["methods"].items():
            if not x["fraction_from_runs"]:
                upper[key.split("/")[0]].append(name)
    if upper:
        lines += ["", "Evaluations priced at the time limit (no committed run of the method on the task: an upper "
                  "bound): " + "; ".join(f"{t}: {', '.join(v)}" for t, v in upper.items()) + "."]
    return "\n".join(lines)
