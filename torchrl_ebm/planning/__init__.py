"""Test-time planners and the policies/transforms that deploy them."""
from torchrl_ebm.planning.energy_planner import EnergyPlanner, LatentPlanner, RefinementActor
from torchrl_ebm.planning.hilp_policy import GoalDirectedSkill, make_hilp_policy, MidpointPlanner, unit_direction
from torchrl_ebm.planning.transform import EnergyPlannerTransform

__all__ = [
    "EnergyPlanner",
    "LatentPlanner",
    "RefinementActor",
    "EnergyPlannerTransform",
    "GoalDirectedSkill",
    "MidpointPlanner",
    "make_hilp_policy",
    "unit_direction",
]
