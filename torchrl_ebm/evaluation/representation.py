"""How well latent distances follow maze distances (the quantity of HILP's Figure 5)."""
from __future__ import annotations

import numpy as np
import torch
from scipy.stats import spearmanr

from torchrl_ebm.devices import module_device
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.modules.hilbert import HilbertEncoder
from torchrl_ebm.tasks import OGBenchTask, get_task

__all__ = ["latent_maze_distance_correlation", "latent_profile", "latent_shortcuts", "task_start_xys"]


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


@torch.no_grad()
def _cell_pairs(encoder: HilbertEncoder, observations: torch.Tensor, task: OGBenchTask | str, caller: str):
    """Each free cell's dataset observation nearest its centre (cells without one left out), and the ``[C, C]``
    latent (member 0 of the encoder, as the policies use) and BFS maze distances between them."""
    task = get_task(task)
    layout = task.layout()
    xy = observations[:, :2].cpu().numpy().astype(np.float64)
    owner = layout.xy_to_ij_array(xy)
    cells, rows = [], []
    for cell in layout.free_cells:
        mine = np.flatnonzero((owner[:, 0] == cell[0]) & (owner[:, 1] == cell[1]))
        if len(mine):
            centre = np.asarray(layout.ij_to_xy(cell))
            cells.append(cell)
            rows.append(int(mine[np.argmin(((xy[mine] - centre) ** 2).sum(-1))]))
    if len(cells) < 2:
        raise OGBenchInputError(f"{caller} needs observations in at least 2 free cells of {task.name}'s maze, "
                                f"got {len(cells)}")
    z = encoder.encode(observations[rows].to(module_device(encoder))).double()
    latent = torch.cdist(z, z).cpu().numpy()
    ij = np.asarray(cells)
    maze = layout.distance_table[ij[:, None, 0], ij[:, None, 1], ij[None, :, 0], ij[None, :, 1]].astype(np.float64)
    return cells, latent, maze


@torch.no_grad()
def latent_profile(encoder: HilbertEncoder, observations: torch.Tensor, task: OGBenchTask | str) -> dict:
    """The latent distance between maze cells as a function of their maze distance: where the geometry flattens.

    For a Hilbert value trained to its fixed point, the latent distance of two states ``t`` env steps apart is the
    discounted ``(1 - gamma^t) / (1 - gamma)``: with about ``k`` steps per cell it rises with the maze distance ``d``
    as ``(1 - gamma^(k d)) / (1 - gamma)``, bending towards ``1 / (1 - gamma)`` but still rising, so the order of
    far cells survives. A profile that stops rising well below that curve means the encoder no longer tells far
    cells apart, and a latent planner aiming at a far goal loses its direction. Cell pairs as in
    :func:`latent_shortcuts` (each free cell's dataset observation nearest its centre).

    Returns:
        ``{"maze_distance": [d, ...], "median": [...], "q25": [...], "q75": [...], "pairs": [...]}``: per BFS
        distance ``d`` (hops between cells) present among the pairs, the quartiles of their latent distances and
        how many pairs there are.
    """
    _, latent, maze = _cell_pairs(encoder, observations, task, "latent_profile")
    a_idx, b_idx = np.triu_indices(latent.shape[0], k=1)
    lat, hops = latent[a_idx, b_idx], maze[a_idx, b_idx]
    keep = hops > 0
    lat, hops = lat[keep], hops[keep]
    out = {"maze_distance": [], "median": [], "q25": [], "q75": [], "pairs": []}
    for d in np.unique(hops):
        q25, q50, q75 = np.quantile(lat[hops == d], [0.25, 0.5, 0.75])
        for key, value in (("maze_distance", int(d)), ("median", float(q50)), ("q25", float(q25)),
                           ("q75", float(q75)), ("pairs", int((hops == d).sum()))):
            out[key].append(value)
    return out


@torch.no_grad()
def latent_shortcuts(
    encoder: HilbertEncoder,
    observations: torch.Tensor,
    task: OGBenchTask | str,
    *,
    top: int = 10,
    min_pairs: int = 5,
) -> dict:
    """The maze cell pairs whose latent distance is shortest for their maze distance: where the encoder's geometry
    cuts through a wall.

    A Hilbert encoder's latent distance estimates the temporal distance, so cell pairs at the same BFS distance
    should lie about equally far apart in latent space. Each pair's latent distance is compared with the median
    over the pairs at its maze distance (pooled over neighbouring distances until at least ``min_pairs`` pairs):
    not with one median per hop over all pairs, because a discounted value saturates (``(1 - gamma^t) / (1 -
    gamma)``), so far pairs are closer per hop on every maze and would crowd out the real shortcuts on the large
    ones. A pair far below its distance's median pulls a latent planner (the minimax midpoint of HILP-Plan, the
    energy model's target) across the wall between the two cells. Each free cell is represented by the dataset
    observation nearest its centre (cells without one are left out); member 0 of the encoder is used, as by the
    policies.

    Args:
        encoder: the Hilbert encoder.
        observations: ``[N, ob]`` dataset observations (xy in the first two dims).
        task: gives the maze.

    Keyword Args:
        top: how many pairs and cells to list.
        min_pairs: the fewest pairs a maze distance's median is taken over.

    Returns:
        ``{"reference": "same_maze_distance", "median_latent_per_cell": m, "pairs": [...], "cells": [...],
        "num_cells": C}``: ``pairs`` the ``top`` pairs with the smallest ``relative = latent / median latent at that
        maze distance``, each with its ``cells`` ([i, j] twice), ``maze_distance`` (BFS hops), ``latent_distance``
        and ``relative``; ``cells`` the ``top`` cells with the smallest median ``relative`` over their pairs
        (``cell``, ``median_relative``, ``min_relative``); ``m`` the median latent distance per hop over all pairs
        (the latent scale, for reports).
    """
    cells, latent, maze = _cell_pairs(encoder, observations, task, "latent_shortcuts")
    a_idx, b_idx = np.triu_indices(len(cells), k=1)
    keep = maze[a_idx, b_idx] > 0
    a_idx, b_idx = a_idx[keep], b_idx[keep]
    lat, hops = latent[a_idx, b_idx], maze[a_idx, b_idx]
    median = float(np.median(lat / hops))
    reference = np.empty_like(lat)
    for d in np.unique(hops):  # the median latent distance of the pairs at maze distance d (pooled: d +- w)
        w = 0
        while (pool := np.abs(hops - d) <= w).sum() < min(int(min_pairs), len(hops)):
            w += 1
        reference[hops == d] = np.median(lat[pool])
    with np.errstate(divide="ignore", invalid="ignore"):
        relative = np.where(reference > 0, lat / reference, np.nan)
    order = np.argsort(relative, kind="stable")[: int(top)]
    pairs = [{"cells": [list(cells[a_idx[k]]), list(cells[b_idx[k]])], "maze_distance": int(maze[a_idx[k], b_idx[k]]),
              "latent_distance": float(latent[a_idx[k], b_idx[k]]), "relative": float(relative[k])} for k in order]
    per_cell = []
    for c in range(len(cells)):
        mine = relative[(a_idx == c) | (b_idx == c)]
        per_cell.append((float(np.median(mine)), float(mine.min()), c))
    per_cell.sort()
    return {"reference": "same_maze_distance", "median_latent_per_cell": median, "pairs": pairs, "num_cells": len(cells),
            "cells": [{"cell": list(cells[c]), "median_relative": med, "min_relative": low}
                      for med, low, c in per_cell[: int(top)]]}
