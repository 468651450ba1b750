"""OGBench's bilinear goal-conditioned critic ``Q(s, a, g) = phi(s, a)^T psi(g) / sqrt(d)`` (CRL)."""
from __future__ import annotations

import math
from collections.abc import Sequence

import torch  # noqa: F401 (the docstring examples use it)
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey

from torchrl_ebm.modules.ensemble import StackedEnsemble
from torchrl_ebm.modules.mlp import ConcatInputs, make_mlp

__all__ = ["BilinearCritic"]


class BilinearCritic(TensorDictModuleBase):
    """An ensemble of bilinear critics (OGBench's ``GCBilinearValue`` with ``value_exp=False``):
    ``phi_k(s, a)`` and ``psi_k(g)`` are LN-MLPs to ``latent_dim``, and
    ``Q_k(s, a, g) = <phi_k(s, a), psi_k(g)> / sqrt(latent_dim)`` (the logit of CRL's classifier, read
    as ``log Q``).

    Reads ``observation``, ``action``, ``goal``; returns a ``[E, *B]`` tensordict with
    ``state_action_value`` ``[E, *B, 1]`` and the representations ``phi``, ``psi`` ``[E, *B, d]``
    (the contrastive loss pairs every ``phi_i`` with every ``psi_j``).

    Examples:
        >>> critic = BilinearCritic(2, 2, num_cells=(8,), latent_dim=4)
        >>> td = TensorDict(observation=torch.zeros(5, 2), action=torch.zeros(5, 2), goal=torch.ones(5, 2),
        ...                 batch_size=[5])
        >>> out = critic(td)
        >>> out["state_action_value"].shape, out["phi"].shape
        (torch.Size([2, 5, 1]), torch.Size([2, 5, 4]))
    """

    def __init__(self, observation_dim: int, action_dim: int, *, goal_dim: int | None = None,
                 num_cells: Sequence[int] = (512, 512, 512), latent_dim: int = 512, ensemble_size: int = 2,
                 in_keys: Sequence[NestedKey] = ("observation", "action", "goal"),
                 out_key: NestedKey = "state_action_value"):
        super().__init__()
        goal_dim = observation_dim if goal_dim is None else goal_dim
        self.in_keys, self.out_keys = list(in_keys), [out_key, "phi", "psi"]
        self.latent_dim = int(latent_dim)
        cells = tuple(num_cells)
        self.phi = StackedEnsemble(lambda: ConcatInputs(make_mlp(observation_dim + action_dim, latent_dim, cells)),
                                   ensemble_size)
        self.psi = StackedEnsemble(lambda: make_mlp(goal_dim, latent_dim, cells), ensemble_size)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs, action, goal = (tensordict[k] for k in self.in_keys)
        phi, psi = self.phi(obs, action), self.psi(goal)  # [E, *B, d]
        q = (phi * psi).sum(-1, keepdim=True) / math.sqrt(self.latent_dim)
        return TensorDict({self.out_keys[0]: q, "phi": phi, "psi": psi}, batch_size=q.shape[:-1],
                          device=tensordict.device)
