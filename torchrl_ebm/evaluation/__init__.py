"""Evaluation: OGBench rollouts with success rates, representation quality, result files."""
from torchrl_ebm.evaluation.basin import basin_statistics
from torchrl_ebm.evaluation.goal_pose import GoalPose, with_goal_pose
from torchrl_ebm.evaluation.representation import (
    descent_ends,
    latent_descent,
    latent_maze_distance_correlation,
    latent_profile,
    latent_shortcuts,
    task_cells,
    task_start_xys,
)
from torchrl_ebm.evaluation.rollout import evaluate_goal_policy
from torchrl_ebm.evaluation.validation import draw_validation_pairs, evaluation_cell_pairs, validation_pairs

__all__ = ["basin_statistics", "evaluate_goal_policy", "validation_pairs", "draw_validation_pairs",
           "evaluation_cell_pairs", "latent_maze_distance_correlation", "task_start_xys", "GoalPose", "with_goal_pose",
           "latent_profile", "latent_shortcuts", "latent_descent", "descent_ends", "task_cells"]
