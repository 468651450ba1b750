"""How well latent distances follow maze distances (the quantity of HILP's Figure 5)."""
from __future__ import annotations

import numpy as np
import torch
from scipy.stats import spearmanr

from torchrl_ebm.devices import module_device
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.modules.hilbert import HilbertEncoder
from torchrl_ebm.tasks import OGBenchTask, get_task

__all__ = ["descent_ends", "latent_descent", "latent_maze_distance_correlation", "latent_profile", "latent_shortcuts",
           "task_cells", "task_start_xys"]


def _read_task_infos(task: OGBenchTask | str, read) -> list:
    """``read(env.unwrapped, info)`` for each of the task's 5 evaluation tasks (OGBench's ``task_infos``)."""
    env = get_task(task).make_gym_env()
    try:
        return [read(env.unwrapped, info) for info in env.unwrapped.task_infos]
    finally:
        env.close()


def task_cells(task: OGBenchTask | str) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """``(start cell, goal cell)`` of the task's 5 evaluation tasks."""
    return _read_task_infos(task, lambda _, info: (tuple(map(int, info["init_ij"])), tuple(map(int, info["goal_ij"]))))


def task_start_xys(task: OGBenchTask | str) -> list[tuple[float, float]]:
    """Centres of the start cells of the task's 5 evaluation tasks."""
    return _read_task_infos(task, lambda base, info: tuple(map(float, base.ij_to_xy(info["init_ij"]))))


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


def descent_ends(latent: np.ndarray, maze: np.ndarray, radius: int = 1) -> np.ndarray:
    """Where greedy descent of the latent distance to each goal ends, on the graph of maze cells.

    From cell ``c`` toward goal ``g``, one step moves to the cell ``n`` within ``radius`` BFS hops of ``c`` with
    the smallest ``latent[n, g]``, if that is strictly smaller than ``latent[c, g]``; otherwise descent stops at
    ``c``. The latent distance falls at every step, so every descent stops, within ``C`` steps.

    Args:
        latent: ``[C, C]`` latent distances between the cells.
        maze: ``[C, C]`` BFS hops between the cells (negative: unreachable).
        radius: how many hops one step may cover (1: a neighbouring cell).

    Returns:
        ``[C goals, C starts]``: the index of the cell where the descent from each start toward each goal ends
        (the goal itself where it reaches it).

    Examples:
        >>> maze = np.abs(np.subtract.outer(np.arange(4), np.arange(4)))  # a corridor 0 - 1 - 2 - 3
        >>> latent = maze.astype(float); latent[0, 3] = latent[3, 0] = 1.5  # cell 0 looks closer to 3 than 1 does
        >>> descent_ends(latent, maze)[3].tolist()  # toward goal 3: stuck at 0, from 1 and 2 it arrives
        [0, 3, 3, 3]
        >>> descent_ends(latent, maze, radius=2)[3].tolist()
        [3, 3, 3, 3]
    """
    latent, maze = np.asarray(latent, dtype=np.float64), np.asarray(maze)
    count = latent.shape[0]
    near = (maze >= 1) & (maze <= int(radius))  # [C, C]: n within reach of c
    # cand[g, c, n] = latent[n, g] where n is within reach of c
    cand = np.where(near[None, :, :], latent.T[:, None, :], np.inf)
    best = cand.argmin(-1)  # [G, C]
    best_value = np.take_along_axis(cand, best[..., None], -1)[..., 0]
    here = latent.T  # [G, C]: latent[c, g]
    succ = np.where(best_value < here, best, np.arange(count)[None, :])
    succ[np.arange(count), np.arange(count)] = np.arange(count)  # a goal is where its descent ends
    for _ in range(max(1, int(np.ceil(np.log2(max(count, 2)))) + 1)):  # pointer doubling: 2^k steps each round
        succ = np.take_along_axis(succ, succ, -1)
    return succ


@torch.no_grad()
def latent_descent(encoder: HilbertEncoder, observations: torch.Tensor, task: OGBenchTask | str, *,
                   radius: int = 1, top: int = 10, goal: tuple[int, int] | None = None) -> dict:
    """How often greedy descent of the latent distance to a goal, cell by cell, reaches the goal: where a local
    latent planner stalls.

    A planner that steps toward the nearby state closest to the goal in latent space (the energy model's one-step
    target, HILP's skill toward ``phi(g) - phi(s)``) follows this descent; a cell where no neighbour is closer to
    the goal than the cell itself is a latent dead end, and from every start that descends into it such a planner
    stops short. A temporal-distance encoder at its fixed point has no dead end but the goal (every cell has a
    neighbour one step closer); a search over the whole space (HILP-Plan's midpoints) does not need that.
    Cells as in :func:`latent_shortcuts` (each free cell's dataset observation nearest its centre; member 0).

    Args:
        encoder: the Hilbert encoder.
        observations: ``[N, ob]`` dataset observations (xy in the first two dims).
        task: gives the maze and its five evaluation tasks.

    Keyword Args:
        radius: hops one descent step may cover (:func:`descent_ends`).
        top: how many of the worst goals to list.
        goal: a goal cell ``(i, j)``: also return, under ``"toward"``, where each cell's descent toward it ends
            (``{"goal", "cells": [[i, j], ...], "ends": [[i, j], ...]}``; for a figure).

    Returns:
        ``{"radius", "reach": fraction of (start, goal) cell pairs whose descent reaches the goal, "maze_distance":
        [d, ...], "reach_by_distance": [...] (per BFS distance), "dead_ends_per_goal": mean number of cells other
        than the goal where descent toward it stops, "worst_goals": [{"cell", "reach", "dead_ends": [...]}], "tasks":
        [{"task", "start", "goal", "reached", "stops_at", "stops_hops_from_goal"} | None per evaluation task],
        "num_cells"}``.
    """
    cells, latent, maze = _cell_pairs(encoder, observations, task, "latent_descent")
    count = len(cells)
    ends = descent_ends(latent, maze, radius)  # [G, S]
    valid = maze.T > 0  # [G, S]: distinct, connected pairs
    reached = (ends == np.arange(count)[:, None]) & valid
    hops = maze.T[valid]
    distances = np.unique(hops)
    by_distance = [float(reached[valid][hops == d].mean()) for d in distances]
    stopped = np.zeros((count, count), dtype=bool)  # [G, cell]: descent toward g stops at cell (not g)
    stopped[np.repeat(np.arange(count), count), ends.reshape(-1)] = True
    stopped[np.arange(count), np.arange(count)] = False
    per_goal = reached.sum(1) / np.maximum(valid.sum(1), 1)
    worst = np.argsort(per_goal, kind="stable")[: int(top)]
    index = {cell: k for k, cell in enumerate(cells)}
    tasks = []
    for t, (start, target) in enumerate(task_cells(task), start=1):
        if start not in index or target not in index:
            tasks.append(None)
            continue
        end = int(ends[index[target], index[start]])
        tasks.append({"task": t, "start": list(start), "goal": list(target), "reached": end == index[target],
                      "stops_at": list(cells[end]), "stops_hops_from_goal": int(maze[end, index[target]])})
    out = {}
    if goal is not None:
        goal = tuple(map(int, goal))
        if goal not in index:
            raise OGBenchInputError(f"latent_descent: goal cell {goal} is not a free cell with a dataset observation "
                                    f"of {get_task(task).name}'s maze")
        out["toward"] = {"goal": list(goal), "cells": [list(c) for c in cells],
                         "ends": [list(cells[e]) for e in ends[index[goal]]]}
    return {**out, "radius": int(radius), "reach": float(reached.sum() / max(valid.sum(), 1)),
            "maze_distance": [int(d) for d in distances], "reach_by_distance": by_distance,
            "dead_ends_per_goal": float(stopped.sum(1).mean()),
            "worst_goals": [{"cell": list(cells[g]), "reach": float(per_goal[g]),
                             "dead_ends": [list(cells[c]) for c in np.flatnonzero(stopped[g])]} for g in worst],
            "tasks": tasks, "num_cells": count}
