"""Train the ant expert (torchrl SAC on OGBench's online-ant-xy-v0) that collects the antmaze datasets (config/ant_expert.yaml).

    python recipes/train_ant_expert.py

Writes ant_expert.pt, results.json (mean displacement per step along held-out commanded directions,
beside a random policy's) and checkpoints/last into the run folder; re-running resumes.
"""
from __future__ import annotations

import json

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchrl_ebm.experts import train_ant_expert
from torchrl_ebm.trainers import set_threads


@hydra.main(config_path="config", config_name="ant_expert", version_base="1.3")
def main(cfg: DictConfig) -> None:
    set_threads(cfg.threads)
    res = train_ant_expert(cfg, HydraConfig.get().runtime.output_dir)
    print(json.dumps({k: res[k] for k in ("env_steps", "updates", "expert", "random")}, indent=2))


if __name__ == "__main__":
    main()
