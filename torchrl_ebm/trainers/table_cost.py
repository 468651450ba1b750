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

- **An update step**, the trainer's own step on a synthetic batch of the task's shapes (as
  ``recipes/benchmark.py`` times it), once per stage and agent family (``point`` / ``ant``):
  per-task settings change scalars (alpha, discount, goal probabilities), never the networks.
  Every update is timed in each of several interleaved rounds, so a slow phase of a shared machine
  falls on all of them alike; the median round counts. Stage cost = ``train.steps`` x seconds per step.
- **An evaluation**, the wall time of :func:`~torchrl_ebm.evaluation.evaluate_goal_policy` with the
  stage's untrained policy (:meth:`~torchrl_ebm.agents.Agent.benchmark_policies`) at the protocol's
  batch (5 tasks x ``evaluation.episodes_per_task`` rows, in place of the stage's own
  ``eval.episodes_per_task``), for two short horizons (each horizon's fastest of a few interleaved
  rounds): their difference gives the seconds per env step (policy call and env step, per row), the
  rest is the fixed cost (env creation, resets). A full evaluation runs 5 x N x T x f env steps, T the
  stage's ``eval.max_episode_steps`` (the task's episode length by default) and f the
  fraction of them that the committed runs of this method on this task ran (episodes stop at their
  goal; ``results``), or f = 1 (every episode to its time limit: an upper bound) without one. The
  untrained policy's rows all keep running, so the per-row rate is the full batch's; as episodes
  finish, a batched policy's cost per row grows a little (smaller batches), which this ignores.
- **Dataset generation**: the task family's generator with one worker, for two small episode counts
  (their difference: seconds per transition, start-up cancelled); scaled to
  the task's transitions (train + val) over the workers ``generate_dataset`` would start
  (``min(cores, 8)`` for a full dataset), assuming collection scales linearly over workers.

Measurements are shared per :func:`measurement_family` (OGBench's point and ant mazes; other env
sources apart): an env step is taken to cost the same in every maze of a family.

Not in it: the replay buffer's sampling and goal relabelling at each training step (the timed update
reads a ready synthetic batch), the energy model's relabelling set-up and basin statistics, HILP's
representation statistics, figures, validation losses, checkpoints, the dataset's memmap cache,
compilation. The committed runs' training times (:func:`~torchrl_ebm.viz.table.costs`) include the
sampling; compare the two. The machine is the CPU only (a device override is refused).
"""
from __future__ import annotations

import json
import os
import platform
import statistics
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from glob import glob
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from torchrl_ebm.cpu import machine_info
from torchrl_ebm.agents import get_agent
from torchrl_ebm.data.generation import generate_dataset
from torchrl_ebm.data.generation.generate import default_workers
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.evaluation import evaluate_goal_policy
from torchrl_ebm.tasks import get_task
from torchrl_ebm.trainers.benchmark import matmul_peak_gflops, synthetic_batch
from torchrl_ebm.trainers.offline import update_step
from torchrl_ebm.trainers.pipeline import stage_overrides
from torchrl_ebm.trainers.runtime import autocast

__all__ = ["run_table_cost", "evaluation_fractions", "linear_fit", "measurement_family", "to_markdown"]

NUM_EVAL_TASKS = 5


def evaluation_fractions(patterns: list[str], size: str | None = None) -> dict[tuple[str, str], list[float]]:
    """``{(task, method): [f, ...]}`` from results files (``results.json`` of ``train.py`` or of a pipeline
    stage; of ``size`` only, when given): f = env steps run / (tasks x episodes per task x the episode
    length the run evaluated with), the share of the time limit its episodes used. Each file counted
    once (by its real path); files that are not results are skipped."""
    out: dict[tuple[str, str], list[float]] = defaultdict(list)
    seen = set()
    for pattern in patterns:
        for path in sorted(glob(str(pattern), recursive=True)):
            real = os.path.realpath(path)
            if real in seen:
                continue
            seen.add(real)
            try:
                res = json.loads(Path(path).read_text())
                task = get_task(res["task"])
                if "wall_seconds" in res or (size is not None and res.get("size") != size):
                    continue  # a pipeline summary repeats its stage files' evaluations
                limit_steps = int(((res.get("config") or {}).get("eval") or {}).get("max_episode_steps")
                                  or task.eval_episode_length)
                for method, ev in (res.get("final") or {}).items():
                    if not isinstance(ev, dict) or "env_steps" not in ev or not ev.get("per_task"):
                        continue
                    limit = len(ev["per_task"]) * int(ev["episodes_per_task"]) * limit_steps
                    out[(task.name, method)].append(float(ev["env_steps"]) / limit)
            except (OSError, ValueError, KeyError, TypeError, AttributeError, OGBenchInputError):
                continue
    return dict(out)


def _agent(stage_cfg: DictConfig):
    cls = get_agent(stage_cfg.agent.name, stage_cfg.agent.get("module"))
    with torch.random.fork_rng():  # the caller's random stream is left as it was
        torch.manual_seed(0)
        return cls.for_benchmark(cls.make_config(stage_cfg.agent), stage_cfg.task, stage_cfg.size)


def linear_fit(n1: float, s1: float, n2: float, s2: float) -> tuple[float, float]:
    """``(rate, fixed)`` with ``s = fixed + rate * n`` through two timings ``(n1, s1)``, ``(n2, s2)``:
    the rate from their difference, the fixed part what is left of the first (at least 0). When the
    longer run is not slower (a burst during the short one, or no more work), ``s2 / n2`` and no fixed part."""
    if n2 > n1 and s2 > s1:
        rate = (s2 - s1) / (n2 - n1)
        return rate, max(0.0, s1 - rate * n1)
    return s2 / max(n2, 1), 0.0


def _time_evaluations(policies: dict[str, tuple], episodes: int, horizons: tuple[int, int], rounds: int,
                      log) -> dict[str, dict]:
    """``{key: fixed seconds and seconds per env step}`` of batched evaluations, ``key -> (policy, task)``:
    every key at both horizons, in ``rounds`` interleaved rounds, each call's wall time (the envs'
    construction included); each horizon's fastest round (a neighbour's burst can only lengthen one),
    then :func:`linear_fit` of the two."""
    best: dict[str, list] = {k: [None, None] for k in policies}
    for r in range(int(rounds)):
        for key, (policy, task) in policies.items():
            log(f"  evaluation {key} (round {r + 1}/{rounds})")
            for i, h in enumerate(horizons):
                start = time.perf_counter()
                out = evaluate_goal_policy(policy, task, episodes_per_task=episodes, max_episode_steps=int(h),
                                           progress=False)
                seconds = time.perf_counter() - start
                if best[key][i] is None or seconds < best[key][i][0]:
                    best[key][i] = (seconds, out["env_steps"])
    res = {}
    for key, ((s1, n1), (s2, n2)) in best.items():
        rate, fixed = linear_fit(n1, s1, n2, s2)
        res[key] = {"seconds_per_env_step": rate, "fixed_seconds": fixed, "horizons": list(horizons),
                    "env_steps": [n1, n2], "seconds": [s1, s2], "measured_on": policies[key][1]}
    return res


def _time_updates(stage_cfgs: dict[str, DictConfig], warmup: int, steps: int, rounds: int, log) -> dict[str, dict]:
    """``{key: seconds per step}`` of each stage config's update (the trainer's own step on a synthetic
    batch, as ``recipes/benchmark.py`` times it): every update warmed up, then ``rounds`` interleaved
    rounds of ``steps`` steps each (a slower phase of a shared machine falls on every update alike);
    the median round."""
    fns = {}
    for key, scfg in stage_cfgs.items():
        log(f"  building and warming up the {key} update")
        agent = _agent(scfg)
        update = update_step(agent, agent.make_optimizer(), autocast(str(scfg.train.precision), torch.device("cpu"),
                                                                     warn=False))
        batch = synthetic_batch(scfg.task, int(scfg.train.batch_size))
        fns[key] = (lambda u, b: lambda: u(b.clone()))(update, batch)
        for _ in range(int(warmup)):
            fns[key]()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for r in range(int(rounds)):
        log(f"  update round {r + 1}/{rounds}")
        for key, fn in fns.items():
            start = time.perf_counter()
            for _ in range(int(steps)):
                fn()
            times[key].append((time.perf_counter() - start) / int(steps))
    return {k: {"seconds_per_step": statistics.median(v), "rounds": v} for k, v in times.items()}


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
    rate, fixed = linear_fit(n1, s1, n2, s2)
    return {"seconds_per_transition": rate, "fixed_seconds": fixed, "transitions": [n1, n2],
            "seconds": [s1, s2], "measured_on": get_task(task).name}


def _dataset_transitions(task) -> tuple[int, int]:
    """(train + val transitions of the task's OGBench dataset, collection workers generate_dataset would use)."""
    task = get_task(task)
    n_total = task.num_episodes + task.num_episodes // 10
    return n_total * task.episode_length, default_workers(n_total * (task.episode_length + 1))


def measurement_family(task) -> str:
    """The key measurements are shared under: the agent (``point`` / ``ant``) for OGBench's mazes, the
    same with the env source for others (gymnasium-robotics' point maze has 4-D observations and its own
    physics). Per-task settings change scalars, not networks; an env step's cost is taken as the same
    for every maze of a family (the simulator is the same; the maze's walls are a few more geoms)."""
    task = get_task(task)
    return task.agent if task.source == "ogbench" else f"{task.agent}-{task.source}"


def _evaluations(stage_cfg: DictConfig) -> int:
    """Evaluations a stage runs: one at the end, and one every ``eval.interval`` steps before it."""
    steps, interval = int(stage_cfg.train.steps), int(stage_cfg.eval.interval or 0)
    return 1 + (len(range(interval, steps, interval)) if interval > 0 else 0)


def _integers(cfg: DictConfig, fields: list[str]) -> dict[str, object]:
    """``{field: int or [int, ...]}`` of dotted ``fields``; an entry that is not a whole number names itself."""

    def whole(v):
        if isinstance(v, bool) or not isinstance(v, (int, float, str)) or isinstance(v, float) and not v.is_integer():
            raise ValueError(v)
        return int(v)

    out = {}
    for field in fields:
        value = OmegaConf.select(cfg, field)
        try:
            out[field] = [whole(v) for v in value] if OmegaConf.is_list(value) else whole(value)
        except (TypeError, ValueError):
            raise OGBenchInputError(f"{field} must be a whole number (or a list of them), got {value!r}") from None
    return out


def _check(cfg: DictConfig) -> None:
    if not cfg.tasks or not cfg.methods:
        raise OGBenchInputError("table_cost needs at least one task (tasks=[...]) and one method (methods=[...])")
    names = [get_task(task).name for task in cfg.tasks]  # an unknown task names itself
    for method in cfg.methods:
        get_agent(method)  # an unknown agent names the registered ones
    for what, values in (("tasks", names), ("methods", list(cfg.methods))):
        if len(set(values)) != len(values):
            raise OGBenchInputError(f"{what} lists {sorted({v for v in values if values.count(v) > 1})} more than once")
    for o in cfg.pipeline_overrides or []:
        if str(o).split("=", 1)[0].lstrip("+~") in ("task", "agent", "seed"):
            raise OGBenchInputError(f"pipeline_overrides must not set {o!r}: every cell sets its own task and agent "
                                    "(tasks=[...], methods=[...]), and the seed does not change a cell's cost")
    n = _integers(cfg, ["seeds", "timing.warmup_steps", "timing.steps_per_round", "timing.rounds",
                        "evaluation.episodes_per_task", "evaluation.horizons", "evaluation.rounds",
                        "generation.episodes"])
    if cfg.threads is not None and _integers(cfg, ["threads"])["threads"] < 1:
        raise OGBenchInputError(f"threads must be null (torch's default) or >= 1, got {cfg.threads}")
    if n["timing.warmup_steps"] < 0:
        raise OGBenchInputError(f"timing.warmup_steps must be >= 0, got {cfg.timing.warmup_steps}")
    e = list(cfg.generation.episodes)
    if len(e) != 2 or not 0 < int(e[0]) < int(e[1]):
        raise OGBenchInputError(f"generation.episodes must be two increasing positive episode counts, got {e}")
    if int(cfg.seeds) < 1 or int(cfg.evaluation.episodes_per_task) < 1:
        raise OGBenchInputError(f"seeds and evaluation.episodes_per_task must be >= 1, got {cfg.seeds} and "
                                f"{cfg.evaluation.episodes_per_task}")
    for field in ("timing.steps_per_round", "timing.rounds", "evaluation.rounds"):
        group, key = field.split(".")
        if int(cfg[group][key]) < 1:
            raise OGBenchInputError(f"{field} must be >= 1, got {cfg[group][key]}")
    h = list(cfg.evaluation.horizons)
    if len(h) != 2 or not 0 < int(h[0]) < int(h[1]):
        raise OGBenchInputError(f"evaluation.horizons must be two increasing positive step counts, got {h}")


def run_table_cost(cfg: DictConfig, compose_pipeline: Callable[[list[str]], DictConfig],
                   compose_stage: Callable[[list[str]], DictConfig], progress: bool = True) -> dict:
    """Measures and totals the table's cost (module docstring); ``compose_pipeline(overrides)`` gives the
    pipeline config (``pipeline.yaml``), ``compose_stage(overrides)`` a stage's (``train.yaml``).

    Every stage config is composed first; then the generators, the updates and the evaluations are
    timed (updates and evaluations in interleaved rounds); then every cell is priced from those
    measurements. The caller's torch thread count and random stream are left as they were."""
    _check(cfg)
    before = torch.get_num_threads()
    try:
        if cfg.threads:
            torch.set_num_threads(int(cfg.threads))
        with torch.random.fork_rng():  # the timed steps draw from torch's stream
            torch.manual_seed(0)
            return _run_table_cost(cfg, compose_pipeline, compose_stage, progress)
    finally:
        torch.set_num_threads(before)


def _run_table_cost(cfg, compose_pipeline, compose_stage, progress) -> dict:
    threads = torch.get_num_threads()
    log = print if progress else (lambda *a, **k: None)
    # 1. the cells' stages, as the pipeline composes them (a stage two methods share, once per task)
    chains, stage_cfgs = {}, {}
    for task_name in cfg.tasks:
        task = get_task(task_name)
        for method in cfg.methods:
            pipe = compose_pipeline([f"task={task.name}", f"agent={method}", *list(cfg.pipeline_overrides or [])])
            stages = stage_overrides(pipe, "/nonexistent-run", companions=False)  # each method its own cell
            chains[(task.name, method)] = list(stages)
            for stage, overrides in stages.items():
                if (task.name, stage) not in stage_cfgs:
                    stage_cfgs[(task.name, stage)] = compose_stage(overrides)
    for (task_name, stage), scfg in stage_cfgs.items():
        if str(scfg.device) != "cpu":
            raise OGBenchInputError(f"table_cost times on this machine's CPU; the {stage} stage of {task_name} has "
                                    f"device={scfg.device} (from pipeline_overrides): run it without a device override")
    size = str(next(iter(stage_cfgs.values())).size.name)
    fractions = evaluation_fractions(list(cfg.results or []), size=size)
    # 2. the measurements: per agent family (point / ant), each stage's update and each method's evaluation
    update_cfgs, eval_policies, names = {}, {}, {}
    for (task_name, stage), scfg in stage_cfgs.items():
        family = measurement_family(task_name)
        key = f"{stage}/{family}"
        if key not in update_cfgs:  # one untrained agent per stage and family gives its methods' policies
            update_cfgs[key] = scfg
            policies = dict(_agent(scfg).eval().benchmark_policies())
            names[key] = list(policies)
            for name, policy in policies.items():
                eval_policies.setdefault(f"{name}/{family}", (policy, task_name))
        names[(task_name, stage)] = names[key]
    peak = matmul_peak_gflops()
    generation = {}
    for task_name in cfg.tasks:
        family = measurement_family(task_name)
        if family not in generation:
            log(f"timing the {family} generator ({task_name})")
            generation[family] = _time_generation(task_name, cfg.generation.episodes, cfg.generation.episode_length)
    torch.set_num_threads(threads)  # (the generator keeps it; belt and braces)
    log(f"timing {len(update_cfgs)} updates")
    updates = _time_updates(update_cfgs, cfg.timing.warmup_steps, cfg.timing.steps_per_round, cfg.timing.rounds, log)
    log(f"timing {len(eval_policies)} evaluations")
    evaluations = _time_evaluations(eval_policies, int(cfg.evaluation.episodes_per_task), tuple(cfg.evaluation.horizons),
                                    int(cfg.evaluation.rounds), log)
    peak_after = matmul_peak_gflops()
    # 3. the prices
    episodes = int(cfg.evaluation.episodes_per_task)
    stage_costs, dataset_costs, cells = {}, {}, {}
    for (task_name, stage), scfg in stage_cfgs.items():
        task, family = get_task(task_name), measurement_family(task_name)
        n_evals = _evaluations(scfg)
        entry = {"steps": int(scfg.train.steps), "evaluations": n_evals, "methods": {},
                 "train_seconds": int(scfg.train.steps) * updates[f"{stage}/{family}"]["seconds_per_step"]}
        for name in names[(task_name, stage)]:
            measured = fractions.get((task.name, name))
            f = sum(measured) / len(measured) if measured else 1.0
            e = evaluations[f"{name}/{family}"]
            limit = int(scfg.eval.max_episode_steps or task.eval_episode_length)
            one = e["fixed_seconds"] + e["seconds_per_env_step"] * NUM_EVAL_TASKS * episodes * limit * f
            entry["methods"][name] = {"fraction_of_time_limit": f, "fraction_from_runs": len(measured or []),
                                      "seconds_per_evaluation": one, "seconds": n_evals * one}
        entry["eval_seconds"] = sum(m["seconds"] for m in entry["methods"].values())
        entry["seconds"] = entry["train_seconds"] + entry["eval_seconds"]
        stage_costs[(task_name, stage)] = entry
    for task_name in cfg.tasks:
        task = get_task(task_name)
        transitions, workers = _dataset_transitions(task)
        dataset_costs[task.name] = {"transitions": transitions, "workers": workers,
                                    "seconds": generation[measurement_family(task)]["seconds_per_transition"]
                                    * transitions / workers}
    for (task_name, method), chain in chains.items():
        stages = {stage: stage_costs[(task_name, stage)]["seconds"] for stage in chain}
        cells[f"{task_name}/{method}"] = {"stages": stages, "seconds": sum(stages.values())}
    seeds = int(cfg.seeds)
    parts: dict[str, float] = defaultdict(float)
    for (task_name, stage), e in stage_costs.items():
        parts[f"{stage} training"] += seeds * e["train_seconds"]
        for name, m in e["methods"].items():
            parts[f"{name} evaluation"] += seeds * m["seconds"]
    parts["dataset generation"] = sum(d["seconds"] for d in dataset_costs.values())
    total = sum(parts.values())
    return {
        "machine": {**machine_info(), "platform": platform.platform(), "processor": platform.processor(),
                    "torch_threads": threads},
        "matmul_peak_gflops": peak, "matmul_peak_gflops_after": peak_after,
        "size": size,
        "seeds": seeds, "episodes_per_task": episodes, "tasks": [get_task(t).name for t in cfg.tasks],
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
            if not x["fraction_from_runs"] and name not in upper[key.split("/")[0]]:
                upper[key.split("/")[0]].append(name)
    if upper:
        lines += ["", "Evaluations priced at the time limit (no committed run of the method on the task: an upper "
                  "bound): " + "; ".join(f"{t}: {', '.join(v)}" for t, v in upper.items()) + "."]
    return "\n".join(lines)
