"""Speed benchmark of every registered agent's update, its policy's decisions and evaluation (config/benchmark.yaml)."""
from __future__ import annotations

import json
from pathlib import Path

import hydra
from hydra import compose
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

import torchrl_ebm.agents  # noqa: F401  (the built-in agents' defaults, for the training config)
from torchrl_ebm.checkpoint import atomic_write_text
from torchrl_ebm.trainers.benchmark import run_benchmark, to_markdown


@hydra.main(config_path="config", config_name="benchmark", version_base="1.3")
def main(cfg: DictConfig) -> None:
    res = run_benchmark(cfg, compose_run=lambda overrides: compose("train", overrides=overrides))
    out = Path(HydraConfig.get().runtime.output_dir)
    atomic_write_text(out / "benchmark.json", json.dumps(res, indent=2))
    md = to_markdown(res)
    atomic_write_text(out / "benchmark.md", md)
    print(md)


if __name__ == "__main__":
    main()
