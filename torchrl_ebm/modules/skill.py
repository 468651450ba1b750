"""HILP's skill-conditioned networks: actor pi(a | s, z), critic Q(s, z, a) (ensemble), value V(s, z)."""
from __future__ import annotations

import math
from collections.abc import Sequence

from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.nn.distributions import AddStateIndependentNormalScale
from tensordict.utils import NestedKey
from torch import nn
from torchrl.modules import ValueOperator

from torchrl_ebm.modules.ensemble import StackedEnsemble
from torchrl_ebm.modules.direct import DirectTensorDictModule
from torchrl_ebm.modules.gaussian_actor import GaussianActor
from torchrl_ebm.modules.mlp import ConcatInputs, FullPrecisionLinear, make_mlp, variance_scaling_uniform_

__all__ = ["make_skill_actor", "make_skill_critic", "make_skill_value", "SkillCritic", "EnsembleValue"]

LOG_STD_MIN = -5.0


def make_skill_actor(
    observation_dim: int,
    skill_dim: int,
    action_dim: int,
    *,
    num_cells: Sequence[int] = (512, 512, 512),
    observation_key: NestedKey = "observation",
    skill_key: NestedKey = "skill",
    action_key: NestedKey = "action",
) -> GaussianActor:
    """HILP's skill actor as a ``ProbabilisticActor`` (:class:`GaussianActor`): Gaussian ``N(mu(s, z), diag(sigma^2))``.

    Trunk: ReLU MLP with the last hidden layer activated, no LayerNorm (``jaxrl_m`` ``Policy``);
    mean head initialised at 1e-2 scale; a learnable state-independent log-std initialised at 0
    (floored at exp(-5); HILP also caps log-std at 2, which AWR never approaches). No tanh:
    deterministic actions are the mean, which the env clips to [-1, 1].

    In keys ``observation_key``, ``skill_key``; writes ``loc``, ``scale``, ``action_key``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> actor = make_skill_actor(2, 8, 2, num_cells=(16,))
        >>> td = actor(TensorDict(observation=torch.zeros(3, 2), skill=torch.zeros(3, 8), batch_size=[3]))
        >>> td["action"].shape
        torch.Size([3, 2])
    """
    trunk = nn.Sequential(
        make_mlp(observation_dim + skill_dim, num_cells[-1], num_cells[:-1], layer_norm=False, activation="relu",
                 activate_last_layer=True),
    )
    head = FullPrecisionLinear(num_cells[-1], action_dim)  # float32 means under mixed precision
    variance_scaling_uniform_(head.weight, 1e-2)  # OGBench's / HILP's default_init(1e-2)
    nn.init.zeros_(head.bias)
    loc_net = ConcatInputs(nn.Sequential(trunk, head))
    return GaussianActor(
        DirectTensorDictModule(loc_net, in_keys=[observation_key, skill_key], out_keys=["loc_raw"]),
        DirectTensorDictModule(
            AddStateIndependentNormalScale(action_dim, scale_mapping="exp", scale_lb=math.exp(LOG_STD_MIN)),
            in_keys=["loc_raw"],
            out_keys=["loc", "scale"],
        ),
        action_dim, action_key=action_key,
    )


class EnsembleValue(TensorDictModuleBase):
    """An ensemble of LN-MLP values on concatenated inputs, the ensemble on the leading dimension
    (torchrl's convention: ``EnsembleModule``, the vmapped critics of ``IQLLoss``; OGBench's
    ``ensemblize``): reads ``in_keys`` from a tensordict of batch ``[*B]`` and returns a new
    tensordict of batch ``[E, *B]`` holding ``out_key`` ``[E, *B, 1]`` (the members' parameters are
    stacked and run as batched matmuls).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> value = EnsembleValue(4, in_keys=["observation", "goal"], out_key="state_value", num_cells=(8,))
        >>> value(TensorDict(observation=torch.zeros(5, 2), goal=torch.zeros(5, 2), batch_size=[5]))["state_value"].shape
        torch.Size([2, 5, 1])
    """

    def __init__(self, in_features: int, *, in_keys: Sequence[NestedKey], out_key: NestedKey,
                 num_cells: Sequence[int] = (512, 512, 512), ensemble_size: int = 2):
        super().__init__()
        self.in_keys, self.out_keys = list(in_keys), [out_key]
        self.ensemble = StackedEnsemble(lambda: ConcatInputs(make_mlp(in_features, 1, num_cells)), ensemble_size)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        q = self.ensemble(*(tensordict[k] for k in self.in_keys))  # [E, *B, 1]; a missing key is a KeyError
        return TensorDict({self.out_keys[0]: q}, batch_size=q.shape[:-1], device=tensordict.device)


class SkillCritic(EnsembleValue):
    """HILP's skill critic ``Q_k(s, z, a)``: an :class:`EnsembleValue` on ``(observation, skill, action)``
    writing ``state_action_value [E, *B, 1]``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> critic = SkillCritic(2, 4, 2, num_cells=(8,), ensemble_size=3)
        >>> td = TensorDict(observation=torch.zeros(5, 2), skill=torch.zeros(5, 4), action=torch.zeros(5, 2),
        ...                 batch_size=[5])
        >>> critic(td)["state_action_value"].shape
        torch.Size([3, 5, 1])
    """

    def __init__(self, observation_dim, skill_dim, action_dim, *, num_cells=(512, 512, 512), ensemble_size=2,
                 in_keys: Sequence[NestedKey] = ("observation", "skill", "action"),
                 out_key: NestedKey = "state_action_value"):
        super().__init__(observation_dim + skill_dim + action_dim, in_keys=in_keys, out_key=out_key,
                         num_cells=num_cells, ensemble_size=ensemble_size)


def make_skill_critic(
    observation_dim: int,
    skill_dim: int,
    action_dim: int,
    *,
    num_cells: Sequence[int] = (512, 512, 512),
    ensemble_size: int = 2,
    observation_key: NestedKey = "observation",
    skill_key: NestedKey = "skill",
    action_key: NestedKey = "action",
) -> SkillCritic:
    """HILP's skill critic: ``ensemble_size`` LN-MLP Q-networks, ``state_action_value [E, *B, 1]``."""
    return SkillCritic(observation_dim, skill_dim, action_dim, num_cells=num_cells, ensemble_size=ensemble_size,
                       in_keys=[observation_key, skill_key, action_key])


def make_skill_value(
    observation_dim: int,
    skill_dim: int,
    *,
    num_cells: Sequence[int] = (512, 512, 512),
    observation_key: NestedKey = "observation",
    skill_key: NestedKey = "skill",
) -> ValueOperator:
    """HILP's skill value V(s, z): one LN-MLP, writing ``state_value [*B, 1]``."""
    return ValueOperator(
        ConcatInputs(make_mlp(observation_dim + skill_dim, 1, num_cells)),
        in_keys=[observation_key, skill_key],
        out_keys=["state_value"],
    )
