"""OGBench's goal-conditioned actor pi(a | s, g) (``GCActor``), as a TorchRL ``ProbabilisticActor`` (:class:`GaussianActor`)."""
from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict.nn.distributions import AddStateIndependentNormalScale
from tensordict.utils import NestedKey
from torch import nn

from torchrl_ebm.modules.direct import DirectTensorDictModule
from torchrl_ebm.modules.gaussian_actor import GaussianActor
from torchrl_ebm.modules.mlp import ConcatInputs, FullPrecisionLinear, make_mlp, variance_scaling_uniform_

__all__ = ["make_goal_actor"]

LOG_STD_MIN = -5.0


class _UnitScale(nn.Module):
    """``loc -> (loc, 1)``: OGBench's ``const_std`` (log-std fixed at 0)."""

    def forward(self, loc: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return loc, torch.ones_like(loc)


def make_goal_actor(
    observation_dim: int,
    goal_dim: int,
    action_dim: int,
    *,
    num_cells: Sequence[int] = (512, 512, 512),
    const_std: bool = True,
    observation_key: NestedKey = "observation",
    goal_key: NestedKey = "goal",
    action_key: NestedKey = "action",
) -> GaussianActor:
    """OGBench's ``GCActor``: Gaussian ``N(mu(s, g), diag(sigma^2))`` on ``[observation, goal]``.

    Trunk: GELU MLP with the last hidden layer activated, no LayerNorm (OGBench's ``MLP(...,
    activate_final=True)`` of the actor); mean head initialised as OGBench's ``default_init(1e-2)`` (variance scaled by 1e-2); ``const_std``
    (OGBench's default): sigma = 1, otherwise a learnable state-independent log-std initialised at 0
    (floored at exp(-5)). No tanh: deterministic actions are the mean, which the env clips to [-1, 1].

    In keys ``observation_key``, ``goal_key``; writes ``loc``, ``scale``, ``action_key``.

    Examples:
        >>> from tensordict import TensorDict
        >>> actor = make_goal_actor(2, 2, 2, num_cells=(16,))
        >>> td = actor(TensorDict(observation=torch.zeros(3, 2), goal=torch.ones(3, 2), batch_size=[3]))
        >>> td["action"].shape, bool((td["scale"] == 1).all())
        (torch.Size([3, 2]), True)
    """
    trunk = make_mlp(observation_dim + goal_dim, num_cells[-1], num_cells[:-1], layer_norm=False, activation="gelu",
                     activate_last_layer=True)
    head = FullPrecisionLinear(num_cells[-1], action_dim)  # float32 means under mixed precision
    variance_scaling_uniform_(head.weight, 1e-2)  # OGBench's / HILP's default_init(1e-2)
    nn.init.zeros_(head.bias)
    scale = _UnitScale() if const_std else AddStateIndependentNormalScale(
        action_dim, scale_mapping="exp", scale_lb=math.exp(LOG_STD_MIN))
    return GaussianActor(
        DirectTensorDictModule(ConcatInputs(nn.Sequential(trunk, head)), in_keys=[observation_key, goal_key],
                               out_keys=["loc_raw"]),
        DirectTensorDictModule(scale, in_keys=["loc_raw"], out_keys=["loc", "scale"]),
        action_dim, action_key=action_key,
    )
