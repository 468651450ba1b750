"""The planner as a torchrl Transform: the env hands the unchanged skill actor its skill."""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from torchrl_ebm.planning.energy_planner import EnergyPlanner

__all__ = ["EnergyPlannerTransform"]


class EnergyPlannerTransform(Transform):
    """Runs an :class:`EnergyPlanner` on every reset and step, writing ``latent``,
    ``subgoal_latent`` and ``skill`` into the env's output, so that a skill-conditioned actor
    reading ``(observation, skill)`` acts in a ``TransformedEnv`` as a goal-reaching policy.

    Args:
        planner: the planner (its in/out keys are used).

    Examples:
        >>> from torchrl_ebm.envs import make_ogbench_env
        >>> from torchrl_ebm.modules import HilbertEncoder, TransitionEnergy
        >>> planner = EnergyPlanner(HilbertEncoder(2, latent_dim=4, num_cells=(8,)), TransitionEnergy(4, num_cells=(8,)))
        >>> env = make_ogbench_env("pointmaze-medium-navigate")
        >>> env = env.append_transform(EnergyPlannerTransform(planner))
        >>> env.reset()["skill"].shape
        torch.Size([4])
    """

    def __init__(self, planner: EnergyPlanner):
        super().__init__(in_keys=list(planner.in_keys), out_keys=list(planner.out_keys))
        self.planner = planner

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        with torch.no_grad():
            return self.planner(next_tensordict)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        d = self.planner.planner.encoder.latent_dim
        shape = observation_spec.shape
        for key in self.out_keys:
            observation_spec[key] = Unbounded(shape=(*shape, d), dtype=torch.float32,
                                              device=observation_spec.device)
        return observation_spec
