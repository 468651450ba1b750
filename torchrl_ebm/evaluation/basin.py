"""The basin property of a trained energy: do refinements from nearby starts meet at one point?"""
from __future__ import annotations

import torch
from torch import nn
from torch.nn.utils import parametrize

from torchrl_ebm.modules.energy import composed_energy, composed_value_and_grad
from torchrl_ebm.modules.refine import refine

__all__ = ["basin_statistics"]


def basin_statistics(
    energy: nn.Module,
    z_t: torch.Tensor,
    z_goal: torch.Tensor,
    *,
    num_candidates: int = 16,
    init_noise: float = 1.0,
    steps: int = 10,
    step_size: float = 1.0,
    converged_ratio: float = 0.25,
    generator: torch.Generator | None = None,
) -> dict:
    """Refine ``num_candidates`` starts ``z_t + init_noise * eps`` on ``E(z_t, x) + E(x, z_goal)``.

    For each state, ``spread`` is the mean distance of the refined candidates to their mean and
    ``step`` the distance from ``z_t`` to that mean; the basin is "one point" when
    ``spread / step < converged_ratio``.

    Args:
        energy: ``(z, z') -> [B]``.
        z_t: ``[B, d]`` current latents.
        z_goal: ``[B, d]`` goal latents.

    Returns:
        ``{"converged_fraction", "median_ratio", "mean_spread", "mean_initial_spread", "mean_step", ...}``.
    """
    b, d = z_t.shape
    zt = z_t.repeat_interleave(num_candidates, 0)
    zg = z_goal.repeat_interleave(num_candidates, 0)
    x0 = zt + init_noise * torch.randn(zt.shape, generator=generator, dtype=zt.dtype).to(zt.device)
    with parametrize.cached():
        result = refine(lambda x: composed_energy(energy, zt, x, zg), x0, steps=steps, step_size=step_size,
                        value_and_grad=composed_value_and_grad(energy, zt, zg))
    x0 = x0.reshape(b, num_candidates, d)
    final = result.final.reshape(b, num_candidates, d)
    centre = final.mean(1, keepdim=True)
    spread = (final - centre).norm(dim=-1).mean(1)
    initial_spread = (x0 - x0.mean(1, keepdim=True)).norm(dim=-1).mean(1)
    step = (centre.squeeze(1) - z_t).norm(dim=-1)
    ratio = spread / step.clamp_min(1e-8)
    return {
        "num_states": b,
        "num_candidates": num_candidates,
        "init_noise": init_noise,
        "steps": steps,
        "step_size": step_size,
        "converged_ratio": converged_ratio,
        "converged_fraction": (ratio < converged_ratio).float().mean().item(),
        "median_ratio": ratio.median().item(),
        "mean_spread": spread.mean().item(),
        "mean_initial_spread": initial_spread.mean().item(),
        "mean_step": step.mean().item(),
    }
