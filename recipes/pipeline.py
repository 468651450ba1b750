"""The main job: from a task name to a run folder with results.json, report.md and figures.

    python recipes/pipeline.py task=pointmaze-medium-navigate

Stages (each skipped when its model exists, so a re-run continues after a crash): dataset (generated
if missing) -> every agent the final one builds on, then the final one (agent=ebm: HILP, then the
energy model, which evaluates the EBM planner and the HILP policy side by side) -> figures ->
results.json + report.md. Each stage is the training config (train.yaml) with agent=<stage>.
"""
from __future__ import annotations

import json
from pathlib import Path

import hydra
from hydra import compose
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

import torchrl_ebm.agents  # noqa: F401  (the built-in agents' defaults, for the stages' configs)
from torchrl_ebm.trainers import set_threads
from torchrl_ebm.trainers.pipeline import run_pipeline


@hydra.main(config_path="config", config_name="pipeline", version_base="1.3")
def main(cfg: DictConfig) -> None:
    set_threads(cfg.threads)
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    results = run_pipeline(cfg, run_dir, compose_stage=lambda overrides: compose("train", overrides=overrides))
    ev = results["evaluation"]
    print(json.dumps({m: {"per_task": ev[m]["per_task"], "overall": ev[m]["overall"]} for m in ev}, indent=2))
    print(f"report: {Path(results.get('published_from', run_dir)) / 'report.md'}")


if __name__ == "__main__":
    main()
