"""Evaluate a trained agent on its OGBench task and write the results as JSON.

    python recipes/evaluate.py checkpoint=.../hilp_model.pt policy=hilp episodes_per_task=50
"""
from __future__ import annotations

import json
from pathlib import Path

import hydra
import torch
from omegaconf import DictConfig, OmegaConf

from common import resolve_device
from ebm import load_ebm_model, make_ebm_policy, resolve_goal_radius
from hilp import load_hilp_model
from torchrl_ebm.checkpoint import atomic_write_text
from torchrl_ebm.data import OGBenchExperienceReplay
from torchrl_ebm.devices import module_device
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.evaluation import evaluate_goal_policy
from torchrl_ebm.planning import make_hilp_policy, MidpointPlanner

POLICIES = ("hilp", "hilp_plan", "ebm")


def build_policy(cfg: DictConfig, model: dict, task: str):
    if cfg.policy not in POLICIES:
        raise OGBenchInputError(f"unknown policy {cfg.policy!r}: expected one of {POLICIES}")
    planner = None
    if cfg.policy == "ebm":
        if not cfg.ebm_checkpoint or not Path(cfg.ebm_checkpoint).is_file():
            raise OGBenchInputError(f"policy=ebm needs ebm_checkpoint=<ebm_model.pt>; got {cfg.ebm_checkpoint!r}")
        ebm = load_ebm_model(cfg.ebm_checkpoint)
        step_size = ebm["alpha"] if cfg.energy_planner.step_size is None else float(cfg.energy_planner.step_size)
        energy = ebm["energy"].to(module_device(model["encoder"]))
        goal_radius = resolve_goal_radius(cfg.energy_planner.goal_radius, ebm["target_radius"])
        return make_ebm_policy(model, energy, steps=cfg.energy_planner.steps, step_size=step_size,
                               goal_radius=goal_radius)
    if cfg.policy == "hilp_plan":
        ds = OGBenchExperienceReplay(task, data_dir=cfg.data.data_dir, root=cfg.data.cache_dir)
        idx = torch.randint(len(ds), (int(cfg.planning.states),))
        with torch.no_grad():
            latents = model["encoder"].encode(ds[idx]["observation"].to(module_device(model["encoder"])))
        planner = MidpointPlanner(latents, num_recursions=cfg.planning.recursions, num_knns=cfg.planning.knns)
    return make_hilp_policy(model["encoder"], model["actor"], planner=planner)


def run_evaluation(cfg: DictConfig) -> dict:
    checkpoint = Path(cfg.checkpoint)
    if not checkpoint.is_file():
        raise OGBenchInputError(f"{checkpoint}: checkpoint not found")
    model = load_hilp_model(checkpoint)
    device = resolve_device(cfg.device)
    model["encoder"], model["actor"] = model["encoder"].to(device), model["actor"].to(device)
    task = cfg.task or model["task"]
    torch.manual_seed(cfg.seed)
    policy = build_policy(cfg, model, task)
    result = evaluate_goal_policy(policy, task, episodes_per_task=cfg.episodes_per_task, seed=cfg.seed,
                                  max_episode_steps=cfg.max_episode_steps)
    out = {"task": task, "policy": cfg.policy, "checkpoint": str(checkpoint), "checkpoint_step": model["step"],
           **result, "config": OmegaConf.to_container(cfg, resolve=True)}
    path = Path(cfg.output) if cfg.output else checkpoint.with_name(f"eval_{cfg.policy}.json")
    atomic_write_text(path, json.dumps(out, indent=2))
    out["output"] = str(path)
    return out


@hydra.main(config_path="config", config_name="evaluate", version_base="1.3")
def main(cfg: DictConfig) -> None:
    out = run_evaluation(cfg)
    print(json.dumps({"per_task": out["per_task"], "overall": out["overall"], "output": out["output"]}, indent=2))


if __name__ == "__main__":
    main()
