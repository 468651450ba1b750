"""HILP's test-time policy: skill = normalize(phi(target) - phi(s)), optionally with midpoint planning."""
from __future__ import annotations

import torch
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from tensordict.utils import NestedKey
from torch import nn

from torchrl_ebm.modules.direct import DirectTensorDictModule
from torchrl_ebm.modules.hilbert import HilbertEncoder

__all__ = ["GoalDirectedSkill", "MidpointPlanner", "make_hilp_policy", "unit_direction"]


def unit_direction(z_from: torch.Tensor, z_to: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """``(z_to - z_from) / ||z_to - z_from||`` (guarded: a zero difference gives a zero skill)."""
    d = z_to - z_from
    return d / d.norm(dim=-1, keepdim=True).clamp_min(eps)


class MidpointPlanner(nn.Module):
    """HILP-Plan's recursive minimax-midpoint subgoal search over cached dataset latents.

    From ``z_g``, repeat ``num_recursions`` times: score every candidate latent ``w`` by
    ``max(||w - z_s||, ||w - z_g||)``, take the ``num_knns`` lowest and set ``z_g`` to their mean.
    HILP uses 50,000 dataset states, 50 neighbours and 3 recursions.

    Args:
        candidate_latents: ``[N, d]`` latents of (uniformly sampled) dataset states.

    Shapes:
        ``forward(z_s [B, d], z_g [B, d])`` -> ``[B, d]`` subgoal latent.
    """

    def __init__(self, candidate_latents: torch.Tensor, *, num_recursions: int = 3, num_knns: int = 50):
        super().__init__()
        self.register_buffer("candidates", candidate_latents.detach())
        self.num_recursions = int(num_recursions)
        self.num_knns = min(int(num_knns), candidate_latents.shape[0])

    def forward(self, z_s: torch.Tensor, z_g: torch.Tensor) -> torch.Tensor:
        d_s = torch.cdist(z_s, self.candidates)  # [B, N]: the same in every recursion, computed once
        for _ in range(self.num_recursions):
            score = torch.cdist(z_g, self.candidates)
            torch.maximum(score, d_s, out=score)
            nearest = score.topk(self.num_knns, dim=-1, largest=False).indices  # [B, k]
            z_g = self.candidates[nearest].mean(-2)
        return z_g


class GoalDirectedSkill(nn.Module):
    """``(observation, goal) -> (latent, target_latent, skill)`` with member 0 of the encoder."""

    def __init__(self, encoder: HilbertEncoder, planner: MidpointPlanner | None = None):
        super().__init__()
        self.encoder = encoder
        self.planner = planner

    def forward(self, observation: torch.Tensor, goal: torch.Tensor):
        if observation.shape == goal.shape:  # one encoder call for both
            z_s, z_g = self.encoder.encode(torch.stack([observation, goal])).unbind(0)
        else:
            z_s, z_g = self.encoder.encode(observation), self.encoder.encode(goal)
        if self.planner is not None:
            z_g = self.planner(z_s, z_g)
        return z_s, z_g, unit_direction(z_s, z_g)


def make_hilp_policy(
    encoder: HilbertEncoder,
    actor: TensorDictModuleBase,
    *,
    planner: MidpointPlanner | None = None,
    observation_key: NestedKey = "observation",
    goal_key: NestedKey = "goal",
    skill_key: NestedKey = "skill",
) -> TensorDictSequential:
    """The HILP goal-reaching policy as one TorchRL policy module.

    Reads ``observation`` and ``goal``, writes ``latent``, ``subgoal_latent``, ``skill`` and
    (through ``actor``) ``action``. Recompute every step (``env.rollout(policy=...)``); use
    ``set_exploration_type(ExplorationType.DETERMINISTIC)`` for HILP's temperature-0 actions.
    """
    skill = DirectTensorDictModule(
        GoalDirectedSkill(encoder, planner),
        in_keys=[observation_key, goal_key],
        out_keys=["latent", "subgoal_latent", skill_key],
    )
    return TensorDictSequential(skill, actor)
