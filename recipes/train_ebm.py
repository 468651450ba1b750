"""Train the energy-shaped transition model on a frozen HILP encoder, then evaluate the planner.

    python recipes/train_ebm.py hilp_checkpoint=outputs/hilp/pointmaze-medium-navigate/cpu/seed0/hilp_model.pt

The run folder gets config.yaml, logs/, checkpoints/last.pt, ebm_model.pt and results.json
(EBM planner and HILP policy success side by side). Re-running the same command resumes.
"""
from __future__ import annotations

import json
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from ebm import train_ebm


OmegaConf.register_new_resolver("dirname", lambda path: str(Path(path).parent), replace=True)


@hydra.main(config_path="config", config_name="train_ebm", version_base="1.3")
def main(cfg: DictConfig) -> None:
    results = train_ebm(cfg, HydraConfig.get().runtime.output_dir)
    if "final" in results:
        final = results["final"]
        print(json.dumps({m: {"per_task": final[m]["per_task"], "overall": final[m]["overall"]}
                          for m in ("ebm", "hilp") if m in final}, indent=2))


if __name__ == "__main__":
    main()
