"""The goal-conditioned IQL value and critic losses of OGBench's GCIQL (``impls/agents/gciql.py``)."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import dispatch, TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from torchrl_ebm.objectives.expectile import expectile_loss
from torchrl_ebm.objectives.goal_value import ensemble_values

__all__ = ["GoalConditionedIQLLoss"]


class GoalConditionedIQLLoss(LossModule):
    """OGBench GCIQL's ``value_loss`` and ``critic_loss`` on the value goal ``g``:

        loss_value  = E[ L_tau( min_k Q̄_k(s, a, g) - V(s, g) ) ],           L_tau(u) = |tau - 1(u < 0)| u^2
        loss_qvalue = E[ sum_k ( Q_k(s, a, g) - (r + gamma (1 - d) V(s', g)) )^2 ],

    with ``Q̄`` the Polyak target of the critic ensemble (stepped from the pre-update critic, OGBench's order)
    and ``V(s', g)`` the *online* value, read without gradient. Rewards and terminations are the
    relabelled ones (0 / -1 and ``g == s``, OGBench's ``gc_negative``).

    torchrl's :class:`~torchrl.objectives.IQLLoss` has the same two terms for ``V(s)`` / ``Q(s, a)``
    (with ``loss_function="l2"``); it is not used because one tensordict there carries one goal for
    value, critic and actor, while OGBench trains the critic on value goals and the actor on actor goals
    (a different draw), and its actor term is AWR only (GCIQL's default actor is DDPG+BC:
    :class:`~torchrl_ebm.objectives.GoalConditionedDDPGBCLoss`).

    Args:
        value_network: reads ``observation``, ``goal``; writes ``state_value`` (``[B, 1]`` or an
            ensemble of one, ``[1, B, 1]``); trained by ``loss_value``.
        qvalue_network: reads ``observation``, ``goal``, ``action``; writes ``state_action_value``
            ``[E, B, 1]`` in a ``[E, B]`` tensordict (:class:`~torchrl_ebm.modules.EnsembleValue`);
            trained by ``loss_qvalue``; gets a target copy.

    Keyword Args:
        expectile: tau (OGBench GCIQL: 0.9).
        discount: gamma (OGBench: 0.99; 0.995 on giant mazes).

    Returns ``loss_value``, ``loss_qvalue`` and ``value/v_mean``, ``value/v_min``, ``value/v_max``,
    ``qvalue/target_mean``, ``qvalue/q_mean``.

    Examples:
        >>> from torchrl_ebm.modules import EnsembleValue
        >>> value = EnsembleValue(4, in_keys=["observation", "goal"], out_key="state_value", num_cells=(8,),
        ...                       ensemble_size=1)
        >>> critic = EnsembleValue(6, in_keys=["observation", "goal", "action"], out_key="state_action_value",
        ...                        num_cells=(8,))
        >>> loss = GoalConditionedIQLLoss(value, critic)
        >>> from torchrl.objectives import SoftUpdate
        >>> updater = SoftUpdate(loss, tau=0.005)  # call updater.step() after each optimiser step
        >>> td = TensorDict({"observation": torch.randn(6, 2), "goal": torch.randn(6, 2), "action": torch.zeros(6, 2),
        ...     "next": {"observation": torch.randn(6, 2), "reward": -torch.ones(6, 1),
        ...              "terminated": torch.zeros(6, 1, dtype=torch.bool)}}, [6])
        >>> sorted(k for k in loss(td).keys() if k.startswith("loss"))
        ['loss_qvalue', 'loss_value']
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys (``next_*`` under ``"next"``; the values are what the networks write)."""

        observation: NestedKey = "observation"
        goal: NestedKey = "goal"
        action: NestedKey = "action"
        reward: NestedKey = "reward"
        terminated: NestedKey = "terminated"
        state_value: NestedKey = "state_value"
        state_action_value: NestedKey = "state_action_value"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = ["loss_value", "loss_qvalue", "value/v_mean", "value/v_min", "value/v_max", "qvalue/target_mean",
                "qvalue/q_mean"]

    value_network: TensorDictModuleBase
    value_network_params: TensorDictParams
    target_value_network_params: TensorDictParams  # torchrl's annotation (unused: V has no target)
    qvalue_network: TensorDictModuleBase
    qvalue_network_params: TensorDictParams
    target_qvalue_network_params: TensorDictParams

    def __init__(self, value_network: TensorDictModuleBase, qvalue_network: TensorDictModuleBase, *,
                 expectile: float = 0.9, discount: float = 0.99):
        super().__init__()
        if not 0.0 < expectile < 1.0:
            raise ValueError(f"expectile must be in (0, 1), got {expectile}")
        if not 0.0 < discount <= 1.0:
            raise ValueError(f"discount must be in (0, 1], got {discount}")
        self.convert_to_functional(value_network, "value_network")
        self.convert_to_functional(qvalue_network, "qvalue_network", create_target_params=True)
        self.register_buffer("expectile", torch.tensor(float(expectile)))
        self.register_buffer("discount", torch.tensor(float(discount)))

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @property
    def in_keys(self):
        k = self.tensor_keys
        return [k.observation, ("next", k.observation), k.goal, k.action, ("next", k.reward), ("next", k.terminated)]

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        obs, goal, action = tensordict.get(k.observation), tensordict.get(k.goal), tensordict.get(k.action)
        b = obs.shape[:1]
        reward = tensordict.get(("next", k.reward)).reshape(-1).to(obs.dtype)
        mask = 1.0 - tensordict.get(("next", k.terminated)).reshape(-1).to(obs.dtype)
        sa = TensorDict({k.observation: obs, k.goal: goal, k.action: action}, batch_size=b)
        with torch.no_grad():
            target_q = ensemble_values(self.qvalue_network, self.target_qvalue_network_params, sa,
                                       k.state_action_value).min(0).values
            next_v = ensemble_values(self.value_network, self.value_network_params,
                                     TensorDict({k.observation: tensordict.get(("next", k.observation)), k.goal: goal},
                                                batch_size=b), k.state_value).mean(0)
            td_target = reward + self.discount * mask * next_v
        v = ensemble_values(self.value_network, self.value_network_params,
                            TensorDict({k.observation: obs, k.goal: goal}, batch_size=b), k.state_value).mean(0)
        diff = target_q - v
        loss_value = expectile_loss(diff, self.expectile).mean()
        q = ensemble_values(self.qvalue_network, self.qvalue_network_params, sa, k.state_action_value)  # [E, B]
        loss_qvalue = ((q - td_target) ** 2).sum(0).mean()
        v = v.detach()
        return TensorDict({"loss_value": loss_value, "loss_qvalue": loss_qvalue, "value/v_mean": v.mean(),
                           "value/v_min": v.min(), "value/v_max": v.max(), "qvalue/target_mean": td_target.mean(),
                           "qvalue/q_mean": q.detach().mean()}, batch_size=[])
