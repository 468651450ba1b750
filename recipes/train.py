"""Train a registered agent offline on an OGBench dataset, then evaluate it.

    python recipes/train.py agent=hilp task=pointmaze-medium-navigate size=cpu seed=0
    python recipes/train.py agent=ebm agent.hilp_checkpoint=outputs/hilp/pointmaze-medium-navigate/cpu/seed0/hilp_model.pt

Writes config.yaml, logs/, checkpoints/last, <agent>_model.pt and results.json into the run folder;
re-running the same command resumes.
"""
from __future__ import annotations

import json
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

import torchrl_ebm.agents  # noqa: F401  (the built-in agents' defaults, for the config's defaults lists)
from torchrl_ebm.trainers import set_threads, train

OmegaConf.register_new_resolver("dirname", lambda path: str(Path(path).parent) if path else "outputs/ebm",
                                replace=True)
OmegaConf.register_new_resolver("seed_dir", lambda seed, seeds=None: f"seed{seed}" if seeds is None else
                                "seeds" + "-".join(map(str, seeds)), replace=True)


@hydra.main(config_path="config", config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> None:
    set_threads(cfg.threads)
    results = train(cfg, HydraConfig.get().runtime.output_dir)
    runs = results.values() if cfg.seeds is not None and "stopped_at" not in results else [results]
    for res in runs:
        if "final" in res:
            print(json.dumps({"seed": res["seed"], **{m: {"per_task": r["per_task"], "overall": r["overall"]}
                                                       for m, r in res["final"].items() if "overall" in r}}, indent=2))


if __name__ == "__main__":
    main()
