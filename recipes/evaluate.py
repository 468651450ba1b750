"""Evaluate a trained agent (any registered one, read from its model file) and write the results as JSON.

    python recipes/evaluate.py checkpoint=.../hilp_model.pt policy=hilp_plan episodes_per_task=50
"""
from __future__ import annotations

import json

import hydra
from omegaconf import DictConfig

from torchrl_ebm.trainers import set_threads
from torchrl_ebm.trainers.evaluation import evaluate_checkpoint


@hydra.main(config_path="config", config_name="evaluate", version_base="1.3")
def main(cfg: DictConfig) -> None:
    set_threads(cfg.threads)
    out = evaluate_checkpoint(cfg)
    shown = {k: out[k] for k in ("per_task", "overall") if k in out}  # (none with extras and no episodes)
    if "extras" in out:
        shown["extras"] = sorted(out["extras"])
    print(json.dumps({**shown, "output": out["output"]}, indent=2))


if __name__ == "__main__":
    main()
