"""Train HILP for several seeds at once (one vmapped update), then evaluate each seed.

    python recipes/train_hilp_seeds.py task=pointmaze-medium-navigate size=paper device=cuda seeds=[0,1,2,3,4]

Writes <run>/seed<s>/hilp_model.pt and results.json per seed (the same files as train_hilp.py), and
<run>/checkpoints/last.pt for all seeds together. Re-running the same command resumes.
"""
from __future__ import annotations

import json

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from hilp_seeds import train_hilp_seeds


@hydra.main(config_path="config", config_name="train_hilp_seeds", version_base="1.3")
def main(cfg: DictConfig) -> None:
    results = train_hilp_seeds(cfg, HydraConfig.get().runtime.output_dir)
    print(json.dumps({f"seed{s}": {"hilp": r["final"]["hilp"]["overall"],
                                   "latent_maze_spearman": r["final"]["latent_maze_correlation"]["spearman"]}
                      for s, r in results.items() if isinstance(r, dict) and "final" in r}, indent=2))


if __name__ == "__main__":
    main()
