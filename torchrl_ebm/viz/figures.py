"""The run figures: energy landscape, latent plan, latent-distance map, learning curves, evaluation rollouts."""
from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402
from torch.nn.utils import parametrize  # noqa: E402

from torchrl_ebm.maze import MazeLayout  # noqa: E402
from torchrl_ebm.viz.maze_plot import draw_maze  # noqa: E402

__all__ = ["plot_energy_landscape", "plot_latent_plan", "plot_latent_descent", "plot_latent_distance_map", "plot_latent_profile",
           "plot_learning_curves", "plot_rollouts", "plot_dataset_coverage", "save_figure"]


def save_figure(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


@torch.no_grad()
def plot_energy_landscape(energy, encoder, observations: torch.Tensor, current: torch.Tensor, goal: torch.Tensor,
                          layout: MazeLayout, *, title: str = ""):
    """Dataset states at their xy, coloured by energy relative to the current latent z_t (paper Fig. 2).

    Left: the composed energy ``E(z_t, phi(s)) + E(phi(s), z_goal)``; right: the one-step
    ``E(z_t, phi(s))``. The 5 lowest states are circled; the current state (star) and the goal
    (cross) are marked.

    Args:
        observations: ``[N, ob]`` dataset observations (xy first).
        current: ``[ob]`` current observation.
        goal: ``[ob]`` goal observation.
    """
    z = encoder.encode(observations)
    z_t = encoder.encode(current[None]).expand_as(z)
    z_g = encoder.encode(goal[None]).expand_as(z)
    with parametrize.cached():
        composed = (energy(z_t, z) + energy(z, z_g)).cpu().numpy()
        one_step = energy(z_t, z).cpu().numpy()
    xy = observations[:, :2].cpu().numpy()
    fig, axes = plt.subplots(1, 2, figsize=(12.5, 5.2), layout="constrained")
    for ax, values, name in ((axes[0], composed, "composed  E(z_t, z) + E(z, z_goal)"),
                             (axes[1], one_step, "one-step  E(z_t, z)")):
        draw_maze(ax, layout)
        sc = ax.scatter(xy[:, 0], xy[:, 1], c=values, s=4, cmap="viridis", zorder=1)
        low = np.argsort(values)[:5]
        ax.scatter(xy[low, 0], xy[low, 1], s=90, facecolors="none", edgecolors="red", linewidths=1.8, zorder=3,
                   label="5 lowest")
        ax.scatter(*current[:2].cpu().numpy(), marker="*", s=260, c="white", edgecolors="black", zorder=4,
                   label="current state")
        ax.scatter(*goal[:2].cpu().numpy(), marker="X", s=180, c="orange", edgecolors="black", zorder=4,
                   label="goal")
        fig.colorbar(sc, ax=ax, fraction=0.046, pad=0.04, label="energy")
        ax.set_title(name)
        ax.legend(loc="lower right", fontsize=7)
    if title:
        fig.suptitle(title)
    return fig


@torch.no_grad()
def plot_latent_plan(planner, observations: torch.Tensor, start: torch.Tensor, goal: torch.Tensor,
                     layout: MazeLayout, *, n: int = 60, beta: float = 1.0, title: str = ""):
    """Nearest dataset state of every beta-step latent waypoint from start to goal, over the maze."""
    encoder = planner.planner.encoder
    z = encoder.encode(observations)
    plan = planner.plan(encoder.encode(start[None]), encoder.encode(goal[None]), n, beta)[:, 0]  # [n+1, d]
    nearest = torch.cdist(plan, z).argmin(-1)
    xy = observations[nearest, :2].cpu().numpy()
    fig, ax = plt.subplots(figsize=(6.2, 5.2))
    draw_maze(ax, layout)
    ax.scatter(observations[:, 0].cpu(), observations[:, 1].cpu(), s=1, c="0.85", zorder=1)
    sc = ax.scatter(xy[:, 0], xy[:, 1], c=np.arange(len(xy)), cmap="plasma", s=22, zorder=3)
    ax.plot(xy[:, 0], xy[:, 1], c="0.3", lw=0.8, zorder=2)
    ax.scatter(*start[:2].cpu().numpy(), marker="*", s=260, c="white", edgecolors="black", zorder=4, label="start")
    ax.scatter(*goal[:2].cpu().numpy(), marker="X", s=180, c="orange", edgecolors="black", zorder=4, label="goal")
    fig.colorbar(sc, ax=ax, fraction=0.046, pad=0.04, label="waypoint index")
    ax.legend(loc="lower right", fontsize=7)
    ax.set_title(title or f"latent plan: {n} waypoints, beta = {beta:.2f}")
    return fig


@torch.no_grad()
def plot_latent_distance_map(encoder, observations: torch.Tensor, reference: torch.Tensor, layout: MazeLayout,
                             *, title: str = ""):
    """Latent distance ``||phi(s) - phi(s0)||`` next to the BFS maze distance from s0 (paper Fig. 5)."""
    z = encoder.encode(observations)
    z0 = encoder.encode(reference[None])
    latent = (z - z0).norm(dim=-1).cpu().numpy()
    xy = observations[:, :2].cpu().numpy()
    maze = layout.maze_distance_xy(xy, reference[:2].cpu().numpy()).astype(float)
    rho = spearmanr(latent, maze).statistic
    fig, axes = plt.subplots(1, 2, figsize=(12.5, 5.2), layout="constrained")
    for ax, values, name, label in ((axes[0], latent, "latent distance ||phi(s) - phi(s0)||", "latent distance"),
                                    (axes[1], maze, "BFS maze distance (cells)", "cells")):
        draw_maze(ax, layout)
        sc = ax.scatter(xy[:, 0], xy[:, 1], c=values, s=4, cmap="magma", zorder=1)
        ax.scatter(*reference[:2].cpu().numpy(), marker="*", s=260, c="cyan", edgecolors="black", zorder=3,
                   label="s0")
        fig.colorbar(sc, ax=ax, fraction=0.046, pad=0.04, label=label)
        ax.set_title(name)
        ax.legend(loc="lower right", fontsize=7)
    fig.suptitle(title or f"Spearman correlation {rho:.3f}")
    return fig


def plot_latent_descent(descent: dict, layout: MazeLayout, *, title: str = ""):
    """Where greedy latent descent toward one goal stalls: each free cell green if its descent reaches the goal,
    red if it stops short; the dead ends where descents stop are crossed, the goal starred.

    ``descent``: :func:`~torchrl_ebm.evaluation.latent_descent`'s output with its ``toward`` entry (its ``goal=``).
    """
    from matplotlib.patches import Rectangle

    toward = descent["toward"]
    goal, u = tuple(toward["goal"]), layout.maze_unit
    fig, ax = plt.subplots(figsize=(7.5, 5.6), layout="constrained")
    draw_maze(ax, layout)
    dead = set()
    for cell, end in zip(toward["cells"], toward["ends"]):
        x, y = layout.ij_to_xy(cell)
        ok = tuple(end) == goal
        ax.add_patch(Rectangle((x - u / 2, y - u / 2), u, u, facecolor="tab:green" if ok else "tab:red",
                               alpha=0.35, edgecolor="none", zorder=1))
        if not ok:
            dead.add(tuple(end))
    for cell in sorted(dead):
        ax.scatter(*layout.ij_to_xy(cell), marker="X", s=120, c="black", zorder=3)
    ax.scatter(*layout.ij_to_xy(goal), marker="*", s=300, c="gold", edgecolors="black", zorder=4, label="goal")
    reach = np.mean([tuple(e) == goal for c, e in zip(toward["cells"], toward["ends"]) if tuple(c) != goal])
    ax.scatter([], [], marker="X", c="black", label="dead end (descent stops)")
    ax.legend(loc="lower right", fontsize=7)
    ax.set_title(title or f"greedy latent descent toward {goal}: {100 * reach:.0f}% of cells arrive (green); "
                          f"all goals: {100 * descent['reach']:.0f}%", fontsize=9)
    return fig


def plot_latent_profile(profiles: dict[str, dict], *, discount: float | None = None, title: str = ""):
    """Median latent distance (with its interquartile band) against the maze distance, one line per profile.

    ``profiles`` maps a label to :func:`~torchrl_ebm.evaluation.latent_profile`'s output. With ``discount``, the
    bound ``1 / (1 - gamma)`` of a discounted Hilbert value is drawn too: a profile bending towards it is the
    discount's saturation; one that goes flat below it no longer orders far cells."""
    fig, ax = plt.subplots(figsize=(7.5, 4.8), layout="constrained")
    for label, prof in profiles.items():
        d = np.asarray(prof["maze_distance"], dtype=float)
        line, = ax.plot(d, prof["median"], marker="o", ms=2.5, lw=1.4, label=label)
        ax.fill_between(d, prof["q25"], prof["q75"], color=line.get_color(), alpha=0.18, lw=0)
    if discount is not None and discount < 1:
        ax.axhline(1.0 / (1.0 - discount), color="0.4", ls="--", lw=1, label=f"1 / (1 - gamma), gamma = {discount:g}")
    ax.set_xlabel("BFS maze distance between cell centres (cells)")
    ax.set_ylabel("latent distance ||phi(a) - phi(b)||")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title or "latent distance by maze distance (median, quartiles)")
    return fig


def _read_scalar(path: Path) -> tuple[np.ndarray, np.ndarray]:
    steps = {}
    with open(path) as f:
        for row in csv.reader(f):
            if len(row) >= 2:
                steps[int(float(row[0]))] = float(row[1])  # a resumed run may repeat steps: keep the last
    keys = sorted(steps)
    return np.array(keys), np.array([steps[k] for k in keys])


def plot_learning_curves(scalars_dir: str | Path, names: list[str], *, title: str = ""):
    """Curves of torchrl CSV-logger scalars (``<run>/logs/scalars``); ``val/<name>`` overlaid when present."""
    scalars_dir = Path(scalars_dir)
    names = [n for n in names if (scalars_dir / f"{n}.csv").exists()]
    cols = min(3, max(1, len(names)))
    rows = max(1, -(-len(names) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.4 * cols, 3.2 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names):
        x, y = _read_scalar(scalars_dir / f"{name}.csv")
        ax.plot(x, y, label="train")
        val = scalars_dir / "val" / f"{name}.csv"
        if val.exists():
            vx, vy = _read_scalar(val)
            ax.plot(vx, vy, "o-", ms=3, label="validation")
            ax.legend(fontsize=7)
        ax.set_title(name)
        ax.set_xlabel("gradient step")
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_rollouts(paths: dict, layout: MazeLayout, *, title: str = ""):
    """The recorded evaluation episodes of each task over the maze (``evaluate_goal_policy(record_paths=m)``'s
    ``"paths"``): each episode's xy path, green when it succeeded and red when it did not, its start (circle)
    and the goal (star); the panel title gives the recorded episodes' success count. Where a policy fails
    (a wall it pushes into, a corridor it never enters, an ant that turns over and stops) shows at a glance.
    """
    names = list(paths)
    if not names:
        raise ValueError("plot_rollouts needs the paths of at least one task")
    cols = min(5, len(names))
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.4 * rows), layout="constrained", squeeze=False)
    for ax in axes.flat[len(names):]:
        ax.set_visible(False)
    for ax, name in zip(axes.flat, names):
        rec = paths[name]
        xy, goal, success = np.asarray(rec["xy"]), np.asarray(rec["goal"]), np.asarray(rec["success"], dtype=bool)
        draw_maze(ax, layout)
        for path, ok in zip(xy, success):
            path = path[~np.isnan(path).any(-1)]
            ax.plot(path[:, 0], path[:, 1], c="tab:green" if ok else "tab:red", lw=0.9, alpha=0.75, zorder=2)
            ax.scatter(*path[0], marker="o", s=18, c="white", edgecolors="black", linewidths=0.6, zorder=3)
        for g in np.unique(goal, axis=0):
            ax.scatter(*g, marker="*", s=120, c="gold", edgecolors="black", linewidths=0.6, zorder=4)
        ax.set_title(f"{name}: {int(success.sum())}/{len(success)} reached", fontsize=9)
        ax.set_xlabel("")
        ax.set_ylabel("")
    fig.suptitle(title or "evaluation episodes (green: reached the goal; red: did not)")
    return fig


def plot_dataset_coverage(xy: np.ndarray, terminals: np.ndarray, layout: MazeLayout, *, episodes: int = 6,
                          seed: int = 0, title: str = ""):
    """Where a dataset's states lie in the maze: the density of every state's xy (log scale, one bin per
    quarter of a maze cell) and, beside it, ``episodes`` whole episodes drawn at random (start: circle).
    Navigate data shows the commanded-goal corridors, stitch data its short 4-cell pieces, explore data
    the noisy wandering; a region the data never visits (so no agent can learn it) shows as a hole.

    Args:
        xy: ``[R, 2]`` the dataset rows' positions (an OGBench file's ``observations[:, :2]``).
        terminals: ``[R]`` the file's ``terminals`` (1 on each episode's last row).
        layout: the task's maze.
    """
    xy, terminals = np.asarray(xy, dtype=np.float64), np.asarray(terminals, dtype=bool)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) != len(terminals) or not len(xy):
        raise ValueError(f"plot_dataset_coverage needs xy [R, 2] and terminals [R] with R > 0; got {xy.shape} "
                         f"and {terminals.shape}")
    ends = np.flatnonzero(terminals)
    starts = np.concatenate([[0], ends[:-1] + 1])
    fig, (ax_d, ax_e) = plt.subplots(1, 2, figsize=(11, 4.6), layout="constrained")
    draw_maze(ax_d, layout)
    u = layout.maze_unit
    (x0, x1), (y0, y1) = ax_d.get_xlim(), ax_d.get_ylim()
    bins = [np.arange(x0, x1 + u / 4, u / 4), np.arange(y0, y1 + u / 4, u / 4)]
    counts, xe, ye = np.histogram2d(xy[:, 0], xy[:, 1], bins=bins)
    shown = np.ma.masked_equal(counts.T, 0)
    mesh = ax_d.pcolormesh(xe, ye, np.ma.log10(shown), cmap="viridis", zorder=1)
    fig.colorbar(mesh, ax=ax_d, label="log10 states per bin")
    cx, cy = np.meshgrid((xe[:-1] + xe[1:]) / 2, (ye[:-1] + ye[1:]) / 2, indexing="ij")
    ij = layout.xy_to_ij_array(np.stack([cx, cy], -1))
    inside = (ij[..., 0] >= 0) & (ij[..., 0] < layout.height) & (ij[..., 1] >= 0) & (ij[..., 1] < layout.width)
    free = inside & (layout.maze_map[ij[..., 0].clip(0, layout.height - 1), ij[..., 1].clip(0, layout.width - 1)] == 0)
    ax_d.set_title(f"{len(xy):,} states, {len(ends):,} episodes; {100 * (counts[free] > 0).mean():.0f}% of the "
                   "free-space bins visited", fontsize=9)
    draw_maze(ax_e, layout)
    pick = np.random.default_rng(seed).choice(len(ends), size=min(episodes, len(ends)), replace=False)
    for k, e in enumerate(pick):
        path = xy[starts[e]:ends[e] + 1]
        ax_e.plot(path[:, 0], path[:, 1], lw=0.9, c=plt.cm.tab10(k % 10), zorder=2)
        ax_e.scatter(*path[0], marker="o", s=22, c="white", edgecolors=plt.cm.tab10(k % 10), linewidths=1.0, zorder=3)
    lengths = np.unique(ends - starts + 1)
    ax_e.set_title(f"{len(pick)} episodes drawn at random"
                   + (f" ({lengths[0]} rows each)" if len(lengths) == 1 else ""), fontsize=9)
    fig.suptitle(title or "dataset coverage")
    return fig
