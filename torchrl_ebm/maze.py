"""Maze geometry and the BFS oracle of OGBench's locomaze, precomputed per maze.

OGBench's data collection asks ``get_oracle_subgoal(xy, goal_xy)`` at every step, which runs a
BFS over the maze each time. The BFS depends only on the goal *cell*, so :class:`MazeLayout`
runs it once per cell and answers the same question with two table look-ups.
"""
from __future__ import annotations

import math
from collections import deque
from functools import cached_property, lru_cache

import numpy as np

__all__ = ["MazeLayout", "maze_layout"]

# OGBench scans the neighbours in this order (up, left, down, right) and keeps the first
# strictly-better one, so ties resolve to the earliest direction in this list.
_NEIGHBOURS = ((-1, 0), (0, -1), (1, 0), (0, 1))


class MazeLayout:
    """A locomaze grid: free cells, vertex cells, cell <-> xy maps, BFS distances and oracle.

    Args:
        maze_map: ``[H, W]`` int array, 1 = wall, 0 = free (``env.unwrapped.maze_map``).

    Keyword Args:
        maze_unit: cell size (OGBench: 4.0).
        offset: x offset of cell (0, 0): its centre is at ``x = -offset`` (OGBench: 4.0).
        offset_y: the same along y (default: ``offset``).
        y_sign: ``+1`` if y grows with the row index ``i`` (OGBench), ``-1`` if it shrinks
            (gymnasium-robotics, whose row 0 is the top of the maze): the centre of cell
            ``(i, j)`` is ``(j u - offset, y_sign (i u - offset_y))``.

    Examples:
        >>> layout = maze_layout("medium")
        >>> layout.ij_to_xy((1, 1))
        (0.0, 0.0)
        >>> layout.cell_distance((1, 1), (6, 6))
        10
    """

    def __init__(self, maze_map: np.ndarray, *, maze_unit: float = 4.0, offset: float = 4.0,
                 offset_y: float | None = None, y_sign: int = 1):
        self.maze_map = np.asarray(maze_map, dtype=np.int64)
        self.maze_unit = float(maze_unit)
        self.offset = float(offset)
        self.offset_y = self.offset if offset_y is None else float(offset_y)
        if y_sign not in (1, -1):
            raise ValueError(f"y_sign must be +1 or -1, got {y_sign}")
        self.y_sign = int(y_sign)
        self.height, self.width = self.maze_map.shape

    # --- geometry -----------------------------------------------------------------
    def ij_to_xy(self, ij) -> tuple[float, float]:
        i, j = ij
        return (j * self.maze_unit - self.offset, self.y_sign * (i * self.maze_unit - self.offset_y))

    def xy_to_ij(self, xy) -> tuple[int, int]:
        """Same arithmetic as OGBench's ``xy_to_ij`` (``int`` truncates towards zero); with
        ``y_sign = -1`` the row is read from ``-y``."""
        y = xy[1] if self.y_sign == 1 else -xy[1]
        i = int((y + self.offset_y + 0.5 * self.maze_unit) / self.maze_unit)
        j = int((xy[0] + self.offset + 0.5 * self.maze_unit) / self.maze_unit)
        return i, j

    def xy_to_ij_array(self, xy: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`xy_to_ij`: ``[..., 2]`` xy -> ``[..., 2]`` int (i, j)."""
        xy = np.asarray(xy, dtype=np.float64)
        j = np.trunc((xy[..., 0] + self.offset + 0.5 * self.maze_unit) / self.maze_unit)
        i = np.trunc((self.y_sign * xy[..., 1] + self.offset_y + 0.5 * self.maze_unit) / self.maze_unit)
        return np.stack([i, j], -1).astype(np.int64)

    @cached_property
    def free_cells(self) -> list[tuple[int, int]]:
        """All free cells in row-major order (OGBench's ``all_cells``)."""
        return [(i, j) for i in range(self.height) for j in range(self.width) if self.maze_map[i, j] == 0]

    @cached_property
    def vertex_cells(self) -> list[tuple[int, int]]:
        """Free cells that are not straight corridor cells (OGBench's goal cells)."""
        m = self.maze_map
        cells = []
        for i, j in self.free_cells:
            vertical_corridor = m[i - 1, j] == 0 and m[i + 1, j] == 0 and m[i, j - 1] == 1 and m[i, j + 1] == 1
            horizontal_corridor = m[i, j - 1] == 0 and m[i, j + 1] == 0 and m[i - 1, j] == 1 and m[i + 1, j] == 1
            if not (vertical_corridor or horizontal_corridor):
                cells.append((i, j))
        return cells

    # --- BFS ----------------------------------------------------------------------
    def bfs(self, source_ij) -> np.ndarray:
        """Hop distances from ``source_ij`` over free cells (4-neighbourhood); -1 where unreachable.

        Identical to the BFS inside OGBench's ``get_oracle_subgoal`` (the source itself gets 0
        even when it is a wall cell).
        """
        dist = np.full(self.maze_map.shape, -1, dtype=np.int64)
        dist[source_ij] = 0
        queue = deque([tuple(source_ij)])
        while queue:
            i, j = queue.popleft()
            for di, dj in _NEIGHBOURS:
                ni, nj = i + di, j + dj
                if 0 <= ni < self.height and 0 <= nj < self.width and self.maze_map[ni, nj] == 0 and dist[ni, nj] == -1:
                    dist[ni, nj] = dist[i, j] + 1
                    queue.append((ni, nj))
        return dist

    @cached_property
    def distance_table(self) -> np.ndarray:
        """``[H, W, H, W]``: ``table[gi, gj, i, j]`` = BFS hops from goal cell (gi, gj) to (i, j)."""
        table = np.empty((self.height, self.width, self.height, self.width), dtype=np.int64)
        for gi in range(self.height):
            for gj in range(self.width):
                table[gi, gj] = self.bfs((gi, gj))
        return table

    def cell_distance(self, a_ij, b_ij) -> int:
        """Shortest-path hops between two cells (-1 if unreachable)."""
        return int(self.distance_table[b_ij[0], b_ij[1], a_ij[0], a_ij[1]])

    @cached_property
    def subgoal_table(self) -> np.ndarray:
        """``[H, W, H, W, 2]``: the oracle's next cell from (i, j) towards goal cell (gi, gj).

        Reproduces ``get_oracle_subgoal``: among the free in-bounds neighbours of the start
        cell, take the one with the lowest BFS value strictly below the current best
        (starting from the start cell's own value), scanning up, left, down, right.
        """
        h, w = self.height, self.width
        table = np.empty((h, w, h, w, 2), dtype=np.int64)
        for gi in range(h):
            for gj in range(w):
                dist = self.distance_table[gi, gj]
                for i in range(h):
                    for j in range(w):
                        best = (i, j)
                        for di, dj in _NEIGHBOURS:
                            ni, nj = i + di, j + dj
                            if 0 <= ni < h and 0 <= nj < w and self.maze_map[ni, nj] == 0 and dist[ni, nj] < dist[best]:
                                best = (ni, nj)
                        table[gi, gj, i, j] = best
        return table

    @cached_property
    def _subgoal_xy_table(self) -> np.ndarray:
        ij = self.subgoal_table
        xy = np.empty(ij.shape, dtype=np.float64)
        xy[..., 0] = ij[..., 1] * self.maze_unit - self.offset
        xy[..., 1] = self.y_sign * (ij[..., 0] * self.maze_unit - self.offset_y)
        return xy

    def oracle_subgoal(self, xy, goal_xy) -> tuple[float, float]:
        """Centre xy of the oracle's next cell from ``xy`` towards ``goal_xy`` (O(1))."""
        i, j = self.xy_to_ij(xy)
        gi, gj = self.xy_to_ij(goal_xy)
        sub = self._subgoal_xy_table[gi, gj, i, j]
        return float(sub[0]), float(sub[1])

    def oracle_direction(self, xy, goal_xy) -> tuple[float, float]:
        """Unit direction from ``xy`` to the oracle subgoal, ``d / (||d|| + 1e-6)`` as OGBench."""
        sx, sy = self.oracle_subgoal(xy, goal_xy)
        dx, dy = sx - xy[0], sy - xy[1]
        norm = math.hypot(dx, dy) + 1e-6
        return dx / norm, dy / norm

    def maze_distance_xy(self, xy: np.ndarray, xy_ref) -> np.ndarray:
        """BFS hop distance from the cell of ``xy_ref`` to the cells of ``xy`` (``[N, 2]`` -> ``[N]``)."""
        ij = self.xy_to_ij_array(xy)
        ij[..., 0] = ij[..., 0].clip(0, self.height - 1)
        ij[..., 1] = ij[..., 1].clip(0, self.width - 1)
        ri, rj = self.xy_to_ij(xy_ref)
        return self.distance_table[ri, rj][ij[..., 0], ij[..., 1]]


@lru_cache(maxsize=None)
def maze_layout(maze: str) -> MazeLayout:
    """The :class:`MazeLayout` of OGBench's ``medium`` / ``large`` / ``giant`` maze.

    The map is read from OGBench's own environment class, so it never drifts from the env.
    """
    import gymnasium

    import ogbench  # noqa: F401  (registers the locomaze envs)

    from torchrl_ebm.errors import OGBenchInputError
    from torchrl_ebm.tasks import MAZES

    if maze not in MAZES:
        raise OGBenchInputError(f"unknown maze {maze!r}: expected one of {MAZES}")
    from torchrl_ebm.tasks import _maze_xml_files_removed

    with _maze_xml_files_removed():  # (OGBench leaks a descriptor and a file per env)
        env = gymnasium.make(f"pointmaze-{maze}-v0")
    try:
        base = env.unwrapped
        return MazeLayout(base.maze_map, maze_unit=base._maze_unit, offset=base._offset_x, offset_y=base._offset_y)
    finally:
        env.close()
