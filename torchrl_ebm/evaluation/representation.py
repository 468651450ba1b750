"""How well latent distances follow maze distances (the quantity of HILP's Figure 5)."""
from __future__ import annotations

import numpy as np
import torch
from scipy.stats import spearmanr

from torchrl_ebm.devices import module_device

from torchrl_ebm.modules.hilbert import HilbertEncoder
from torchrl_ebm.tasks import OGBenchTask, get_task

__all__ = ["latent_maze_distance_correlation", "task_start_xys"]


def task_start_xys(task: OGBenchTask | str) -> list[tuple[float, float]]:
    """Centres of the start cells of the task's 5 evaluation tasks."""
    task = get_task(task)
    env = task.make_gym_env()
    try:
        base = env.unwrapped
        return [tuple(map(float, base.ij_to_xy(info["init_ij"]))) for info in base.task_infos]
    finally:
        env.close()


@torch.no_grad()
def latent_maze_distance_correlation(
    encoder: HilbertEncoder,
    observations: torch.Tensor,
    task: OGBenchTask | str,
    *,
    reference_xys: list[tuple[float, float]] | None = None,
) -> dict:
    """Spearman correlation between ``||phi(s) - phi(s0)||`` and the BFS maze distance from s0.

    Args:
        encoder: the Hilbert encoder (member 0 is used).
        observations: ``[N, ob]`` dataset observations (xy in the first two dims).
        task: gives the maze.

    Keyword Args:
        reference_xys: the s0 positions (default: the 5 evaluation tasks' start cells); each s0
            is the dataset observation nearest to that position.

    Returns:
        ``{"spearman": mean over s0, "per_reference": [...], "num_states": N}``.
    """
    task = get_task(task)
    layout = task.layout()
    refs = reference_xys if reference_xys is not None else task_start_xys(task)
    xy = observations[:, :2].cpu().numpy()
    z = encoder.encode(observations.to(module_device(encoder)))
    per_ref = []
    for ref in refs:
        i0 = int(np.argmin(((xy - np.asarray(ref)) ** 2).sum(-1)))
        latent_dist = (z - z[i0]).norm(dim=-1).cpu().numpy()
        maze_dist = layout.maze_distance_xy(xy, xy[i0]).astype(np.float64)
        valid = maze_dist >= 0
        per_ref.append(float(spearmanr(latent_dist[valid], maze_dist[valid]).statistic))
    return {"spearman": float(np.mean(per_ref)), "per_reference": per_ref, "num_states": int(observations.shape[0])}
