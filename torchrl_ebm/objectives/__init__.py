"""LossModules: the Hilbert representation, HILP's skill policy, energy shaping, goal-conditioned BC."""
from torchrl_ebm.objectives.contrastive import ContrastiveCriticLoss
from torchrl_ebm.objectives.energy_shaping import EnergyShapingLoss
from torchrl_ebm.objectives.expectile import expectile_loss, expectile_weight, implicit_value_loss
from torchrl_ebm.objectives.goal_awr import GoalConditionedAWRLoss
from torchrl_ebm.objectives.goal_bc import GoalConditionedBCLoss
from torchrl_ebm.objectives.goal_ddpgbc import GoalConditionedDDPGBCLoss
from torchrl_ebm.objectives.goal_iql import GoalConditionedIQLLoss
from torchrl_ebm.objectives.goal_value import GoalConditionedValueLoss
from torchrl_ebm.objectives.hilbert_representation import HilbertRepresentationLoss
from torchrl_ebm.objectives.quasimetric import LatentDynamicsLoss, QuasimetricValueLoss
from torchrl_ebm.objectives.seed_stack import SeedStack
from torchrl_ebm.objectives.skill_policy import sample_unit_skills, SkillPolicyLoss
from torchrl_ebm.objectives.target_update import ForeachSoftUpdate

__all__ = ["ContrastiveCriticLoss", "LatentDynamicsLoss", "QuasimetricValueLoss", "GoalConditionedBCLoss", "GoalConditionedDDPGBCLoss", "GoalConditionedIQLLoss", "GoalConditionedValueLoss", "GoalConditionedAWRLoss", "HilbertRepresentationLoss", "SkillPolicyLoss", "EnergyShapingLoss", "SeedStack", "ForeachSoftUpdate", "expectile_loss", "expectile_weight", "implicit_value_loss", "sample_unit_skills"]
