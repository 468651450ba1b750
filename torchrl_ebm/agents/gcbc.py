"""GCBC: goal-conditioned behaviour cloning, OGBench's simplest baseline (``impls/agents/gcbc.py``).

One loss, :class:`~torchrl_ebm.objectives.GoalConditionedBCLoss` (``-log pi(a | s, g)``), on actor
goals drawn uniformly from the future of the same trajectory; OGBench's ``GCActor`` (GELU MLP,
unit std); one Adam. No value function, no target network. At test time the policy is the
actor's mean for ``(observation, goal)``.
"""
from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from torchrl_ebm.agents.base import Agent, OfflineData
from torchrl_ebm.agents.registry import register_agent
from torchrl_ebm.modules import make_goal_actor
from torchrl_ebm.objectives import GoalConditionedBCLoss
from torchrl_ebm.tasks import OGBenchTask

__all__ = ["GCBCAgent"]


@register_agent
class GCBCAgent(Agent):
    """OGBench's GCBC with its defaults (GCBC has no per-task overrides in OGBench).

    Examples:
        >>> agent = GCBCAgent(GCBCAgent.make_config({"model": {"hidden": [16]}}), "pointmaze-medium-navigate")
        >>> [name for name, _ in agent.policies(None)]
        ['gcbc']
    """

    name = "gcbc"
    method_names = {"gcbc": "GCBC"}
    stackable = True  # the loss draws no random numbers
    progress_metrics = {"actor": "loss_actor", "mse": "actor/mse"}
    curve_metrics = ("loss_actor", "actor/mse", "actor/log_prob")

    @classmethod
    def default_config(cls) -> dict:
        return {
            "name": "gcbc",
            # the buffer always draws a value goal; GCBC's loss does not read it (OGBench: 0/1/0, not geometric)
            "value_goals": {"p_current": 0.0, "p_trajectory": 1.0, "p_random": 0.0, "geometric": False,
                            "discount": 0.99},
            # the actor's goal: a uniformly drawn future state of the same trajectory
            "actor_goals": {"p_current": 0.0, "p_trajectory": 1.0, "p_random": 0.0, "geometric": False,
                            "discount": 0.99},
            "model": {
                "hidden": [512, 512, 512],  # actor MLP widths (recipes: the size's)
                "const_std": True,          # sigma = 1 (OGBench's default); false: a learnable log-std
            },
            "optim": {
                "lr": 3.0e-4,               # Adam, no schedule
                "fused": True,              # torch's fused Adam kernel (same update, faster)
            },
        }

    def __init__(self, config: DictConfig, task: OGBenchTask | str, *, data: OfflineData | None = None,
                 device: str | torch.device = "cpu"):
        super().__init__(config, task)
        ob, act = self.task.observation_dim, self.task.action_dim
        self.actor = make_goal_actor(ob, ob, act, num_cells=tuple(config.model.hidden),
                                     const_std=bool(config.model.const_std))
        self.loss_module = GoalConditionedBCLoss(self.actor)

    def loss(self, batch: TensorDictBase) -> TensorDictBase:
        return self.loss_module(batch)

    def policies(self, data, names=None):
        for name in names or ["gcbc"]:
            yield name, self.actor
