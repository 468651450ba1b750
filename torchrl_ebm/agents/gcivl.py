"""GCIVL: goal-conditioned implicit V-learning with an AWR actor (OGBench ``impls/agents/gcivl.py``).

The value ``V_k(s, g)`` (an ensemble of 2 LN-MLPs with a Polyak target) is fitted by expectile TD
(:class:`~torchrl_ebm.objectives.GoalConditionedValueLoss`) on value goals drawn from OGBench's
mixture; the actor by AWR with ``adv = V(s', g) - V(s, g)``
(:class:`~torchrl_ebm.objectives.GoalConditionedAWRLoss`) on actor goals (uniform future states).
One Adam over both; the target moves towards the pre-update value (OGBench's order: its
``target_update`` reads the parameters the gradient was taken at).

OGBench's per-task settings (``task_settings.yaml``: discount 0.995 on giant mazes, stitch / explore
actor goals) apply when the run's task is known, beneath any field the run sets itself.
"""
from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from torchrl_ebm.agents.base import Agent, OfflineData
from torchrl_ebm.agents.registry import register_agent
from torchrl_ebm.modules import EnsembleValue, make_goal_actor
from torchrl_ebm.objectives import ForeachSoftUpdate, GoalConditionedAWRLoss, GoalConditionedValueLoss
from torchrl_ebm.tasks import OGBenchTask

__all__ = ["GCIVLAgent"]


@register_agent
class GCIVLAgent(Agent):
    """OGBench's GCIVL with its defaults.

    Examples:
        >>> agent = GCIVLAgent(GCIVLAgent.make_config({"model": {"hidden": [16]}}), "pointmaze-medium-navigate")
        >>> [name for name, _ in agent.policies(None)]
        ['gcivl']
    """

    name = "gcivl"
    method_names = {"gcivl": "GCIVL"}
    stackable = True  # the losses draw no random numbers
    soft_update_before_optimizer_step = True  # OGBench: the target moves towards the pre-update value
    progress_metrics = {"value": "loss_value", "actor": "loss_actor"}
    curve_metrics = ("loss_value", "loss_actor", "value/v_mean", "value/adv_mean", "actor/weight_mean", "actor/mse")
    task_setting_fields = {"discount": ("loss.discount", "value_goals.discount", "actor_goals.discount"),
                           "actor_goals": ("actor_goals",), "alpha": ("loss.alpha",)}

    @classmethod
    def default_config(cls) -> dict:
        return {
            "name": "gcivl",
            # value goals: OGBench's mixture (current / same-trajectory future, geometric / random)
            "value_goals": {"p_current": 0.2, "p_trajectory": 0.5, "p_random": 0.3, "geometric": True,
                            "discount": 0.99},
            # actor goals: a uniformly drawn future state of the same trajectory
            "actor_goals": {"p_current": 0.0, "p_trajectory": 1.0, "p_random": 0.0, "geometric": False,
                            "discount": 0.99},
            "model": {
                "hidden": [512, 512, 512],  # value and actor MLP widths (recipes: the size's)
                "value_ensemble": 2,        # value members V_k (the min over members bootstraps)
                "const_std": True,          # actor sigma = 1 (OGBench's default)
            },
            "loss": {
                "expectile": 0.9,           # tau of the value's expectile TD
                "discount": 0.99,           # gamma (0.995 on giant mazes, with the goals' discount: task_settings.yaml)
                "alpha": 10.0,              # AWR inverse temperature
                "max_weight": 100.0,        # AWR weight cap
                "tau": 0.005,               # Polyak rate of the target value
            },
            "optim": {
                "lr": 3.0e-4,               # one Adam over value and actor
                "fused": True,
            },
        }

    def __init__(self, config: DictConfig, task: OGBenchTask | str, *, data: OfflineData | None = None,
                 device: str | torch.device = "cpu"):
        super().__init__(config, task)
        m, lc = config.model, config.loss
        ob, act = self.task.observation_dim, self.task.action_dim
        self.value = EnsembleValue(2 * ob, in_keys=["observation", "goal"], out_key="state_value",
                                   num_cells=tuple(m.hidden), ensemble_size=int(m.value_ensemble))
        self.actor = make_goal_actor(ob, ob, act, num_cells=tuple(m.hidden), const_std=bool(m.const_std))
        self.value_loss = GoalConditionedValueLoss(self.value, expectile=lc.expectile, discount=lc.discount)
        self.actor_loss = GoalConditionedAWRLoss(self.actor, self.value, alpha=lc.alpha, max_weight=lc.max_weight)
        self.target_updaters = [ForeachSoftUpdate(self.value_loss, tau=lc.tau)]

    def loss(self, batch: TensorDictBase) -> TensorDictBase:
        return self.value_loss(batch).update(self.actor_loss(batch))

    def policies(self, data, names=None):
        for name in names or ["gcivl"]:
            yield name, self.actor
