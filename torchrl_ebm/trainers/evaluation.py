"""Evaluating a saved agent: the evaluate recipe's one call."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from torchrl_ebm.agents import load_agent, OfflineData
from torchrl_ebm.checkpoint import atomic_write_text
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.evaluation import evaluate_goal_policy, validation_pairs
from torchrl_ebm.evaluation.goal_pose import with_goal_pose
from torchrl_ebm.tasks import get_task
from torchrl_ebm.trainers.offline import save_rollout_figures
from torchrl_ebm.trainers.runtime import resolve_device

__all__ = ["evaluate_checkpoint"]


def evaluate_checkpoint(cfg: DictConfig) -> dict:
    """Loads ``cfg.checkpoint`` (any agent), evaluates its policy ``cfg.policy`` (default: the agent's
    first method) with ``cfg.agent_overrides`` applied to its config (dotlist, e.g.
    ``planner.steps=3``), on the task's evaluation tasks, on the custom ``init_ij`` -> ``goal_ij``
    cell pair, or (``pairs=validation``) on the maze's validation pairs (where settings are chosen), with
    ``cfg.goal_pose`` (antmaze) what the policy sees of the goal's body
    (:func:`~torchrl_ebm.evaluation.goal_pose.with_goal_pose`),
    and writes ``eval_<policy>[_validation][_goal-<pose>].json`` next to the checkpoint (or to ``cfg.output``), with
    ``cfg.record_paths`` (default 10) also the first episodes of each task drawn over the maze, the same
    path with ``.png`` (:func:`~torchrl_ebm.viz.plot_rollouts`). With ``cfg.extras``, also the agent's
    :meth:`~torchrl_ebm.agents.Agent.evaluation_extras` (HILP: Spearman, shortcuts, profile, descent; their
    dataset states drawn with ``cfg.seed``, so not the training's draw) under ``"extras"``; with ``extras`` and
    ``episodes_per_task=0``, those alone, without rollouts."""
    device = resolve_device(cfg.device)
    overrides = OmegaConf.from_dotlist(list(cfg.agent_overrides)) if cfg.agent_overrides else None
    agent = load_agent(cfg.checkpoint, device=device, config_overrides=overrides)
    task = get_task(cfg.task or agent.task.name)
    torch.manual_seed(cfg.seed)
    data = OfflineData(task, cfg.data.data_dir, cfg.data.cache_dir)
    policy_name = cfg.policy or agent.available_methods()[0]
    goal_pose = cfg.get("goal_pose")
    policy = with_goal_pose(agent.policy(policy_name, data), goal_pose, task, data)
    cells = {} if cfg.init_ij is None and cfg.goal_ij is None else {
        "init_ij": None if cfg.init_ij is None else list(cfg.init_ij),
        "goal_ij": None if cfg.goal_ij is None else list(cfg.goal_ij)}
    pairs = cfg.get("pairs")
    if pairs not in (None, "evaluation", "validation"):
        raise OGBenchInputError(f"pairs must be null, 'evaluation' or 'validation', got {pairs!r}")
    if pairs == "validation":
        if cells:
            raise OGBenchInputError("pairs=validation replaces init_ij / goal_ij: give one or the other")
        cells = {"pairs": validation_pairs(task.maze)}
    record = cfg.get("record_paths", 0) or 0
    extras = bool(cfg.get("extras", False))
    if cfg.episodes_per_task == 0 and extras:  # the model's measurements alone (e.g. an encoder's geometry)
        result = {}
    else:
        result = evaluate_goal_policy(policy, task, episodes_per_task=cfg.episodes_per_task, seed=cfg.seed,
                                      max_episode_steps=cfg.max_episode_steps, record_paths=record, **cells)
    paths = result.pop("paths", None)
    out = {"task": task.name, "agent": agent.name, "policy": policy_name, "checkpoint": str(cfg.checkpoint),
           "checkpoint_step": agent.step, **cells, **result, "config": OmegaConf.to_container(cfg, resolve=True)}
    if extras:  # what the training's final evaluation adds (HILP: the latent geometry), on a draw seeded here
        with torch.random.fork_rng():
            torch.manual_seed(cfg.seed)
            out["extras"] = agent.evaluation_extras(data, seed=cfg.seed)
    suffix = "_validation" if pairs == "validation" else ""
    if goal_pose not in (None, "env"):
        suffix += f"_goal-{goal_pose}"
    if cfg.agent_overrides:  # one file per setting tried (the validation pairs are where settings are compared)
        suffix += "_" + hashlib.sha256(" ".join(map(str, cfg.agent_overrides)).encode()).hexdigest()[:8]
    path = Path(cfg.output) if cfg.output else Path(cfg.checkpoint).with_name(f"eval_{policy_name}{suffix}.json")
    if paths:
        literal = path.with_suffix(".png").name.replace("{", "{{").replace("}", "}}")  # no format fields in the name
        out["figure"] = str(save_rollout_figures({policy_name: {"paths": paths}}, task, path.parent,
                                                 name=literal)[policy_name])
    atomic_write_text(path, json.dumps(out, indent=2))
    out["output"] = str(path)
    return out
