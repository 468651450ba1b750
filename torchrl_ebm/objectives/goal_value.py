"""The goal-conditioned implicit value loss (OGBench's GCIVL value; HILP's with a plain MLP value)."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import dispatch, TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from torchrl_ebm.objectives.expectile import implicit_value_loss
from torchrl_ebm.objectives.functional import swap_params

__all__ = ["GoalConditionedValueLoss", "ensemble_values"]


def ensemble_values(network: TensorDictModuleBase, params: TensorDictBase | None, td: TensorDictBase,
                    key: NestedKey) -> torch.Tensor:
    """``[E, B]`` values of an ensemble network (``[E, B, 1]`` in a ``[E, B]`` tensordict, or ``[B, 1]``:
    an ensemble of one), with ``params`` swapped in (``None``: its own)."""
    if params is None:
        out = network(td.copy())
    else:
        with swap_params(params, network):
            out = network(td.copy())
    v = out[key]
    return (v if out.batch_dims > td.batch_dims else v.unsqueeze(0)).squeeze(-1)


class GoalConditionedValueLoss(LossModule):
    """OGBench GCIVL's ``value_loss``: expectile TD learning of an ensemble ``V_k(s, g)`` with a Polyak
    target ``V̄`` (:func:`~torchrl_ebm.objectives.implicit_value_loss`, the same as HILP's Hilbert
    value loss with a plain MLP in place of ``-||phi(s) - phi(g)||``). torchrl's ``IQLLoss`` learns
    ``V(s)`` from a Q-network; this is the action-free, goal-conditioned value of OGBench.

    Args:
        value_network: reads ``observation``, ``goal``; writes ``state_value`` ``[E, B, 1]`` in a
            ``[E, B]`` tensordict (:class:`~torchrl_ebm.modules.EnsembleValue`); gets a target copy.

    Keyword Args:
        expectile: tau (OGBench GCIVL: 0.9).
        discount: gamma (OGBench: 0.99; 0.995 on giant mazes).

    Reads ``observation``, ``("next", "observation")``, ``goal``, ``("next", "reward")``,
    ``("next", "terminated")`` (as :class:`~torchrl_ebm.data.GoalConditionedReplayBuffer` writes them).
    Returns ``loss_value`` and ``value/v_mean``, ``value/v_min``, ``value/v_max``, ``value/adv_mean``.

    Examples:
        >>> from torchrl_ebm.modules import EnsembleValue
        >>> value = EnsembleValue(4, in_keys=["observation", "goal"], out_key="state_value", num_cells=(8,))
        >>> from torchrl.objectives import SoftUpdate
        >>> loss = GoalConditionedValueLoss(value)
        >>> updater = SoftUpdate(loss, tau=0.005)  # call updater.step() after each optimiser step
        >>> td = TensorDict({"observation": torch.randn(6, 2), "goal": torch.randn(6, 2),
        ...     "next": {"observation": torch.randn(6, 2), "reward": -torch.ones(6, 1),
        ...              "terminated": torch.zeros(6, 1, dtype=torch.bool)}}, [6])
        >>> loss(td)["loss_value"].shape
        torch.Size([])
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys (``next_*`` under ``"next"``; ``state_value`` is what the network writes)."""

        observation: NestedKey = "observation"
        goal: NestedKey = "goal"
        reward: NestedKey = "reward"
        terminated: NestedKey = "terminated"
        state_value: NestedKey = "state_value"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = ["loss_value", "value/v_mean", "value/v_min", "value/v_max", "value/adv_mean"]

    value_network: TensorDictModuleBase
    value_network_params: TensorDictParams
    target_value_network_params: TensorDictParams

    def __init__(self, value_network: TensorDictModuleBase, *, expectile: float = 0.9, discount: float = 0.99):
        super().__init__()
        if not 0.0 < expectile < 1.0:
            raise ValueError(f"expectile must be in (0, 1), got {expectile}")
        if not 0.0 < discount <= 1.0:
            raise ValueError(f"discount must be in (0, 1], got {discount}")
        self.convert_to_functional(value_network, "value_network", create_target_params=True)
        self.register_buffer("expectile", torch.tensor(float(expectile)))
        self.register_buffer("discount", torch.tensor(float(discount)))

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @property
    def in_keys(self):
        k = self.tensor_keys
        return [k.observation, ("next", k.observation), k.goal, ("next", k.reward), ("next", k.terminated)]

    def _values(self, params, observation, goal) -> torch.Tensor:
        k = self.tensor_keys
        td = TensorDict({k.observation: observation, k.goal: goal}, batch_size=observation.shape[:1])
        return ensemble_values(self.value_network, params, td, k.state_value)

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        obs, next_obs, goal = tensordict.get(k.observation), tensordict.get(("next", k.observation)), tensordict.get(k.goal)
        reward = tensordict.get(("next", k.reward)).reshape(-1).to(obs.dtype)
        mask = 1.0 - tensordict.get(("next", k.terminated)).reshape(-1).to(obs.dtype)
        with torch.no_grad():
            target_next_v = self._values(self.target_value_network_params, next_obs, goal)  # [E, B]
            target_v = self._values(self.target_value_network_params, obs, goal)
        v = self._values(self.value_network_params, obs, goal)
        loss, adv = implicit_value_loss(v, target_v, target_next_v, reward, mask, discount=self.discount,
                                        expectile=self.expectile)
        v = v.detach()
        return TensorDict({"loss_value": loss, "value/v_mean": v.mean(), "value/v_min": v.min(),
                           "value/v_max": v.max(), "value/adv_mean": adv.mean()}, batch_size=[])
