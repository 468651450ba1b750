"""IQL's expectile regression, the one helper every value loss uses."""
from __future__ import annotations

import torch

__all__ = ["expectile_weight", "expectile_loss"]


def expectile_weight(adv: torch.Tensor, expectile: float | torch.Tensor) -> torch.Tensor:
    """``|tau - 1(adv < 0)|``: ``tau`` where ``adv >= 0``, ``1 - tau`` elsewhere (IQL, eq. 2), elementwise.

    Examples:
        >>> expectile_weight(torch.tensor([-1.0, 0.0, 2.0]), 0.9)
        tensor([0.1000, 0.9000, 0.9000])
    """
    return torch.where(adv >= 0, expectile, 1 - expectile)


def expectile_loss(diff: torch.Tensor, expectile: float | torch.Tensor) -> torch.Tensor:
    """``|tau - 1(diff < 0)| * diff^2`` (IQL's asymmetric L2), elementwise.

    Examples:
        >>> expectile_loss(torch.tensor([-1.0, 2.0]), 0.9)
        tensor([0.1000, 3.6000])
    """
    return expectile_weight(diff, expectile) * diff**2
