import gymnasium
import numpy as np
import ogbench  # noqa: F401
import pytest

from torchrl_ebm import OGBenchInputError
from torchrl_ebm.maze import maze_layout


@pytest.mark.parametrize("maze", ["medium", "large", "giant"])
def test_oracle_table_equals_ogbench_bfs(maze):
    """The precomputed oracle answers exactly what OGBench's per-step BFS answers."""
    env = gymnasium.make(f"pointmaze-{maze}-v0")
    base = env.unwrapped
    layout = maze_layout(maze)
    rng = np.random.default_rng(0)
    free = layout.free_cells
    for _ in range(300):
        start = np.array(layout.ij_to_xy(free[rng.integers(len(free))])) + rng.uniform(-2, 2, 2)
        goal = np.array(layout.ij_to_xy(free[rng.integers(len(free))])) + rng.uniform(-1, 1, 2)
        expected, bfs_map = base.get_oracle_subgoal(start, goal)
        np.testing.assert_array_equal(np.array(layout.oracle_subgoal(start, goal)), expected)
        gi, gj = base.xy_to_ij(goal)
        np.testing.assert_array_equal(layout.distance_table[gi, gj], bfs_map)
        assert layout.xy_to_ij(start) == base.xy_to_ij(start)
    env.close()


def test_medium_geometry_and_distances():
    layout = maze_layout("medium")
    assert layout.ij_to_xy((6, 6)) == (20.0, 20.0)
    assert layout.xy_to_ij((20.4, 19.2)) == (6, 6)
    # Straight corridor cells are excluded from goal (vertex) cells, nothing else.
    assert set(layout.vertex_cells) < set(layout.free_cells)
    m = layout.maze_map
    for i, j in set(layout.free_cells) - set(layout.vertex_cells):
        assert (m[i - 1, j] == m[i + 1, j] == 0 and m[i, j - 1] == m[i, j + 1] == 1) or (
            m[i, j - 1] == m[i, j + 1] == 0 and m[i - 1, j] == m[i + 1, j] == 1
        )
    assert layout.cell_distance((1, 1), (1, 1)) == 0
    assert layout.cell_distance((1, 1), (1, 2)) == 1
    d = layout.maze_distance_xy(np.array([[0.0, 0.0], [4.0, 0.0], [20.0, 20.0]]), (0.0, 0.0))
    np.testing.assert_array_equal(d, [0, 1, 10])  # (1,1)-(2,1)-(2,2)-(3,2)-(3,3)-(3,4)-(4,4)-(4,5)-(4,6)-(5,6)-(6,6)


def test_unknown_maze():
    with pytest.raises(OGBenchInputError, match="maze"):
        maze_layout("tiny")
