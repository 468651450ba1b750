"""Networks as (TensorDict) modules: MLP blocks, ensembles, the Hilbert encoder, HILP's skill networks."""
from torchrl_ebm.modules.bilinear import BilinearCritic
from torchrl_ebm.modules.direct import DirectTensorDictModule
from torchrl_ebm.modules.energy import composed_energy, composed_energy_and_grad, composed_value_and_grad, TransitionEnergy
from torchrl_ebm.modules.ensemble import StackedEnsemble
from torchrl_ebm.modules.gaussian_actor import GaussianActor
from torchrl_ebm.modules.goal_actor import make_goal_actor
from torchrl_ebm.modules.hiql import GoalRepresentation, HIQLPolicy, HIQLValue, LengthNormalize
from torchrl_ebm.modules.hilbert import hilbert_value, HilbertEncoder
from torchrl_ebm.modules.mlp import ConcatInputs, FullPrecisionLinear, make_mlp, variance_scaling_uniform_, xavier_uniform_init_
from torchrl_ebm.modules.quasimetric import iqe_distance, LatentDynamicsCritic, QuasimetricValue
from torchrl_ebm.modules.refine import refine, RefinementError, RefinementResult
from torchrl_ebm.modules.skill import EnsembleValue, make_skill_actor, make_skill_critic, make_skill_value, SkillCritic

__all__ = [
    "DirectTensorDictModule",
    "iqe_distance",
    "LatentDynamicsCritic",
    "QuasimetricValue",
    "GoalRepresentation",
    "HIQLPolicy",
    "HIQLValue",
    "LengthNormalize",
    "BilinearCritic",
    "ConcatInputs",
    "FullPrecisionLinear",
    "make_mlp",
    "xavier_uniform_init_",
    "variance_scaling_uniform_",
    "StackedEnsemble",
    "HilbertEncoder",
    "hilbert_value",
    "GaussianActor",
    "make_goal_actor",
    "make_skill_actor",
    "make_skill_critic",
    "make_skill_value",
    "SkillCritic",
    "EnsembleValue",
    "TransitionEnergy",
    "composed_energy",
    "composed_energy_and_grad",
    "composed_value_and_grad",
    "refine",
    "RefinementResult",
    "RefinementError",
]
