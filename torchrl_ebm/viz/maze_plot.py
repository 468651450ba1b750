"""Drawing the maze: walls as grey squares in xy coordinates."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
from matplotlib.patches import Rectangle  # noqa: E402

from torchrl_ebm.maze import MazeLayout  # noqa: E402

__all__ = ["draw_maze"]


def draw_maze(ax, layout: MazeLayout, *, color: str = "0.55") -> None:
    """Walls of ``layout`` on ``ax`` (equal aspect, limits at the outer walls' centres)."""
    u = layout.maze_unit
    for i in range(layout.height):
        for j in range(layout.width):
            if layout.maze_map[i, j] == 1:
                x, y = layout.ij_to_xy((i, j))
                ax.add_patch(Rectangle((x - u / 2, y - u / 2), u, u, facecolor=color, edgecolor="none", zorder=0))
    x0, y0 = layout.ij_to_xy((0, 0))
    x1, y1 = layout.ij_to_xy((layout.height - 1, layout.width - 1))
    ax.set_xlim(min(x0, x1) - u / 2, max(x0, x1) + u / 2)
    ax.set_ylim(min(y0, y1) - u / 2, max(y0, y1) + u / 2)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
