"""The Hilbert (HILP) representation: phi: S -> R^d with ||phi(s) - phi(g)|| = temporal distance."""
from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict  # noqa: F401  (doctest)
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import nn

from torchrl_ebm.modules.ensemble import StackedEnsemble
from torchrl_ebm.modules.mlp import make_mlp

__all__ = ["HilbertEncoder", "hilbert_value"]


def hilbert_value(phi_s: torch.Tensor, phi_g: torch.Tensor) -> torch.Tensor:
    """``V(s, g) = -||phi(s) - phi(g)||`` (HILP: ``-sqrt(max(||.||^2, 1e-6))``), reducing the last dim."""
    return -torch.sqrt(((phi_s - phi_g) ** 2).sum(-1).clamp_min(1e-6))


class HilbertEncoder(nn.Module):
    """An ensemble of Hilbert encoders phi_k (HILP's ``GoalConditionedPhiValue``).

    Each member is an LN-MLP ``observation -> latent`` (``Dense -> GELU -> LayerNorm`` hidden
    layers, linear output); members have stacked parameters and run under ``torch.vmap``.
    HILP trains an ensemble of 2 and uses member 0 of the online network for skills and at
    test time (``get_phi``).

    Args:
        observation_dim: size of the observation.

    Keyword Args:
        latent_dim: d (HILP: 32).
        num_cells: hidden widths (HILP: 512 x 3).
        ensemble_size: number of encoders (HILP: 2).
        layer_norm: LayerNorm in hidden layers (HILP: on).

    Shapes:
        ``forward(obs [*B, ob])`` -> ``[E, *B, d]``; ``encode(obs)`` -> ``[*B, d]`` (member 0).

    Examples:
        >>> enc = HilbertEncoder(2, latent_dim=8, num_cells=(16, 16))
        >>> enc(torch.zeros(5, 2)).shape, enc.encode(torch.zeros(5, 2)).shape
        (torch.Size([2, 5, 8]), torch.Size([5, 8]))
        >>> td = enc.latent_module()(TensorDict(observation=torch.zeros(5, 2), batch_size=[5]))
        >>> td["latent"].shape
        torch.Size([5, 8])
    """

    def __init__(
        self,
        observation_dim: int,
        *,
        latent_dim: int = 32,
        num_cells: Sequence[int] = (512, 512, 512),
        ensemble_size: int = 2,
        layer_norm: bool = True,
    ):
        super().__init__()
        self.observation_dim = int(observation_dim)
        self.latent_dim = int(latent_dim)
        self.ensemble = StackedEnsemble(
            lambda: make_mlp(observation_dim, latent_dim, num_cells, layer_norm=layer_norm), ensemble_size
        )

    @property
    def ensemble_size(self) -> int:
        return self.ensemble.size

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.ensemble(observation)

    def encode(self, observation: torch.Tensor, member: int = 0) -> torch.Tensor:
        """Latent of one member (default 0, HILP's ``get_phi``): ``[*B, ob] -> [*B, d]``."""
        return self.ensemble.member(member, observation)

    def latent_module(
        self, in_key: NestedKey = "observation", out_key: NestedKey = "latent", member: int = 0
    ) -> TensorDictModule:
        """A TensorDictModule ``in_key -> out_key`` computing member ``member``'s latent (shares parameters)."""
        return TensorDictModule(_MemberEncoder(self, member), in_keys=[in_key], out_keys=[out_key])

    def joint_latent_module(
        self, in_keys: Sequence[NestedKey], out_keys: Sequence[NestedKey], member: int = 0
    ) -> TensorDictModule:
        """A TensorDictModule encoding several equally shaped observation keys in one encoder call
        (one batched matmul chain instead of one per key), ``in_keys[i] -> out_keys[i]``."""
        if len(in_keys) != len(out_keys):
            raise ValueError(f"in_keys and out_keys differ in length: {list(in_keys)} vs {list(out_keys)}")
        return TensorDictModule(_JointEncoder(self, member), in_keys=list(in_keys), out_keys=list(out_keys))


class _MemberEncoder(nn.Module):
    def __init__(self, encoder: HilbertEncoder, member: int):
        super().__init__()
        self.encoder = encoder
        self.member = member

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.encoder.encode(observation, self.member)


class _JointEncoder(_MemberEncoder):
    def forward(self, *observations: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return self.encoder.encode(torch.cat(observations), self.member).split(observations[0].shape[0])
