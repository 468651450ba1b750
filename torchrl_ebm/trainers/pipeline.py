"""The main job: from a task name to a run folder with every stage's agent, results.json, report.md and figures."""
from __future__ import annotations

import fnmatch
import json
import time
from collections.abc import Callable
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from torchrl_ebm.agents import file_digest, get_agent, load_agent, method_names
from torchrl_ebm.checkpoint import atomic_copy, atomic_write_text
from torchrl_ebm.cpu import machine_info
from torchrl_ebm.data import OGBenchExperienceReplay
from torchrl_ebm.data.generation import dataset_paths, generate_dataset
from torchrl_ebm.envs import make_ogbench_env
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.tasks import get_task
from torchrl_ebm.trainers.offline import model_file, train
from torchrl_ebm.trainers.publish import (check_published, code_version, config_differences, copy_published,
                                         fill_added_fields, read_json, shown_differences)

__all__ = ["run_pipeline", "agent_chain", "pipeline_chain", "write_report", "task_stage_defaults", "stage_overrides"]


def agent_chain(name: str) -> list[str]:
    """``name`` preceded by every agent it builds on (``requires``), in training order: ``ebm`` -> ``[hilp, ebm]``."""
    chain: list[str] = []

    def visit(agent: str, seen: tuple[str, ...]) -> None:
        if agent in seen:
            raise OGBenchInputError(f"agents require each other in a cycle: {' -> '.join(seen + (agent,))}")
        for needed in get_agent(agent).requires.values():
            visit(needed, seen + (agent,))
        if agent not in chain:
            chain.append(agent)

    visit(name, ())
    return chain


def _final_agent(cfg: DictConfig) -> str:
    return cfg.agent.name if OmegaConf.is_config(cfg.agent) else str(cfg.agent)  # a config group, or a name


def pipeline_chain(cfg: DictConfig, *, companions: bool = True) -> list[str]:
    """Every stage the run trains, in training order: the final agent's :func:`agent_chain`, then (with
    ``companions``) the chains of the agents ``cfg.with_agents[<final agent>]`` names, each stage once
    (``agent=ebm`` with ``with_agents: {ebm: [ebm_paper]}``: ``[hilp, ebm, ebm_paper]``: the paper's
    energy model trained on the same HILP model, evaluated on the same episodes)."""
    final = _final_agent(cfg)
    chain = agent_chain(final)
    beside = (cfg.get("with_agents") or {}).get(final) if companions else None
    if beside is not None and (isinstance(beside, str) or not (OmegaConf.is_list(beside) or isinstance(beside, list))):
        raise OGBenchInputError(f"with_agents.{final} must be a list of agent names, got {beside!r}")
    for other in beside or []:
        chain += [stage for stage in agent_chain(str(other)) if stage not in chain]
    return chain


def _top_level_extras(stage_extras: dict[str, dict], chain: list[str], final: str) -> dict:
    """The summary's top-level extras (HILP's Spearman, an energy model's planner and basin, ...): every
    stage's, the companions' first, so the final agent's own chain has the last word (its planner and basin
    are the top-level ones when two energy models share the folder)."""
    own = agent_chain(final)
    extras = {}
    for stage in [s for s in chain if s not in own] + [s for s in own if s in chain]:
        extras.update(stage_extras.get(stage, {}))
    return extras


def _common(cfg: DictConfig) -> list[str]:
    """The run's task, seed, size (every size field as set here), device, data folders and (when set)
    episodes per evaluation task, for each stage."""
    out = [f"task={cfg.task}", f"seed={cfg.seed}", f"size={cfg.size.name}", f"device={cfg.device}"]
    episodes = cfg.get("episodes_per_task")
    if episodes is not None:
        if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
            raise OGBenchInputError(f"episodes_per_task must be a positive integer or null, got {episodes!r}")
        out.append(f"eval.episodes_per_task={episodes}")
    out += [f"size.{k}={OmegaConf.to_container(v) if OmegaConf.is_config(v) else v}".replace(" ", "")
            for k, v in cfg.size.items() if k != "name"]
    if cfg.data_dir:
        out.append(f"data.data_dir={cfg.data_dir}")
    if cfg.cache_dir:
        out.append(f"data.cache_dir={cfg.cache_dir}")
    return out


def task_stage_defaults(cfg: DictConfig, stage: str) -> list[str]:
    """The ``train.yaml`` overrides of ``cfg.task_defaults`` for ``stage`` on this run's task and size.

    ``task_defaults`` is a list of ``{tasks: [fnmatch patterns of task names], sizes: [size names]
    (optional: all), stages: {<stage>: [overrides]}}`` entries (``recipes/config/pipeline.yaml``: the CPU budget per
    maze family); every matching entry applies, in order, so a later entry wins.
    """
    out, task = [], get_task(cfg.task).name
    for i, entry in enumerate(cfg.get("task_defaults") or []):
        unknown = set(entry) - {"tasks", "sizes", "stages"}
        if unknown or "tasks" not in entry:
            raise OGBenchInputError(f"task_defaults[{i}] must have 'tasks' (and optionally 'sizes', 'stages'), "
                                    f"got keys {sorted(entry)}")
        lists = {"tasks": entry.tasks, "sizes": entry.get("sizes", []) or [],
                 **{f"stages.{k}": v for k, v in (entry.get("stages") or {}).items()}}
        for field, value in lists.items():
            if isinstance(value, str) or not OmegaConf.is_list(value) and not isinstance(value, (list, tuple)):
                raise OGBenchInputError(f"task_defaults[{i}].{field} must be a list, got {value!r}")
        if not any(fnmatch.fnmatchcase(task, pattern) for pattern in entry.tasks):
            continue
        if entry.get("sizes") is not None and cfg.size.name not in entry.sizes:
            continue
        out += [str(o) for o in (entry.get("stages") or {}).get(stage, [])]
    return out


def stage_overrides(cfg: DictConfig, run_dir: str | Path, *, companions: bool = True) -> dict[str, list[str]]:
    """``{stage: train.yaml overrides}`` of every stage of the run's :func:`pipeline_chain` (``companions=False``:
    the final agent's :func:`agent_chain` alone), in training
    order: the run's task, seed, size, device and folders, ``agent=<stage>``, the models of the earlier
    stages it requires (their files in ``run_dir``), ``cfg.stage_defaults[<stage>]``, the task's
    :func:`task_stage_defaults`, then ``cfg.overrides[<stage>]``."""
    run_dir = Path(run_dir)
    out = {}
    for stage in pipeline_chain(cfg, companions=companions):  # the models a stage requires: the earlier stages' files
        requires = [f"agent.{field}={model_file(run_dir / needed, needed)}"
                    for field, needed in get_agent(stage).requires.items()]
        out[stage] = (_common(cfg) + [f"agent={stage}", "eval.interval=0"] + requires
                      + list((cfg.get("stage_defaults") or {}).get(stage, []))
                      + task_stage_defaults(cfg, stage) + list((cfg.overrides or {}).get(stage, [])))
    return out


def _check_finished_stage(stage_dir: Path, stage_cfg: DictConfig) -> None:
    """A finished stage is reused only if it was run with the config composed now, on the same inputs."""
    saved = stage_dir / "config.yaml"
    if saved.exists() and saved.read_text() != OmegaConf.to_yaml(stage_cfg, resolve=True):
        now = OmegaConf.to_container(stage_cfg, resolve=True)
        then = fill_added_fields(OmegaConf.to_container(OmegaConf.load(saved), resolve=True), now)
        diff = config_differences(then, now)
        if diff:
            raise OGBenchInputError(
                f"{stage_dir} holds a finished stage trained with a different config than this run's (saved != "
                f"now: {shown_differences(diff)}); use another run folder "
                f"(hydra.run.dir=...) or delete {stage_dir}")
    for field, req in json.loads((stage_dir / "results.json").read_text()).get("requires", {}).items():
        if not Path(req["path"]).is_file() or file_digest(req["path"]) != req["sha256"]:
            raise OGBenchInputError(f"{stage_dir} was trained on another {req['agent']} model than the one now at "
                                    f"{req['path']}; delete {stage_dir} too, or use another run folder")


def _figures(cfg: DictConfig, run_dir: Path, stages: dict[str, Path]) -> dict[str, str]:
    from torchrl_ebm.viz import plot_learning_curves, save_figure

    task = get_task(cfg.task)
    layout = task.layout()
    ds = OGBenchExperienceReplay(task.name, data_dir=cfg.data_dir, root=cfg.cache_dir)
    gen = torch.Generator().manual_seed(cfg.seed)
    obs = ds[torch.randperm(len(ds), generator=gen)[: int(cfg.figures.states)]]["observation"]
    env = make_ogbench_env(task, task_id=int(cfg.figures.task_id), seed=cfg.seed)
    td = env.reset()
    env.close()
    figs = {}
    for stage, stage_dir in stages.items():
        figs.update(load_agent(model_file(stage_dir, stage)).figures(obs, td["observation"], td["goal"], layout,
                                                                     cfg.figures))
    for stage, stage_dir in stages.items():
        cls = get_agent(stage)
        figs[f"{stage}_curves"] = plot_learning_curves(stage_dir / "logs" / "scalars", list(cls.curve_metrics),
                                                       title=f"{cls.method_names.get(stage, stage)} training")
    out = {name: str(save_figure(fig, run_dir / "figures" / f"{name}.png").relative_to(run_dir))
           for name, fig in figs.items()}
    for stage, stage_dir in stages.items():  # each stage's rollout figures (its final evaluation drew them)
        for src in sorted((stage_dir / "figures").glob("rollouts_*.png")):
            if src.stem not in out:  # a method evaluated by two stages (the same episodes): the first stage's
                dst = run_dir / "figures" / src.name
                dst.parent.mkdir(parents=True, exist_ok=True)
                atomic_copy(src, dst)
                out[src.stem] = str(dst.relative_to(run_dir))
    return out


def write_report(run_dir: Path, results: dict) -> None:
    """``report.md``: the success table of every evaluated method, timings, figures and the config."""
    ev, names = results["evaluation"], method_names()
    methods = list(ev)
    tasks = list(ev[methods[0]]["per_task"])
    lines = [f"# {results['task']} (seed {results['seed']}, size {results['size']})", "",
             "Success rate (OGBench protocol: 5 tasks, deterministic actions, success at the final step).", ""]
    task = get_task(results["task"])
    if task.source != "ogbench":
        lines += [f"**Not OGBench numbers**: {task.name} is a {task.source} maze (its physics, success radius "
                  f"{task.goal_tolerance} and time limit {task.eval_episode_length}) with OGBench's five evaluation "
                  f"tasks of the {task.maze} maze and a dataset our generator collected with OGBench's "
                  f"{task.dataset_type} procedure.", ""]
    lines += ["| method | " + " | ".join(tasks) + " | overall |", "|---" * (len(tasks) + 2) + "|"]
    for m in methods:
        row = [f"{100 * ev[m]['per_task'][t]:.0f}" for t in tasks]
        lines.append(f"| {names.get(m, m)} | " + " | ".join(row) + f" | **{100 * ev[m]['overall']:.1f}** |")
    lines += ["", f"Episodes per task: {ev[methods[0]]['episodes_per_task']}."]
    if results.get("latent_maze_spearman") is not None:
        lines[-1] += f" Latent/maze-distance Spearman: {results['latent_maze_spearman']:.3f}."
    shortcut = (results.get("latent_shortcuts") or {}).get("pairs")
    if shortcut:  # where the encoder cuts through a wall (a latent planner follows it there)
        p, same_distance = shortcut[0], results["latent_shortcuts"].get("reference") == "same_maze_distance"
        lines[-1] += (f" The encoder's shortest pair for its maze distance: cells {tuple(p['cells'][0])} and "
                      f"{tuple(p['cells'][1])}, {p['maze_distance']} cells apart, at {p['relative']:.2f} of the median "
                      + ("latent distance of the pairs as far apart in the maze" if same_distance else
                         f"latent distance per cell ({results['latent_shortcuts']['median_latent_per_cell']:.1f})")
                      + ".")
    profile = results.get("latent_profile")
    if profile and profile.get("maze_distance"):  # where the latent distance stops growing with the maze distance
        hops = profile["maze_distance"]
        shown = sorted({h for h in hops if h in (1, 2) or h % 5 == 0} | {hops[-1]})
        lines[-1] += (" Median latent distance between cells d apart in the maze (d: distance; measured on the "
                      "evaluation's dataset states, `figures/latent_profile.png` draws it on the figures' own): "
                      + ", ".join(f"{h}: {profile['median'][hops.index(h)]:.3g}" for h in shown) + ".")
    descent = results.get("latent_descent")
    if descent and descent.get("tasks") is not None:  # where a local latent planner stalls
        stalls = [f"task {t['task']} at {tuple(t['stops_at'])}, {t['stops_hops_from_goal']} cells from its goal"
                  for t in descent["tasks"] if t and not t["reached"]]
        lines[-1] += (f" Greedy latent descent from cell to neighbouring cell reaches the goal from "
                      f"{100 * descent['reach']:.1f}% of the cell pairs ({descent['dead_ends_per_goal']:.1f} dead-end "
                      f"cells per goal); on the evaluation tasks it "
                      + (f"stalls on {'; '.join(stalls)}." if stalls else "reaches every goal."))
    turned = [m for m in methods if "turned_over" in ev[m]]
    if turned:  # the ant: how many episodes ended with it on its back (it cannot right itself)
        lines += ["", "Episodes in which the ant turned over (%):", "",
                  "| method | " + " | ".join(tasks) + " | overall |", "|---" * (len(tasks) + 2) + "|"]
        for m in turned:
            row = [100 * ev[m]["turned_over"][t] for t in tasks]
            lines.append(f"| {names.get(m, m)} | " + " | ".join(f"{v:.0f}" for v in row) + f" | {sum(row) / len(row):.1f} |")
    trained, reused = results.get("train_seconds") or {}, set(results.get("reused_stages") or ())
    lines += ["", "| stage | wall seconds (this run) | training seconds (when trained) |", "|---|---|---|"]
    for k, v in results["wall_seconds"].items():
        t = trained.get(k)
        lines.append(f"| {k} | {v:.0f}{' (reused)' if k in reused else ''} | {'' if t is None else f'{t:.0f}'} |")
    lines += ["", "## Figures", ""]
    lines += [f"![{name}]({path})" for name, path in results["figures"].items()] or [
        "In the run folder (`figures/`); not published with the results."]
    lines += ["", "## Config", "", "```yaml", OmegaConf.to_yaml(OmegaConf.create(results["config"])), "```"]
    atomic_write_text(run_dir / "report.md", "\n".join(lines))


def run_pipeline(cfg: DictConfig, run_dir: str | Path, *, compose_stage: Callable[[list[str]], DictConfig],
                 progress: bool = True) -> dict:
    """Dataset (generated if missing) -> each agent of :func:`pipeline_chain` (``cfg.agent.name``, or
    ``cfg.agent`` as a name, after the agents it builds on; then the agents ``cfg.with_agents`` trains
    beside it) in its own stage folder ``<run>/<agent>`` -> figures -> ``results.json`` + ``report.md``. The summary also
    holds the methods of other agents' finished stages in the same folder (``pipeline.py agent=<other>``
    on the same task and seed), so a multirun over agents fills one folder per task and seed.

    A stage whose model and results exist is reused (only if its config is the one composed now and
    the models it was trained on are unchanged), so a re-run continues after a crash. Each stage's
    config is ``compose_stage(overrides)`` of the training config (``recipes/config/train.yaml``):
    the run's task, seed, size, device and folders, ``agent=<stage>``, the models of the earlier
    stages it requires, ``cfg.stage_defaults[<stage>]``, the task's :func:`task_stage_defaults`, then
    ``cfg.overrides[<stage>]``.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    task = get_task(cfg.task)
    final = _final_agent(cfg)
    chain = pipeline_chain(cfg)
    walls = {}

    stage_cfgs = {stage: compose_stage(o) for stage, o in stage_overrides(cfg, run_dir).items()}
    publish = Path(cfg.publish_dir) / task.name / cfg.size.name / f"seed{cfg.seed}" if cfg.get("publish_dir") else None
    if publish is not None:
        done = _published_summary(publish, chain, stage_cfgs, cfg)
        if done is not None:
            return done

    start = time.perf_counter()
    generated = not all(p.exists() for p in dataset_paths(task, cfg.data_dir))
    if generated:
        gen = cfg.get("generate") or {}
        generate_dataset(task, cfg.data_dir, seed=cfg.data_seed, num_episodes=gen.get("num_episodes"),
                         episode_length=gen.get("episode_length"), expert=gen.get("expert"), progress=progress,
                         resume=bool(gen.get("resume", True)))
    walls["dataset"] = time.perf_counter() - start

    stages, stage_results, reused = {}, {}, []
    for i, stage in enumerate(chain):
        stage_dir, start, stage_cfg = run_dir / stage, time.perf_counter(), stage_cfgs[stage]
        if not model_file(stage_dir, stage).exists() or not (stage_dir / "results.json").exists():
            for later in chain[i + 1:]:  # a finished stage built on this one would be left on an older model
                if stage in agent_chain(later)[:-1] and (run_dir / later / "results.json").exists():
                    raise OGBenchInputError(
                        f"{run_dir / later} holds a {later} model trained on a previous {stage} model, which is "
                        f"missing or unfinished in {stage_dir}; delete {run_dir / later} too, or use another run folder")
            train(stage_cfg, stage_dir, progress=progress)
        else:
            _check_finished_stage(stage_dir, stage_cfg)
            reused.append(stage)
        stages[stage] = stage_dir
        stage_results[stage] = json.loads((stage_dir / "results.json").read_text())
        walls[stage] = time.perf_counter() - start

    start = time.perf_counter()
    figures = _figures(cfg, run_dir, stages)
    walls["figures"] = time.perf_counter() - start

    evaluation, stage_extras = {}, {}
    for stage in chain:  # in training order (the report's rows); a later stage's evaluation of a method (same episodes) wins
        for key, value in stage_results[stage]["final"].items():
            if isinstance(value, dict) and "per_task" in value:
                evaluation[key] = value
            else:
                stage_extras.setdefault(stage, {})[key] = value
    extras = _top_level_extras(stage_extras, chain, final)
    # other agents' finished stages in this folder (a run of pipeline.py agent=<other>, same task and
    # seed): their methods join the summary, so one folder per task and seed holds every agent
    others, stale = {}, {}
    for path in sorted(run_dir.glob("*/results.json")):
        stage = path.parent.name
        if stage in chain:
            continue
        res = json.loads(path.read_text())
        if (res.get("task"), res.get("seed"), res.get("size")) != (task.name, cfg.seed, cfg.size.name):
            continue
        changed = [f for f, info in (res.get("requires") or {}).items()
                   if not Path(info["path"]).exists() or file_digest(info["path"]) != info["sha256"]]
        if changed:  # trained on a model file that has been replaced since: not this folder's result
            stale[stage] = f"{', '.join(changed)} changed since it was trained"
            continue
        others[stage] = str(path.relative_to(run_dir))
        for key, value in res.get("final", {}).items():  # their extras too (HILP's Spearman, the basin, ...)
            is_eval = isinstance(value, dict) and "per_task" in value
            (evaluation if is_eval else extras).setdefault(key, value)
            if not is_eval:
                stage_extras.setdefault(stage, {})[key] = value
    corr = extras.get("latent_maze_correlation")
    results = {
        "task": task.name, "seed": cfg.seed, "size": cfg.size.name, "agent": final, "stages": chain,
        "other_stages": others, "stale_stages": stale, "evaluation": evaluation, **extras, "latent_maze_spearman": corr["spearman"] if corr else None,
        # each stage's own extras: the top-level ones are this run's chain's (an energy model's planner and
        # basin there are the final agent's when two energy models share the folder)
        "stage_extras": stage_extras,
        # this invocation's wall time per step (a reused stage's is only its check), and each stage's own
        # training time as its results.json recorded it when it was trained
        "wall_seconds": walls, "reused_stages": reused,
        "train_seconds": {stage: stage_results[stage].get("train_seconds_this_run") for stage in chain},
        "dataset_generated": generated, "figures": figures, "code": code_version(),
        "machine": machine_info(),  # where this invocation ran (its wall times' machine)
        "artifacts": {stage: str(model_file(stages[stage], stage)) for stage in chain},
        "config": {"pipeline": OmegaConf.to_container(cfg, resolve=True),
                   **{stage: OmegaConf.to_container(c, resolve=True) for stage, c in stage_cfgs.items()}},
    }
    atomic_write_text(run_dir / "results.json", json.dumps(results, indent=2))
    write_report(run_dir, results)
    if publish is not None:
        _publish(run_dir, publish, results, [*chain, *others])
    return results


_DATASET_FIELDS = ("data_seed", "generate")  # pipeline fields that change a generated dataset


def _dataset_settings(conf: dict) -> dict:
    """The fields of a pipeline config that change a generated dataset (``generate.resume`` does not: a resumed
    collection writes the files of an uninterrupted one)."""
    out = {k: conf.get(k) for k in _DATASET_FIELDS}
    if isinstance(out["generate"], dict):
        out["generate"] = {k: v for k, v in out["generate"].items() if k != "resume"}
    return out


def _published_stage_config(publish: Path, stage: str, summary: dict) -> dict | None:
    """The composed config a published stage was trained with: its ``config.yaml``, else the summary's entry."""
    path = publish / stage / "config.yaml"
    if path.is_file():
        return OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    return (summary.get("config") or {}).get(stage)


def _published_summary(publish: Path, chain: list[str], stage_cfgs: dict[str, DictConfig],
                       cfg: DictConfig) -> dict | None:
    """The published summary when ``publish`` holds every stage of ``chain`` trained with these configs, else
    None. Every stage that is published is checked first: one trained with other settings (or a summary
    whose dataset settings differ) is an error naming what differs, also when other stages are missing."""
    summary = read_json(publish / "results.json")
    if summary is None:
        return None
    recorded = (summary.get("config") or {}).get("pipeline") or {}
    now = OmegaConf.to_container(cfg, resolve=True)
    check_published(publish / "results.json", _dataset_settings(now), _dataset_settings(recorded))
    complete = True
    stale = summary.get("stale_stages") or {}
    for stage in chain:
        if not (publish / stage / "results.json").is_file():
            complete = False
            continue
        if stage in stale:  # trained on a model that was later replaced there: not this chain's result
            print(f"{publish / stage}: stale in the published summary ({stale[stage]}); redone")
            complete = False
            continue
        config = _published_stage_config(publish, stage, summary)
        if config is None:  # published without its config (by hand): cannot be checked, so it is redone
            print(f"{publish / stage}: published without its config; redone and replaced")
            complete = False
            continue
        check_published(publish / stage / "results.json", OmegaConf.to_container(stage_cfgs[stage], resolve=True),
                        config, tuple(get_agent(stage).requires))
    if not complete:
        missing = [s for s in chain if not (publish / s / "results.json").is_file()]
        if missing and len(missing) < len(chain):
            print(f"{publish}: stages {missing} of {chain} are not published (the models of the others are not "
                  "published either): the chain is trained here")
        return None
    print(f"{summary.get('task')} seed {summary.get('seed')}: stages {chain} published in {publish} with these "
          f"settings (code {str((summary.get('code') or {}).get('commit', 'unrecorded'))[:10]}); not redone")
    final = _final_agent(cfg)
    # the summary as this run would have written it: its agent and chain, the final agent's extras on top
    # (whoever published last may have been another agent of the same folder)
    stage_extras = summary.get("stage_extras") or {}
    out = {**summary, "agent": final, "stages": chain, "published_from": str(publish)}
    out["other_stages"] = {s: f"{s}/results.json" for s in [*summary.get("stages", []), *(summary.get("other_stages") or {})]
                           if s not in chain and s not in stale}
    out["artifacts"] = {k: v for k, v in (summary.get("artifacts") or {}).items() if k in chain}  # those recorded
    out.update(_top_level_extras(stage_extras, chain, final))
    return out


def _publish(run_dir: Path, publish: Path, results: dict, stages: list[str]) -> None:
    """Copies the run's stage results and configs into ``publish`` and writes its summary and report there.

    The summary is this run's (its ``stages``, ``artifacts``, wall times), merged over one already published
    for this task and seed: that one's other agents join ``other_stages`` with their methods, configs and
    extras, except a stage trained on another model than the one this run trained for it (``stale_stages``).
    ``report.md`` is written from the merged summary, without the run's figures (they stay in the run folder).
    """
    merged = json.loads(json.dumps(results))
    merged["code"] = code_version()
    merged["config"].update({s: OmegaConf.to_container(OmegaConf.load(run_dir / s / "config.yaml"), resolve=True)
                             for s in stages if s not in merged["config"] and (run_dir / s / "config.yaml").is_file()})
    old = read_json(publish / "results.json")
    if old is not None:
        digests = {s: file_digest(model_file(run_dir / s, s)) for s in results["stages"]}
        for stage in [*old.get("stages", []), *old.get("other_stages", {})]:
            if stage in stages or stage in merged["other_stages"] or stage in merged["stale_stages"]:
                continue
            res = read_json(publish / stage / "results.json") or {}
            changed = [f for f, info in (res.get("requires") or {}).items()
                       if info.get("agent") in digests and info.get("sha256") != digests[info["agent"]]]
            if changed:
                merged["stale_stages"][stage] = f"published; trained on another {', '.join(changed)} than this run's"
                continue
            merged["other_stages"][stage] = f"{stage}/results.json"
            for key, value in (res.get("final") or {}).items():
                if isinstance(value, dict) and "per_task" in value:
                    merged["evaluation"].setdefault(key, value)
            merged["stage_extras"].setdefault(stage, (old.get("stage_extras") or {}).get(stage, {}))
            if stage in (old.get("config") or {}):
                merged["config"].setdefault(stage, old["config"][stage])
        own = {"stages", "artifacts", "wall_seconds", "reused_stages", "train_seconds", "figures", "code", "machine", "agent", "dataset_generated",
               "stale_stages"}
        stale = any(v.startswith("published;") for v in merged["stale_stages"].values())
        for key, value in old.items():  # the published run's extras (e.g. its HILP encoder's Spearman), unless stale
            if not stale and key not in own and merged.get(key) is None:
                merged[key] = value
    merged["figures"] = {}
    files = {f"{stage}/{name}": run_dir / stage / name for stage in stages for name in ("results.json", "config.yaml")
             if (run_dir / stage / name).is_file()}
    copy_published(files, publish)
    atomic_write_text(publish / "results.json", json.dumps(merged, indent=2))
    write_report(publish, merged)
    print(f"published {publish}")
