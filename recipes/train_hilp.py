"""Train HILP (Hilbert encoder + skill actor) offline on an OGBench dataset, then evaluate it.

    python recipes/train_hilp.py task=pointmaze-medium-navigate size=cpu seed=0

The run folder (default outputs/hilp/<task>/<size>/seed<seed>) gets config.yaml, logs/ (CSV),
checkpoints/last.pt, hilp_model.pt and results.json. Re-running the same command resumes.
"""
from __future__ import annotations

import json

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from hilp import train_hilp


@hydra.main(config_path="config", config_name="train_hilp", version_base="1.3")
def main(cfg: DictConfig) -> None:
    results = train_hilp(cfg, HydraConfig.get().runtime.output_dir)
    if "final" in results:
        final = results["final"]
        print(json.dumps({"hilp": final["hilp"]["per_task"], "overall": final["hilp"]["overall"],
                          "latent_maze_spearman": final["latent_maze_correlation"]["spearman"]}, indent=2))


if __name__ == "__main__":
    main()
