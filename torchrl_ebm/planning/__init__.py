"""Test-time planners and goal-reaching policies."""
from torchrl_ebm.planning.hilp_policy import GoalDirectedSkill, make_hilp_policy, MidpointPlanner, unit_direction

__all__ = ["GoalDirectedSkill", "MidpointPlanner", "make_hilp_policy", "unit_direction"]
