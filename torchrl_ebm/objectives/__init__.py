"""LossModules: the Hilbert representation and HILP's skill policy."""
from torchrl_ebm.objectives.hilbert_representation import expectile_loss, HilbertRepresentationLoss
from torchrl_ebm.objectives.skill_policy import sample_unit_skills, SkillPolicyLoss

__all__ = ["HilbertRepresentationLoss", "SkillPolicyLoss", "expectile_loss", "sample_unit_skills"]
