"""Generate an OGBench navigation dataset (train + -val .npz files) on this machine.

    python recipes/generate_dataset.py task=pointmaze-medium-navigate

The run folder (``outputs/generate/<task>/<time>``) gets ``coverage.png``: where the training states lie
in the maze, and a few whole episodes (``figure=false``: none).
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import hydra
import numpy as np
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchrl_ebm.data.generation import dataset_paths, generate_dataset
from torchrl_ebm.tasks import get_task


@hydra.main(config_path="config", config_name="generate_dataset", version_base="1.3")
def main(cfg: DictConfig) -> None:
    start = time.perf_counter()
    if not cfg.overwrite and all(p.exists() for p in dataset_paths(cfg.task, cfg.data_dir)):
        print("dataset files already exist; pass overwrite=true to regenerate")
    train_path, val_path = generate_dataset(
        cfg.task,
        cfg.data_dir,
        seed=cfg.seed,
        num_episodes=cfg.num_episodes,
        episode_length=cfg.episode_length,
        noise=cfg.noise,
        workers=cfg.workers,
        expert=cfg.expert,
        overwrite=cfg.overwrite,
        resume=cfg.resume,
    )
    meta_path = train_path.with_suffix(".json")
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    print(f"train: {train_path}\nval:   {val_path}")
    print(f"wall time: {time.perf_counter() - start:.1f} s  (metadata: {json.dumps(meta)})")
    if cfg.figure:
        from torchrl_ebm.viz import plot_dataset_coverage, save_figure

        with np.load(train_path) as data:  # only the two fields the figure needs
            xy, terminals = data["observations"][:, :2], data["terminals"]
        out = save_figure(plot_dataset_coverage(xy, terminals, get_task(cfg.task).layout(),
                                                title=f"{cfg.task} (seed {cfg.seed}): training states"),
                          Path(HydraConfig.get().runtime.output_dir) / "coverage.png")
        print(f"figure: {out}")


if __name__ == "__main__":
    main()
