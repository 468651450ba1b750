"""Goal-conditioned behaviour cloning (OGBench's GCBC): maximise log pi(a | s, g) for dataset actions."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import dispatch
from tensordict.utils import NestedKey
from torchrl.modules import ProbabilisticActor
from torchrl.objectives import LossModule

from torchrl_ebm.objectives.functional import swap_params

__all__ = ["GoalConditionedBCLoss"]


class GoalConditionedBCLoss(LossModule):
    """OGBench's GCBC actor loss: ``loss_actor = -E[log pi(a | s, g)]`` over dataset transitions,
    with ``g`` the batch's actor goal (OGBench GCBC: a uniformly drawn future state of the same
    trajectory). torchrl has no goal-conditioned BC loss (its BC-style losses are sequence models
    or carry an RL term), hence this one.

    Args:
        actor_network: a ``ProbabilisticActor`` reading ``observation`` and ``goal``
            (:func:`~torchrl_ebm.modules.make_goal_actor`); its parameters are trained.

    Reads ``observation``, ``action`` and ``actor_goal`` (handed to the actor under its ``goal``
    key; rename any of them with :meth:`set_keys`). Returns ``loss_actor`` and detached
    diagnostics ``actor/log_prob``, ``actor/mse`` (of the mean action, per action dimension as OGBench
    logs it) and ``actor/std``.

    Examples:
        >>> from torchrl_ebm.modules import make_goal_actor
        >>> loss = GoalConditionedBCLoss(make_goal_actor(2, 2, 2, num_cells=(8,)))
        >>> td = TensorDict({"observation": torch.zeros(4, 2), "actor_goal": torch.ones(4, 2),
        ...                  "action": torch.zeros(4, 2)}, [4])
        >>> out = loss(td)
        >>> round(out["loss_actor"].item(), 2)  # mean ~0, sigma 1: log(2 pi) = 1.8379 for a 2-D action
        1.84
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys: what the loss reads (``goal`` is where the actor reads its goal)."""

        observation: NestedKey = "observation"
        action: NestedKey = "action"
        actor_goal: NestedKey = "actor_goal"
        goal: NestedKey = "goal"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = ["loss_actor", "actor/log_prob", "actor/mse", "actor/std"]

    actor_network: ProbabilisticActor
    actor_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams

    def __init__(self, actor_network: ProbabilisticActor):
        super().__init__()
        self.convert_to_functional(actor_network, "actor_network")

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @property
    def in_keys(self):
        k = self.tensor_keys
        return [k.observation, k.actor_goal, k.action]

    def _actor_terms(self, tensordict: TensorDictBase, weight: torch.Tensor | None = None) -> dict:
        """``loss_actor = -E[w log pi(a | s, g)]`` (``w = 1``: plain BC) with ``actor/*`` diagnostics."""
        k = self.tensor_keys
        obs, action = tensordict.get(k.observation), tensordict.get(k.action)
        inputs = TensorDict({k.observation: obs, k.goal: tensordict.get(k.actor_goal)}, batch_size=obs.shape[:1])
        with swap_params(self.actor_network_params, self.actor_network):
            dist = self.actor_network.get_dist(inputs)
        log_prob = dist.log_prob(action)
        mean = dist.mean if hasattr(dist, "mean") else dist.base_dist.loc
        return {
            "loss_actor": -(log_prob if weight is None else weight * log_prob).mean(),
            "actor/log_prob": log_prob.detach().mean(),
            "actor/mse": ((mean.detach() - action) ** 2).mean(),  # OGBench: mean over rows and action dims
            "actor/std": dist.base_dist.scale.detach().mean() if hasattr(dist, "base_dist")
            else torch.tensor(float("nan")),
        }

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return TensorDict(self._actor_terms(tensordict), batch_size=[])
