"""What the results table costs on this machine: every stage and evaluation timed now (config/table_cost.yaml)."""
from __future__ import annotations

import json
from pathlib import Path

import hydra
from hydra import compose
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

import torchrl_ebm.agents  # noqa: F401  (the built-in agents' defaults, for the stages' configs)
from torchrl_ebm.checkpoint import atomic_write_text
from torchrl_ebm.trainers.table_cost import run_table_cost, to_markdown


@hydra.main(config_path="config", config_name="table_cost", version_base="1.3")
def main(cfg: DictConfig) -> None:
    res = run_table_cost(cfg, compose_pipeline=lambda o: compose("pipeline", overrides=o),
                         compose_stage=lambda o: compose("train", overrides=o))
    out = Path(HydraConfig.get().runtime.output_dir)
    atomic_write_text(out / "table_cost.json", json.dumps(res, indent=2))
    md = to_markdown(res)
    atomic_write_text(out / "table_cost.md", md)
    print(md)


if __name__ == "__main__":
    main()
