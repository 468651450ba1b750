"""CRL: contrastive RL with a DDPG+BC actor (OGBench ``impls/agents/crl.py``, Eysenbach et al., 2022).

The critic ``Q_k(s, a, g) = phi_k(s, a)^T psi_k(g) / sqrt(512)`` (an ensemble of 2 bilinear LN-MLPs,
:class:`~torchrl_ebm.modules.BilinearCritic`) is a classifier of "``g`` is a future state of
``(s, a)``", trained by binary NCE over the batch (:class:`~torchrl_ebm.objectives.ContrastiveCriticLoss`)
on value goals drawn geometrically (gamma 0.99) from the same trajectory; its logit is read as
``log Q``. The actor is trained by DDPG+BC on actor goals
(:class:`~torchrl_ebm.objectives.GoalConditionedDDPGBCLoss`, BC weight ``alpha``: OGBench's 0.1, 0.03
on pointmaze, 0.003 on antmaze explore, from ``task_settings.yaml``). No target network; one Adam.
OGBench's AWR variant of CRL (a second, state-only contrastive value) is not implemented.
"""
from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from torchrl_ebm.agents.base import Agent, OfflineData
from torchrl_ebm.agents.registry import register_agent
from torchrl_ebm.modules import BilinearCritic, make_goal_actor
from torchrl_ebm.objectives import ContrastiveCriticLoss, GoalConditionedDDPGBCLoss
from torchrl_ebm.tasks import OGBenchTask

__all__ = ["CRLAgent"]


@register_agent
class CRLAgent(Agent):
    """OGBench's CRL with its defaults.

    Examples:
        >>> agent = CRLAgent(CRLAgent.make_config({"model": {"hidden": [16], "latent_dim": 8}}),
        ...                  "pointmaze-medium-navigate")
        >>> [name for name, _ in agent.policies(None)]
        ['crl']
    """

    name = "crl"
    method_names = {"crl": "CRL"}
    stackable = True  # with const_std the losses draw nothing
    progress_metrics = {"critic": "loss_critic", "actor": "loss_actor"}
    curve_metrics = ("loss_critic", "loss_actor", "critic/categorical_accuracy", "critic/logits_pos",
                     "critic/logits_neg", "actor/q_mean", "actor/mse")
    task_setting_fields = {"discount": ("value_goals.discount", "actor_goals.discount"),
                           "actor_goals": ("actor_goals",), "alpha": ("loss.alpha",)}

    @classmethod
    def default_config(cls) -> dict:
        return {
            "name": "crl",
            # value goals: a future state of the same trajectory at a geometric offset (gamma 0.99)
            "value_goals": {"p_current": 0.0, "p_trajectory": 1.0, "p_random": 0.0, "geometric": True,
                            "discount": 0.99},
            # actor goals: a uniformly drawn future state of the same trajectory
            "actor_goals": {"p_current": 0.0, "p_trajectory": 1.0, "p_random": 0.0, "geometric": False,
                            "discount": 0.99},
            "model": {
                "hidden": [512, 512, 512],  # phi, psi and actor MLP widths (recipes: the size's)
                "latent_dim": 512,          # d of phi and psi (OGBench: 512 at every size)
                "critic_ensemble": 2,       # critic members (the min is taken by the actor)
                "const_std": True,          # actor sigma = 1; DDPG+BC then uses the mean
            },
            "loss": {
                "alpha": 0.1,               # DDPG+BC's BC weight (per dataset: task_settings.yaml)
            },
            "optim": {
                "lr": 3.0e-4,               # one Adam over critic and actor
                "fused": True,
            },
        }

    def __init__(self, config: DictConfig, task: OGBenchTask | str, *, data: OfflineData | None = None,
                 device: str | torch.device = "cpu"):
        super().__init__(config, task)
        m = config.model
        ob, act = self.task.observation_dim, self.task.action_dim
        self.critic = BilinearCritic(ob, act, num_cells=tuple(m.hidden), latent_dim=int(m.latent_dim),
                                     ensemble_size=int(m.critic_ensemble))
        self.actor = make_goal_actor(ob, ob, act, num_cells=tuple(m.hidden), const_std=bool(m.const_std))
        self.critic_loss = ContrastiveCriticLoss(self.critic)
        self.actor_loss = GoalConditionedDDPGBCLoss(self.actor, self.critic, alpha=config.loss.alpha,
                                                    deterministic=bool(m.const_std))

    def loss(self, batch: TensorDictBase) -> TensorDictBase:
        return self.critic_loss(batch).update(self.actor_loss(batch))

    def policies(self, data, names=None):
        for name in names or ["crl"]:
            yield name, self.actor
