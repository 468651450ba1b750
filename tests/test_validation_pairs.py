"""The committed validation pairs: reproducible from their seed, at the evaluation tasks' distances, never an
evaluation task, and usable as evaluation tasks."""
import json

import pytest
import torch
from tensordict.nn import TensorDictModule

from torchrl_ebm.evaluation import draw_validation_pairs, evaluate_goal_policy, evaluation_cell_pairs, validation_pairs
from torchrl_ebm.evaluation.validation import VALIDATION_FILE
from torchrl_ebm.maze import maze_layout
from torchrl_ebm.tasks import MAZES


@pytest.mark.parametrize("maze", MAZES)
def test_the_committed_pairs_are_the_seeded_draw(maze):
    table = json.loads(VALIDATION_FILE.read_text())
    pairs = validation_pairs(maze)
    assert pairs == draw_validation_pairs(maze, pairs_per_task=table["pairs_per_task"], seed=table["seed"])
    layout, evals = maze_layout(maze), evaluation_cell_pairs(maze)
    assert len(pairs) == 2 * len(evals) and len({(tuple(p["init_ij"]), tuple(p["goal_ij"])) for p in pairs}) == len(pairs)
    for p in pairs:
        a, b = tuple(p["init_ij"]), tuple(p["goal_ij"])
        assert (a, b) not in evals and (b, a) not in evals and layout.cell_distance(a, b) == p["cells"]
        k = int(p["like"][4:]) - 1
        assert abs(p["cells"] - layout.cell_distance(*evals[k])) <= 1  # as far apart as the task it copies


def test_pairs_are_evaluated_as_tasks():
    zero = TensorDictModule(lambda obs, goal: torch.zeros_like(obs), in_keys=["observation", "goal"], out_keys=["action"])
    out = evaluate_goal_policy(zero, "pointmaze-medium-navigate", episodes_per_task=1, max_episode_steps=3,
                               pairs=validation_pairs("medium")[:2], progress=False)
    assert set(out["per_task"]) == {"pair1", "pair2"} and out["overall"] == 0.0  # standing still reaches nothing
    with pytest.raises(Exception, match="either init_ij"):
        evaluate_goal_policy(zero, "pointmaze-medium-navigate", episodes_per_task=1, init_ij=[1, 1], goal_ij=[1, 2],
                             pairs=[([1, 1], [1, 2])], progress=False)
