"""The goal-conditioned AWR actor loss of OGBench's GCIVL (and GCIQL's ``actor_loss='awr'``)."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import dispatch, TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.modules import ProbabilisticActor

from torchrl_ebm.objectives.goal_bc import GoalConditionedBCLoss
from torchrl_ebm.objectives.goal_value import ensemble_values

__all__ = ["GoalConditionedAWRLoss"]


class GoalConditionedAWRLoss(GoalConditionedBCLoss):
    """OGBench GCIVL's ``actor_loss``: advantage-weighted regression on the actor goal ``g``,

        adv = mean_k V_k(s', g) - mean_k V_k(s, g),   w = min(exp(alpha * adv), 100),
        loss_actor = -E[w * log pi(a | s, g)],

    that is, :class:`GoalConditionedBCLoss` with per-row weights, with the *online* value (read, never
    trained here: the value network is a submodule used under ``no_grad``). With a ``qvalue_network``
    (GCIQL's AWR variant) the advantage is ``min_k Q_k(s, a, g) - mean_k V_k(s, g)`` instead, both
    online, as OGBench's. torchrl's ``IQLLoss`` weights by ``Q(s, a) - V(s)`` with its *target*
    critic and on the same goal as its value; GCIVL has no Q, hence this one.

    Args:
        actor_network: a ``ProbabilisticActor`` reading ``observation`` and ``goal``
            (:func:`~torchrl_ebm.modules.make_goal_actor`); trained.
        value_network: the value ensemble of :class:`GoalConditionedValueLoss` (read only).
        qvalue_network: optional critic writing ``state_action_value`` (read only): IQL advantages.

    Keyword Args:
        alpha: AWR inverse temperature (OGBench GCIVL: 10).
        max_weight: weight cap (OGBench: 100).

    Reads ``observation``, ``("next", "observation")``, ``action``, ``actor_goal`` (see the keys for
    HIQL's renamings). Returns
    ``loss_actor``, GCBC's ``actor/*`` diagnostics and ``actor/adv_mean``, ``actor/weight_mean``.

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
    class _AcceptedKeys(GoalConditionedBCLoss._AcceptedKeys):
        """GCBC's keys, and ``state_value``: what the value network writes."""

        state_value: NestedKey = "state_value"
        state_action_value: NestedKey = "state_action_value"
        #: where the advantage's ``s'`` is read (HIQL's high level: the subgoal target)
        next_observation: NestedKey = ("next", "observation")
        #: the goal the *value* is read on (None: ``actor_goal``; HIQL's low level: the raw goal while
        #: the actor reads its representation)
        advantage_goal: NestedKey | None = None

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = ["loss_actor", "actor/log_prob", "actor/mse", "actor/std", "actor/adv_mean", "actor/weight_mean"]

    def __init__(self, actor_network: ProbabilisticActor, value_network: TensorDictModuleBase,
                 qvalue_network: TensorDictModuleBase | None = None, *, alpha: float = 10.0, max_weight: float = 100.0):
        super().__init__(actor_network)
        self.value = value_network  # read under no_grad only (trained by the value loss)
        self.qvalue = qvalue_network  # likewise
        self.register_buffer("alpha", torch.tensor(float(alpha)))
        self.register_buffer("max_weight", torch.tensor(float(max_weight)))

    @property
    def in_keys(self):
        k = self.tensor_keys
        extra = [k.advantage_goal] if k.advantage_goal is not None else []
        return [*super().in_keys, *extra] + ([] if self.qvalue is not None else [k.next_observation])

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        obs = tensordict.get(k.observation)
        next_obs = None if self.qvalue is not None else tensordict.get(k.next_observation)
        goal, b = tensordict.get(k.actor_goal if k.advantage_goal is None else k.advantage_goal), obs.shape[0]
        with torch.no_grad():
            if self.qvalue is not None:
                inputs = TensorDict({k.observation: obs, k.goal: goal}, batch_size=[b])
                v = ensemble_values(self.value, None, inputs, k.state_value).mean(0)
                inputs.set(k.action, tensordict.get(k.action))
                adv = ensemble_values(self.qvalue, None, inputs, k.state_action_value).min(0).values - v
            else:
                inputs = TensorDict({k.observation: torch.cat([obs, next_obs]), k.goal: torch.cat([goal, goal])},
                                    batch_size=[2 * b])
                v, next_v = ensemble_values(self.value, None, inputs, k.state_value).mean(0).split(b)
                adv = next_v - v
            weight = torch.exp(self.alpha * adv).clamp_max(self.max_weight)
        return TensorDict({**self._actor_terms(tensordict, weight), "actor/adv_mean": adv.mean(),
                           "actor/weight_mean": weight.mean()}, batch_size=[])
