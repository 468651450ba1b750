"""The transition energy E(z, z') and the composed energy E(z_t, x) + E(x, z_goal)."""
from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict  # noqa: F401  (doctest)
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import nn
from torch.nn.utils.parametrizations import spectral_norm
from torchrl.modules import MLP

from torchrl_ebm.modules.mlp import FullPrecisionLinear

__all__ = ["TransitionEnergy", "composed_energy"]


def _spectral_linear(in_features: int, out_features: int, bias: bool = True, device=None,
                     full_precision: bool = False) -> nn.Module:
    linear = FullPrecisionLinear if full_precision else nn.Linear
    return spectral_norm(linear(in_features, out_features, bias=bias, device=device))


class TransitionEnergy(nn.Module):
    """A scalar score of a latent transition: low energy = plausible ``z -> z'``.

    An MLP on ``[z, z', z' - z]`` with spectral normalisation on every linear layer (each layer
    1-Lipschitz, so the landscape is smooth and its gradients bounded) and a smooth activation
    (SiLU), so that second-order gradients through the refinement are informative. The output
    layer is a :class:`~torchrl_ebm.modules.FullPrecisionLinear`: under bfloat16 autocast the
    energy is still float32 (the spectral norms' power iterations are float32 either way).

    Args:
        latent_dim: d.

    Keyword Args:
        num_cells: hidden widths.
        activation: activation class (default ``nn.SiLU``).

    Shapes:
        ``forward(z [*B, d], z_next [*B, d])`` -> ``[*B]``.

    Examples:
        >>> energy = TransitionEnergy(4, num_cells=(16, 16))
        >>> energy(torch.zeros(3, 4), torch.ones(3, 4)).shape
        torch.Size([3])
        >>> td = energy.as_module()(TensorDict(latent=torch.zeros(3, 4), subgoal_latent=torch.ones(3, 4), batch_size=[3]))
        >>> td["energy"].shape
        torch.Size([3])
    """

    def __init__(self, latent_dim: int, *, num_cells: Sequence[int] = (256, 256), activation: type = nn.SiLU):
        super().__init__()
        self.latent_dim = int(latent_dim)
        self.net = MLP(
            in_features=3 * latent_dim,
            out_features=1,
            num_cells=list(num_cells),
            activation_class=activation,
            layer_class=_spectral_linear,
            layer_kwargs=[{} for _ in num_cells] + [{"full_precision": True}],
        )

    def forward(self, z: torch.Tensor, z_next: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([z, z_next, z_next - z], -1)).squeeze(-1)

    def as_module(
        self, in_keys: Sequence[NestedKey] = ("latent", "subgoal_latent"), out_key: NestedKey = "energy"
    ) -> TensorDictModule:
        """This energy as a TensorDictModule ``(z, z') -> energy``."""
        return TensorDictModule(self, in_keys=list(in_keys), out_keys=[out_key])


def composed_energy(energy: nn.Module, z_t: torch.Tensor, x: torch.Tensor, z_goal: torch.Tensor) -> torch.Tensor:
    """``E(z_t, x) + E(x, z_goal)``: low where ``x`` is a plausible next latent *on the way to* the goal."""
    return energy(z_t, x) + energy(x, z_goal)
