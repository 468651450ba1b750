"""GCIQL: goal-conditioned implicit Q-learning with a DDPG+BC (default) or AWR actor (OGBench ``impls/agents/gciql.py``).

A value ``V(s, g)`` (one LN-MLP) and a critic ``Q_k(s, a, g)`` (an ensemble of 2, with a Polyak target)
are fitted by IQL on value goals (:class:`~torchrl_ebm.objectives.GoalConditionedIQLLoss`: expectile
regression of ``V`` towards ``min_k Q̄_k``, TD of ``Q`` towards ``r + gamma V(s', g)``); the actor on
actor goals by DDPG+BC (:class:`~torchrl_ebm.objectives.GoalConditionedDDPGBCLoss`, BC weight
``alpha``) or, with ``loss.actor_loss=awr``, by AWR on ``min_k Q_k - V``
(:class:`~torchrl_ebm.objectives.GoalConditionedAWRLoss`). One Adam over all; the target critic moves
from the pre-update parameters (OGBench's order: its ``target_update`` reads the parameters the
gradient was taken at). OGBench's per-dataset alpha (0.003 on pointmaze, 0.3 on
antmaze, 0.01 on antmaze explore), discount 0.995 on giant mazes and stitch / explore actor goals
come from ``task_settings.yaml`` when the run's task is known.
"""
from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from torchrl_ebm.agents.base import Agent, OfflineData
from torchrl_ebm.agents.registry import register_agent
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.modules import EnsembleValue, make_goal_actor
from torchrl_ebm.objectives import (ForeachSoftUpdate, GoalConditionedAWRLoss, GoalConditionedDDPGBCLoss,
                                    GoalConditionedIQLLoss)
from torchrl_ebm.tasks import OGBenchTask

__all__ = ["GCIQLAgent"]


@register_agent
class GCIQLAgent(Agent):
    """OGBench's GCIQL with its defaults.

    Examples:
        >>> agent = GCIQLAgent(GCIQLAgent.make_config({"model": {"hidden": [16]}}), "pointmaze-medium-navigate")
        >>> [name for name, _ in agent.policies(None)]
        ['gciql']
        >>> GCIQLAgent.task_settings("pointmaze-medium-navigate")
        {'loss.alpha': 0.003}
    """

    name = "gciql"
    method_names = {"gciql": "GCIQL"}
    stackable = True  # with const_std (the default) the losses draw nothing (a learned std: one seed per run)
    soft_update_before_optimizer_step = True  # OGBench: the target moves towards the pre-update critic
    progress_metrics = {"value": "loss_value", "q": "loss_qvalue", "actor": "loss_actor"}
    curve_metrics = ("loss_value", "loss_qvalue", "loss_actor", "value/v_mean", "qvalue/q_mean", "actor/q_mean",
                     "actor/mse")
    task_setting_fields = {"discount": ("loss.discount", "value_goals.discount", "actor_goals.discount"),
                           "actor_goals": ("actor_goals",), "alpha": ("loss.alpha",)}

    @classmethod
    def default_config(cls) -> dict:
        return {
            "name": "gciql",
            # value goals: OGBench's mixture (current / same-trajectory future, geometric / random)
            "value_goals": {"p_current": 0.2, "p_trajectory": 0.5, "p_random": 0.3, "geometric": True,
                            "discount": 0.99},
            # actor goals: a uniformly drawn future state of the same trajectory
            "actor_goals": {"p_current": 0.0, "p_trajectory": 1.0, "p_random": 0.0, "geometric": False,
                            "discount": 0.99},
            "model": {
                "hidden": [512, 512, 512],  # value, critic and actor MLP widths (recipes: the size's)
                "critic_ensemble": 2,       # critic members Q_k (the min is taken)
                "const_std": True,          # actor sigma = 1 (OGBench's default); DDPG+BC then uses the mean
            },
            "loss": {
                "expectile": 0.9,           # tau of the value's expectile regression
                "discount": 0.99,           # gamma of the critic's TD target (0.995 on giant mazes)
                "actor_loss": "ddpgbc",     # ddpgbc (OGBench's default) | awr
                "alpha": 0.3,               # DDPG+BC: BC weight; AWR: inverse temperature (per dataset)
                "max_weight": 100.0,        # AWR weight cap
                "tau": 0.005,               # Polyak rate of the target critic
            },
            "optim": {
                "lr": 3.0e-4,               # one Adam over value, critic and actor
                "fused": True,
            },
        }

    @classmethod
    def filter_task_settings(cls, settings: dict, config: DictConfig) -> dict:
        # OGBench's per-dataset alpha is the DDPG+BC weight; the AWR variant keeps its own temperature
        if config.loss.actor_loss != "ddpgbc":
            settings = {k: v for k, v in settings.items() if k != "loss.alpha"}
        return settings

    def __init__(self, config: DictConfig, task: OGBenchTask | str, *, data: OfflineData | None = None,
                 device: str | torch.device = "cpu"):
        super().__init__(config, task)
        m, lc = config.model, config.loss
        if lc.actor_loss not in ("ddpgbc", "awr"):
            raise OGBenchInputError(f"agent.loss.actor_loss must be 'ddpgbc' or 'awr', got {lc.actor_loss!r}")
        ob, act = self.task.observation_dim, self.task.action_dim
        hidden = tuple(m.hidden)
        self.value = EnsembleValue(2 * ob, in_keys=["observation", "goal"], out_key="state_value",
                                   num_cells=hidden, ensemble_size=1)
        self.critic = EnsembleValue(2 * ob + act, in_keys=["observation", "goal", "action"],
                                    out_key="state_action_value", num_cells=hidden, ensemble_size=int(m.critic_ensemble))
        self.actor = make_goal_actor(ob, ob, act, num_cells=hidden, const_std=bool(m.const_std))
        self.iql_loss = GoalConditionedIQLLoss(self.value, self.critic, expectile=lc.expectile, discount=lc.discount)
        if lc.actor_loss == "ddpgbc":
            self.actor_loss = GoalConditionedDDPGBCLoss(self.actor, self.critic, alpha=lc.alpha,
                                                        deterministic=bool(m.const_std))
        else:
            self.actor_loss = GoalConditionedAWRLoss(self.actor, self.value, self.critic, alpha=lc.alpha,
                                                     max_weight=lc.max_weight)
        self.target_updaters = [ForeachSoftUpdate(self.iql_loss, tau=lc.tau)]

    def loss(self, batch: TensorDictBase) -> TensorDictBase:
        return self.iql_loss(batch).update(self.actor_loss(batch))

    def policies(self, data, names=None):
        for name in names or ["gciql"]:
            yield name, self.actor
