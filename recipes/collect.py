"""Collect episodes of a trained agent's policy with torchrl collectors (config/collect.yaml).

    python recipes/collect.py checkpoint=<...>/ebm_model.pt episodes=20 workers=2

Writes replay_buffer/ (a torchrl replay buffer, dumped), <task>-collected.npz (OGBench's dataset format)
and collect.json into the run folder.
"""
from __future__ import annotations

import json

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchrl_ebm.trainers import set_threads
from torchrl_ebm.trainers.collect import collect_checkpoint


@hydra.main(config_path="config", config_name="collect", version_base="1.3")
def main(cfg: DictConfig) -> None:
    set_threads(cfg.threads)
    out = collect_checkpoint(cfg, HydraConfig.get().runtime.output_dir)
    print(json.dumps({k: out[k] for k in ("episodes", "transitions", "success_rate", "seconds", "dataset")}, indent=2))


if __name__ == "__main__":
    main()
