"""QRL's networks: the interval quasimetric embedding (IQE) value and the latent dynamics critic (OGBench ``qrl.py``)."""
from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn

from torchrl_ebm.modules.mlp import ConcatInputs, make_mlp

__all__ = ["iqe_distance", "QuasimetricValue", "LatentDynamicsCritic"]


def iqe_distance(x: torch.Tensor, y: torch.Tensor, *, dim_per_component: int, alpha: torch.Tensor | float) -> torch.Tensor:
    """The interval quasimetric embedding distance (Wang & Isola, 2022; OGBench's ``GCIQEValue``).

    ``x``, ``y`` ``[*B, C * d]`` are split into ``C`` components of ``d`` coordinates; component ``c``
    is the total length of the union of the intervals ``[x_ci, y_ci]`` over coordinates with
    ``x_ci < y_ci`` (0 where ``x >= y`` everywhere: an asymmetric, triangle-inequality-respecting
    quantity), and ``d(x, y) = alpha * mean_c + (1 - alpha) * max_c``.

    OGBench sorts all ``2d`` interval ends and counts how many intervals cover each gap. Here the
    intervals are sorted by their start only (``d`` values instead of ``2d``) and swept once: interval
    ``i`` adds ``max(0, y_i - max(x_i, max_{j<i} y_j))``, the part of it beyond everything that started
    earlier (a running ``cummax``; an empty interval is given ``y_i = x_i``, which never shortens a later
    one, since later ones start at or after ``x_i``). Both are the same piecewise-linear function with the
    same gradient almost everywhere (+1 on each merged run's last end, -1 on its first start); the tests
    compare values and gradients with OGBench's algorithm. This one runs ~1.3-1.6x faster eagerly (one
    sort of half the length, no index arithmetic).

    Examples:
        >>> iqe_distance(torch.tensor([[0.0, 2.0]]), torch.tensor([[1.0, 3.0]]), dim_per_component=2, alpha=0.5)
        tensor([2.])
        >>> iqe_distance(torch.tensor([[1.0, 3.0]]), torch.tensor([[0.0, 2.0]]), dim_per_component=2, alpha=0.5)
        tensor([0.])
    """
    d = int(dim_per_component)
    if x.shape[-1] % d:
        raise ValueError(f"the latent size {x.shape[-1]} is not a multiple of dim_per_component={d}")
    x, y = torch.broadcast_tensors(x, y)
    x = x.reshape(*x.shape[:-1], -1, d)
    y = y.reshape(*y.shape[:-1], -1, d)
    y = torch.where(x < y, y, x)  # x >= y: an empty interval
    starts, order = torch.sort(x, dim=-1)  # [*B, C, d]
    ends = torch.gather(y, -1, order)
    reach = torch.cummax(ends, -1).values  # the furthest end of the intervals started so far
    reach = torch.cat([torch.full_like(reach[..., :1], float("-inf")), reach[..., :-1]], -1)
    components = (ends - torch.maximum(starts, reach)).clamp_min(0).sum(-1)  # [*B, C]
    return alpha * components.mean(-1) + (1 - alpha) * components.amax(-1)


class QuasimetricValue(TensorDictModuleBase):
    """QRL's value: ``d(s, g) = IQE(phi(s), phi(g))`` with ``phi`` an LN-MLP to ``latent_dim`` and the
    mean / max mixing weight ``alpha = sigmoid(a)`` learned (``a`` initialised at 0); ``V = -d``.

    Reads ``observation``, ``goal``; writes ``distance`` ``[*B, 1]``. :meth:`encode` and
    :meth:`distance` expose ``phi`` and the IQE on latents (the dynamics loss and the actor use them).

    Examples:
        >>> value = QuasimetricValue(2, num_cells=(8,), latent_dim=16, dim_per_component=8)
        >>> td = TensorDict(observation=torch.zeros(3, 2), goal=torch.ones(3, 2), batch_size=[3])
        >>> value(td)["distance"].shape
        torch.Size([3, 1])
    """

    def __init__(self, observation_dim: int, *, num_cells: Sequence[int] = (512, 512, 512), latent_dim: int = 512,
                 dim_per_component: int = 8, in_keys: Sequence[NestedKey] = ("observation", "goal"),
                 out_key: NestedKey = "distance"):
        super().__init__()
        if latent_dim % dim_per_component:
            raise ValueError(f"latent_dim={latent_dim} must be a multiple of dim_per_component={dim_per_component}")
        self.in_keys, self.out_keys = list(in_keys), [out_key]
        self.latent_dim, self.dim_per_component = int(latent_dim), int(dim_per_component)
        self.encoder = make_mlp(observation_dim, latent_dim, tuple(num_cells))
        self.raw_alpha = nn.Parameter(torch.zeros(()))

    def encode(self, observation: torch.Tensor) -> torch.Tensor:
        return self.encoder(observation)

    def distance(self, latent: torch.Tensor, goal_latent: torch.Tensor) -> torch.Tensor:
        """IQE distance of latents ``[*B]``."""
        return iqe_distance(latent, goal_latent, dim_per_component=self.dim_per_component,
                            alpha=torch.sigmoid(self.raw_alpha))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs, goal = (tensordict[k] for k in self.in_keys)
        dist = self.distance(self.encode(obs), self.encode(goal))
        return TensorDict({self.out_keys[0]: dist.unsqueeze(-1)}, batch_size=dist.shape, device=tensordict.device)


class LatentDynamicsCritic(TensorDictModuleBase):
    """QRL's critic for its DDPG+BC actor: ``Q(s, a, g) = -d(phi(s) + f([phi(s), a]), phi(g))``, the
    quasimetric from the latent one step ahead (a residual LN-MLP ``f``, the ``dynamics``) to the goal.

    Reads ``observation``, ``goal``, ``action``; writes ``state_action_value`` ``[*B, 1]``.
    :meth:`predict` gives the predicted next latent (the dynamics loss fits it).

    Examples:
        >>> value = QuasimetricValue(2, num_cells=(8,), latent_dim=16)
        >>> critic = LatentDynamicsCritic(value, 2, num_cells=(8,))
        >>> td = TensorDict(observation=torch.zeros(3, 2), goal=torch.ones(3, 2), action=torch.zeros(3, 2),
        ...                 batch_size=[3])
        >>> bool((critic(td)["state_action_value"] <= 0).all())
        True
    """

    def __init__(self, value: QuasimetricValue, action_dim: int, *, num_cells: Sequence[int] = (512, 512, 512),
                 in_keys: Sequence[NestedKey] = ("observation", "goal", "action"),
                 out_key: NestedKey = "state_action_value"):
        super().__init__()
        self.in_keys, self.out_keys = list(in_keys), [out_key]
        self.value = value
        self.dynamics = ConcatInputs(make_mlp(value.latent_dim + action_dim, value.latent_dim, tuple(num_cells)))

    def predict(self, latent: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return latent + self.dynamics(latent, action)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs, goal, action = (tensordict[k] for k in self.in_keys)
        q = -self.value.distance(self.predict(self.value.encode(obs), action), self.value.encode(goal))
        return TensorDict({self.out_keys[0]: q.unsqueeze(-1)}, batch_size=q.shape, device=tensordict.device)
