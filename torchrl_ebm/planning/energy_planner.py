"""The composed-energy planner and the policy that executes its plan."""
from __future__ import annotations

import torch  # noqa: F401
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from tensordict.utils import NestedKey
from torch import nn
from torch.nn.utils import parametrize

from torchrl_ebm.modules.direct import DirectTensorDictModule
from torchrl_ebm.modules.energy import composed_energy, composed_value_and_grad
from torchrl_ebm.modules.hilbert import HilbertEncoder
from torchrl_ebm.modules.refine import refine
from torchrl_ebm.planning.hilp_policy import unit_direction

__all__ = ["EnergyPlanner", "RefinementActor", "LatentPlanner"]


class LatentPlanner(nn.Module):
    """Tensor-level planner: ``(observation, goal) -> (latent, subgoal_latent, skill)``.

    ``z_t = phi(s)``, ``z_g = phi(goal)`` (encoder member 0); ``subgoal_latent`` is the result of
    ``steps`` refinement steps of size ``step_size`` from ``z_t`` on ``E(z_t, x) + E(x, z_g)``
    (no noise, no graph kept; the energy's analytic gradient when it has one);
    ``skill = (x - z_t) / ||x - z_t||``. With ``goal_radius``, a goal within that latent distance
    of ``z_t`` is used as the subgoal itself (as the training targets are capped at a goal nearer
    than k steps).
    """

    def __init__(self, encoder: HilbertEncoder, energy: nn.Module, *, steps: int = 3, step_size: float = 1.0,
                 goal_radius: float | None = None):
        super().__init__()
        if steps < 1:
            raise ValueError(f"planner steps must be >= 1, got {steps}")
        if goal_radius is not None and goal_radius < 0:
            raise ValueError(f"goal_radius must be >= 0 or None, got {goal_radius}")
        self.encoder = encoder
        self.energy = energy
        self.steps = int(steps)
        self.step_size = float(step_size)
        self.goal_radius = goal_radius

    def subgoal(self, z_t: torch.Tensor, z_g: torch.Tensor, steps: int | None = None) -> torch.Tensor:
        """Refined minimiser of the composed energy, ``[*B, d]`` (any batch shape)."""
        shape = z_t.shape
        z_t2, z_g2 = z_t.reshape(-1, shape[-1]), z_g.reshape(-1, shape[-1])
        with parametrize.cached():
            result = refine(lambda x: composed_energy(self.energy, z_t2, x, z_g2), z_t2,
                            steps=self.steps if steps is None else steps, step_size=self.step_size,
                            value_and_grad=composed_value_and_grad(self.energy, z_t2, z_g2), record=False)
        return result.final.reshape(shape)

    def forward(self, observation: torch.Tensor, goal: torch.Tensor):
        with torch.no_grad():  # one encoder call for both
            z_t, z_g = self.encoder.encode(torch.stack([observation, goal])).unbind(0)
        x = self.subgoal(z_t, z_g)
        if self.goal_radius is not None:  # final approach: a goal this near is its own subgoal
            near = (z_g - z_t).norm(dim=-1, keepdim=True) <= self.goal_radius
            x = torch.where(near, z_g, x)
        return z_t, x, unit_direction(z_t, x)


class EnergyPlanner(DirectTensorDictModule):
    """The planner as a TensorDictModule: reads ``observation``, ``goal``; writes ``latent``,
    ``subgoal_latent`` and ``skill`` (unit direction, ``[*B, d]``). Replan every step.

    Args:
        encoder: the (frozen) :class:`~torchrl_ebm.modules.HilbertEncoder`.
        energy: the trained :class:`~torchrl_ebm.modules.TransitionEnergy`.

    Keyword Args:
        steps: refinement steps per decision (recipes default to 1, the best in our sweep).
        step_size: alpha (use the loss's learned ``alpha``).
        goal_radius: a goal within this latent distance of ``latent`` is used as the subgoal itself
            (None: off; the recipes use the k-step target radius).
        observation_key: tensordict key of the observation.
        goal_key: tensordict key of the goal.
        latent_key: tensordict key of the written latent.
        subgoal_key: tensordict key of the written subgoal latent.
        skill_key: tensordict key of the written skill.

    Examples:
        >>> from tensordict import TensorDict
        >>> from torchrl_ebm.modules import HilbertEncoder, TransitionEnergy
        >>> planner = EnergyPlanner(HilbertEncoder(2, latent_dim=4, num_cells=(8,)), TransitionEnergy(4, num_cells=(8,)))
        >>> td = planner(TensorDict(observation=torch.zeros(3, 2), goal=torch.ones(3, 2), batch_size=[3]))
        >>> torch.allclose(td["skill"].norm(dim=-1), torch.ones(3))
        True
    """

    def __init__(
        self,
        encoder: HilbertEncoder,
        energy: nn.Module,
        *,
        steps: int = 3,
        step_size: float = 1.0,
        goal_radius: float | None = None,
        observation_key: NestedKey = "observation",
        goal_key: NestedKey = "goal",
        latent_key: NestedKey = "latent",
        subgoal_key: NestedKey = "subgoal_latent",
        skill_key: NestedKey = "skill",
    ):
        super().__init__(
            LatentPlanner(encoder, energy, steps=steps, step_size=step_size, goal_radius=goal_radius),
            in_keys=[observation_key, goal_key],
            out_keys=[latent_key, subgoal_key, skill_key],
        )

    @property
    def planner(self) -> LatentPlanner:
        return self.module

    @torch.no_grad()
    def plan(self, z_start: torch.Tensor, z_goal: torch.Tensor, n: int, beta: float) -> torch.Tensor:
        """The latent plan ``z_{j+1} = z_j + beta * u_j``, u_j the planner's direction at z_j.

        Args:
            z_start: ``[*B, d]`` start latents.
            z_goal: ``[*B, d]`` goal latents.
            n: number of waypoints after the start.
            beta: latent step length (about the mean one-step latent move).

        Returns:
            ``[n + 1, *B, d]``, starting with ``z_start``.
        """
        zs = [z_start]
        z = z_start
        for _ in range(n):
            z = z + beta * unit_direction(z, self.planner.subgoal(z, z_goal))
            zs.append(z)
        return torch.stack(zs)


class RefinementActor(TensorDictSequential):
    """Planner + skill actor as one TorchRL policy: ``(observation, goal) -> skill -> action``.

    ``env.rollout(policy=RefinementActor(planner, actor))`` works on any env whose tensordicts
    carry ``observation`` and ``goal`` (e.g. :func:`~torchrl_ebm.envs.make_ogbench_env`).
    """

    def __init__(self, planner: EnergyPlanner, actor: TensorDictModuleBase):
        super().__init__(planner, actor)
