"""QRL: quasimetric RL with a latent-dynamics DDPG+BC actor (Wang et al., 2023; OGBench ``impls/agents/qrl.py``).

The value is a quasimetric ``d(s, g) = IQE(phi(s), phi(g))`` (:class:`~torchrl_ebm.modules.QuasimetricValue`:
latent 512 in 64 components of 8, LN-MLP encoder), trained to spread random pairs apart while every
transition stays within one step (:class:`~torchrl_ebm.objectives.QuasimetricValueLoss`, a Lagrangian
with eps 0.05 and a learned multiplier). A residual latent dynamics ``z' = z + f([z, a])`` is fitted in
the quasimetric (:class:`~torchrl_ebm.objectives.LatentDynamicsLoss`), and the actor maximises
``-d(z', phi(g))`` with a BC term (:class:`~torchrl_ebm.objectives.GoalConditionedDDPGBCLoss` on
:class:`~torchrl_ebm.modules.LatentDynamicsCritic`; alpha 0.003, 0.0003 on pointmaze, 0.001 on antmaze
explore, from ``task_settings.yaml``). Value goals are random dataset states; no target network; one
Adam. OGBench's MRN parameterisation and AWR variant are not implemented.
"""
from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from torchrl_ebm.agents.base import Agent, OfflineData
from torchrl_ebm.agents.registry import register_agent
from torchrl_ebm.modules import LatentDynamicsCritic, make_goal_actor, QuasimetricValue
from torchrl_ebm.objectives import GoalConditionedDDPGBCLoss, LatentDynamicsLoss, QuasimetricValueLoss
from torchrl_ebm.tasks import OGBenchTask

__all__ = ["QRLAgent"]


@register_agent
class QRLAgent(Agent):
    """OGBench's QRL (IQE, DDPG+BC) with its defaults.

    Examples:
        >>> agent = QRLAgent(QRLAgent.make_config({"model": {"hidden": [16], "latent_dim": 16}}),
        ...                  "pointmaze-medium-navigate")
        >>> [name for name, _ in agent.policies(None)]
        ['qrl']
    """

    name = "qrl"
    method_names = {"qrl": "QRL"}
    stackable = True  # with const_std the losses draw nothing
    progress_metrics = {"value": "loss_value", "dyn": "loss_dynamics", "actor": "loss_actor"}
    curve_metrics = ("loss_value", "loss_lambda", "loss_dynamics", "loss_actor", "value/d_neg_mean",
                     "value/d_pos_mean", "value/lambda", "actor/q_mean", "actor/mse")
    task_setting_fields = {"discount": ("value_goals.discount", "actor_goals.discount"),
                           "actor_goals": ("actor_goals",), "alpha": ("loss.alpha",)}

    @classmethod
    def default_config(cls) -> dict:
        return {
            "name": "qrl",
            # value goals: uniformly random dataset states (the pairs the quasimetric pushes apart)
            "value_goals": {"p_current": 0.0, "p_trajectory": 0.0, "p_random": 1.0, "geometric": True,
                            "discount": 0.99},
            # actor goals: a uniformly drawn future state of the same trajectory
            "actor_goals": {"p_current": 0.0, "p_trajectory": 1.0, "p_random": 0.0, "geometric": False,
                            "discount": 0.99},
            "model": {
                "hidden": [512, 512, 512],  # encoder, dynamics and actor MLP widths (recipes: the size's)
                "latent_dim": 512,          # quasimetric latent size (OGBench: 512 at every size)
                "dim_per_component": 8,     # IQE: coordinates per component (512 / 8 = 64 components)
                "const_std": True,          # actor sigma = 1; DDPG+BC then uses the mean
            },
            "loss": {
                "eps": 0.05,                # margin of the one-step constraint
                "alpha": 0.003,             # DDPG+BC's BC weight (per dataset: task_settings.yaml)
            },
            "optim": {
                "lr": 3.0e-4,               # one Adam over value, multiplier, dynamics and actor
                "fused": True,
            },
        }

    def __init__(self, config: DictConfig, task: OGBenchTask | str, *, data: OfflineData | None = None,
                 device: str | torch.device = "cpu"):
        super().__init__(config, task)
        m = config.model
        ob, act = self.task.observation_dim, self.task.action_dim
        hidden = tuple(m.hidden)
        self.value = QuasimetricValue(ob, num_cells=hidden, latent_dim=int(m.latent_dim),
                                      dim_per_component=int(m.dim_per_component))
        self.critic = LatentDynamicsCritic(self.value, act, num_cells=hidden)
        self.actor = make_goal_actor(ob, ob, act, num_cells=hidden, const_std=bool(m.const_std))
        self.value_loss = QuasimetricValueLoss(self.value, eps=config.loss.eps)
        self.dynamics_loss = LatentDynamicsLoss(self.critic)
        self.actor_loss = GoalConditionedDDPGBCLoss(self.actor, self.critic, alpha=config.loss.alpha,
                                                    deterministic=bool(m.const_std))

    def loss(self, batch: TensorDictBase) -> TensorDictBase:
        return self.value_loss(batch).update(self.dynamics_loss(batch)).update(self.actor_loss(batch))

    def policies(self, data, names=None):
        for name in names or ["qrl"]:
            yield name, self.actor
