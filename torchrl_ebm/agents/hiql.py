"""HIQL: hierarchical implicit Q-learning (Park et al., 2023; OGBench ``impls/agents/hiql.py``).

One goal-conditioned value ``V_k(s, g) = MLP_k([s, phi(s, g)])`` (an ensemble of 2 with a Polyak
target of the MLPs; ``phi`` a length-normalised 10-D goal representation shared by value, target
and low-level actor, :class:`~torchrl_ebm.modules.HIQLValue`) is fitted by expectile TD (tau 0.7,
:class:`~torchrl_ebm.objectives.GoalConditionedValueLoss`), which also trains ``phi``. Two AWR
actors read it (:class:`~torchrl_ebm.objectives.GoalConditionedAWRLoss`, advantages from the online
value):

- the low-level actor ``pi_l(a | s, phi(s, w))`` towards ``w = s_{min(t+25, end)}`` with
  ``adv = V(s', w) - V(s, w)`` (``phi`` detached: OGBench's ``low_actor_rep_grad=False``);
- the high-level actor ``pi_h(z | s, g)``, a Gaussian over representations, regressed on
  ``z = phi(s, s_{min(t+25, g)})`` for the actor goal ``g`` with ``adv = V(s_{t+25}, g) - V(s, g)``.

At test time ``z`` is the high-level mean re-normalised to ``sqrt(10)``, and the action the
low-level mean for it (:class:`~torchrl_ebm.modules.HIQLPolicy`). One Adam; the target moves towards
the pre-update value (OGBench's order). Per-task settings (alpha 10 / 10 on antmaze explore, discount 0.995 on giant
mazes, stitch / explore actor goals) come from ``task_settings.yaml``.
"""
from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from torchrl_ebm.agents.base import Agent, OfflineData
from torchrl_ebm.agents.registry import register_agent
from torchrl_ebm.modules import GoalRepresentation, HIQLPolicy, HIQLValue, make_goal_actor
from torchrl_ebm.objectives import ForeachSoftUpdate, GoalConditionedAWRLoss, GoalConditionedValueLoss
from torchrl_ebm.tasks import OGBenchTask

__all__ = ["HIQLAgent"]


def _renamed(td: TensorDictBase, prefix: str) -> dict:
    """``loss_actor`` -> ``loss_<prefix>``, ``actor/x`` -> ``<prefix>/x``."""
    return {("loss_" + prefix if k == "loss_actor" else prefix + k[len("actor"):]): v for k, v in td.items()}


@register_agent
class HIQLAgent(Agent):
    """OGBench's HIQL with its defaults.

    Examples:
        >>> agent = HIQLAgent(HIQLAgent.make_config({"model": {"hidden": [16]}}), "pointmaze-medium-navigate")
        >>> [name for name, _ in agent.policies(None)]
        ['hiql']
        >>> HIQLAgent.goal_sampling(agent.config)["subgoal_offset"]
        25
    """

    name = "hiql"
    method_names = {"hiql": "HIQL"}
    stackable = True  # the losses draw nothing
    soft_update_before_optimizer_step = True  # OGBench: the target moves towards the pre-update value
    progress_metrics = {"value": "loss_value", "low": "loss_low_actor", "high": "loss_high_actor"}
    curve_metrics = ("loss_value", "loss_low_actor", "loss_high_actor", "value/v_mean", "low_actor/adv_mean",
                     "high_actor/adv_mean", "low_actor/mse", "high_actor/mse")
    task_setting_fields = {"discount": ("loss.discount", "value_goals.discount", "actor_goals.discount"),
                           "actor_goals": ("actor_goals",), "alpha": ("loss.low_alpha", "loss.high_alpha")}

    @classmethod
    def default_config(cls) -> dict:
        return {
            "name": "hiql",
            # value goals: OGBench's mixture (current / same-trajectory future, geometric / random)
            "value_goals": {"p_current": 0.2, "p_trajectory": 0.5, "p_random": 0.3, "geometric": True,
                            "discount": 0.99},
            # high-level actor goals: a uniformly drawn future state of the same trajectory
            "actor_goals": {"p_current": 0.0, "p_trajectory": 1.0, "p_random": 0.0, "geometric": False,
                            "discount": 0.99},
            "subgoal_steps": 25,            # k: the low-level goal / high-level target is s_{t+k}
            "model": {
                "hidden": [512, 512, 512],  # every MLP's widths (recipes: the size's)
                "rep_dim": 10,              # goal representation size (length-normalised to sqrt(rep_dim))
                "value_ensemble": 2,        # value members V_k
                "const_std": True,          # both actors' sigma = 1 (OGBench's default)
                "low_actor_rep_grad": False,  # let the low actor's loss train phi too (OGBench: pixels only)
            },
            "loss": {
                "expectile": 0.7,           # tau of the value's expectile TD
                "discount": 0.99,           # gamma (0.995 on giant mazes)
                "low_alpha": 3.0,           # low-level AWR inverse temperature
                "high_alpha": 3.0,          # high-level AWR inverse temperature
                "max_weight": 100.0,        # AWR weight cap (both levels)
                "tau": 0.005,               # Polyak rate of the target value
            },
            "optim": {
                "lr": 3.0e-4,               # one Adam over everything
                "fused": True,
            },
        }

    @classmethod
    def goal_sampling(cls, config: DictConfig) -> dict:
        # low-level goal s_{min(t+k, end)}, high-level target s_{min(t+k, g)} (OGBench's HGCDataset)
        return {**super().goal_sampling(config), "subgoal_offset": int(config.subgoal_steps),
                "subgoal_key": "low_actor_goal", "subgoal_target_key": "high_actor_target"}

    def __init__(self, config: DictConfig, task: OGBenchTask | str, *, data: OfflineData | None = None,
                 device: str | torch.device = "cpu"):
        super().__init__(config, task)
        m, lc = config.model, config.loss
        ob, act, rep = self.task.observation_dim, self.task.action_dim, int(m.rep_dim)
        hidden = tuple(m.hidden)
        self.goal_rep = GoalRepresentation(ob, ob, rep_dim=rep, num_cells=hidden)
        self.value = HIQLValue(ob, self.goal_rep, num_cells=hidden, ensemble_size=int(m.value_ensemble))
        self.low_actor = make_goal_actor(ob, rep, act, num_cells=hidden, const_std=bool(m.const_std))
        self.high_actor = make_goal_actor(ob, ob, rep, num_cells=hidden, const_std=bool(m.const_std))
        self.value_loss = GoalConditionedValueLoss(self.value, expectile=lc.expectile, discount=lc.discount)
        self.low_actor_loss = GoalConditionedAWRLoss(self.low_actor, self.value, alpha=lc.low_alpha,
                                                     max_weight=lc.max_weight)
        self.low_actor_loss.set_keys(actor_goal="low_goal_rep", advantage_goal="low_actor_goal")
        self.high_actor_loss = GoalConditionedAWRLoss(self.high_actor, self.value, alpha=lc.high_alpha,
                                                      max_weight=lc.max_weight)
        self.high_actor_loss.set_keys(action="high_target_rep", actor_goal="actor_goal",
                                      next_observation="high_actor_target")
        self.target_updaters = [ForeachSoftUpdate(self.value_loss, tau=lc.tau)]

    def loss(self, batch: TensorDictBase) -> TensorDictBase:
        out = self.value_loss(batch)
        obs = batch.get("observation")
        with torch.set_grad_enabled(torch.is_grad_enabled() and bool(self.config.model.low_actor_rep_grad)):
            low_rep = self.goal_rep(obs, batch.get("low_actor_goal"))
        with torch.no_grad():
            high_target_rep = self.goal_rep(obs, batch.get("high_actor_target"))
        batch = batch.clone(False)
        batch.set("low_goal_rep", low_rep)
        batch.set("high_target_rep", high_target_rep)
        out.update(_renamed(self.low_actor_loss(batch), "low_actor"))
        out.update(_renamed(self.high_actor_loss(batch), "high_actor"))
        return out

    def policies(self, data, names=None):
        for name in names or ["hiql"]:
            yield name, HIQLPolicy(self.high_actor, self.low_actor)
