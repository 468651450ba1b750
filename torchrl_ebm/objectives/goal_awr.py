"""The goal-conditioned AWR actor loss of OGBench's GCIVL: advantages from a learned V(s, g)."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import dispatch, TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.modules import ProbabilisticActor
from torchrl.objectives import LossModule

from torchrl_ebm.objectives.goal_value import ensemble_values

__all__ = ["GoalConditionedAWRLoss"]


class GoalConditionedAWRLoss(LossModule):
    """OGBench GCIVL's ``actor_loss``: advantage-weighted regression on the actor goal ``g``,

        adv = mean_k V_k(s', g) - mean_k V_k(s, g),   w = min(exp(alpha * adv), 100),
        loss_actor = -E[w * log pi(a | s, g)],

    with the *online* value (read, never trained here: the value network is a submodule used under
    ``no_grad``). torchrl's ``IQLLoss`` weights by ``Q(s, a) - V(s)``; GCIVL has no Q, hence this one.

    Args:
        actor_network: a ``ProbabilisticActor`` reading ``observation`` and ``goal``
            (:func:`~torchrl_ebm.modules.make_goal_actor`); trained.
        value_network: the value ensemble of :class:`GoalConditionedValueLoss` (read only).

    Keyword Args:
        alpha: AWR inverse temperature (OGBench GCIVL: 10).
        max_weight: weight cap (OGBench: 100).

    Reads ``observation``, ``("next", "observation")``, ``action``, ``actor_goal``. Returns
    ``loss_actor`` and ``actor/adv_mean``, ``actor/weight_mean``, ``actor/log_prob``, ``actor/mse``.

    Examples:
        >>> from torchrl_ebm.modules import EnsembleValue, make_goal_actor
        >>> value = EnsembleValue(4, in_keys=["observation", "goal"], out_key="state_value", num_cells=(8,))
        >>> loss = GoalConditionedAWRLoss(make_goal_actor(2, 2, 2, num_cells=(8,)), value)
        >>> td = TensorDict({"observation": torch.randn(5, 2), "actor_goal": torch.randn(5, 2),
        ...     "action": torch.zeros(5, 2), "next": {"observation": torch.randn(5, 2)}}, [5])
        >>> loss(td)["loss_actor"].shape
        torch.Size([])
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys (``goal`` is where the networks read the goal; ``state_value`` what V writes)."""

        observation: NestedKey = "observation"
        action: NestedKey = "action"
        actor_goal: NestedKey = "actor_goal"
        goal: NestedKey = "goal"
        state_value: NestedKey = "state_value"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = ["loss_actor", "actor/adv_mean", "actor/weight_mean", "actor/log_prob", "actor/mse"]

    actor_network: ProbabilisticActor
    actor_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams

    def __init__(self, actor_network: ProbabilisticActor, value_network: TensorDictModuleBase, *,
                 alpha: float = 10.0, max_weight: float = 100.0):
        super().__init__()
        self.convert_to_functional(actor_network, "actor_network")
        self.value = value_network  # read under no_grad only (trained by the value loss)
        self.register_buffer("alpha", torch.tensor(float(alpha)))
        self.register_buffer("max_weight", torch.tensor(float(max_weight)))

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @property
    def in_keys(self):
        k = self.tensor_keys
        return [k.observation, ("next", k.observation), k.action, k.actor_goal]

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        obs, next_obs = tensordict.get(k.observation), tensordict.get(("next", k.observation))
        goal, action = tensordict.get(k.actor_goal), tensordict.get(k.action)
        b = obs.shape[0]
        with torch.no_grad():
            inputs = TensorDict({k.observation: torch.cat([obs, next_obs]), k.goal: torch.cat([goal, goal])},
                                batch_size=[2 * b])
            v, next_v = ensemble_values(self.value, None, inputs,
                                        k.state_value).mean(0).split(b)
            adv = next_v - v
            weight = torch.exp(self.alpha * adv).clamp_max(self.max_weight)
        with self.actor_network_params.to_module(self.actor_network):
            dist = self.actor_network.get_dist(TensorDict({k.observation: obs, k.goal: goal}, batch_size=[b]))
        log_prob = dist.log_prob(action)
        mean = dist.mean if hasattr(dist, "mean") else dist.base_dist.loc
        return TensorDict({
            "loss_actor": -(weight * log_prob).mean(),
            "actor/adv_mean": adv.mean(),
            "actor/weight_mean": weight.mean(),
            "actor/log_prob": log_prob.detach().mean(),
            "actor/mse": ((mean.detach() - action) ** 2).sum(-1).mean(),
        }, batch_size=[])
