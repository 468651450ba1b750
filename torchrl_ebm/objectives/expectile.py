"""IQL's expectile regression and the implicit value loss built on it: the helpers every value loss uses."""
from __future__ import annotations

import torch

__all__ = ["expectile_weight", "expectile_loss", "implicit_value_loss"]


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


def implicit_value_loss(v: torch.Tensor, target_v: torch.Tensor, target_next_v: torch.Tensor, reward: torch.Tensor,
                        mask: torch.Tensor, *, discount: float | torch.Tensor,
                        expectile: float | torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The implicit (expectile) value loss of HILP and OGBench's GCIVL, for an ensemble ``V_k(s, g)``.

    With the target ensemble ``V̄``: ``q = r + gamma m min_k V̄_k(s', g)``, ``adv = q - mean_k V̄_k(s, g)``
    (the weight uses the targets only), ``q_k = r + gamma m V̄_k(s', g)``, and
    ``loss = sum_k E[|tau - 1(adv < 0)| (q_k - V_k(s, g))^2]``.

    Shapes: ``v``, ``target_v``, ``target_next_v`` ``[E, B]``; ``reward``, ``mask`` ``[B]``.
    Returns ``(loss, adv [B])``; only ``v`` carries gradients.

    Examples:
        >>> v = torch.zeros(2, 1); t = torch.full((2, 1), -1.0)
        >>> loss, adv = implicit_value_loss(v, t, t, -torch.ones(1), torch.ones(1), discount=0.5, expectile=0.9)
        >>> round(loss.item(), 4), adv.item()  # q = -1.5, adv = -0.5: weight 0.1, 2 * 0.1 * 1.5^2
        (0.45, -0.5)
    """
    with torch.no_grad():
        q = reward + discount * mask * target_next_v.min(0).values
        adv = q - target_v.mean(0)
        q_members = reward + discount * mask * target_next_v
    weight = expectile_weight(adv, expectile)
    return (weight * (q_members - v) ** 2).mean(-1).sum(0), adv
