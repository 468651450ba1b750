"""HILP's Hilbert representation loss (expectile TD learning of V(s, g) = -||phi(s) - phi(g)||)."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import dispatch
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from torchrl_ebm.modules.hilbert import hilbert_value, HilbertEncoder
from torchrl_ebm.objectives.expectile import implicit_value_loss
from torchrl_ebm.objectives.functional import swap_params

__all__ = ["HilbertRepresentationLoss"]


class HilbertRepresentationLoss(LossModule):
    """Trains a :class:`~torchrl_ebm.modules.HilbertEncoder` so latent distances are temporal distances.

    HILP's ``compute_value_loss`` (identical to OGBench's GCIVL value loss), with
    ``V_k(s, g) = -||phi_k(s) - phi_k(g)||`` for each ensemble member k and a Polyak target
    copy ``V̄``:

    - ``q   = r + gamma * m * min_k V̄_k(s', g)``, ``v̄ = mean_k V̄_k(s, g)``, ``adv = q - v̄``
      (the weight uses target networks only);
    - per member ``q_k = r + gamma * m * V̄_k(s', g)``;
    - ``loss = sum_k E[ |tau - 1(adv < 0)| (q_k - V_k(s, g))^2 ]``, tau = 0.95,

    with ``r = ("next", "reward")`` (0 at the goal, -1 otherwise) and
    ``m = 1 - ("next", "terminated")`` as written by
    :class:`~torchrl_ebm.data.GoalConditionedReplayBuffer`. Update the target with
    :class:`~torchrl.objectives.SoftUpdate` (tau 0.005).

    Args:
        encoder: the Hilbert encoder (its parameters become ``encoder_network_params``, with a
            target copy ``target_encoder_network_params``).

    Keyword Args:
        expectile: tau (HILP: 0.95).
        discount: gamma (HILP: 0.99).

    Reads ``observation``, ``("next", "observation")``, ``goal``, ``("next", "reward")``,
    ``("next", "terminated")`` (rename with :meth:`set_keys`). Returns ``loss_hilbert`` and
    detached diagnostics ``hilbert/v_mean``, ``hilbert/v_min``, ``hilbert/v_max``,
    ``hilbert/adv_mean``, ``hilbert/adv_positive``, ``hilbert/latent_norm``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.objectives import SoftUpdate
        >>> enc = HilbertEncoder(2, latent_dim=4, num_cells=(8,))
        >>> loss = HilbertRepresentationLoss(enc)
        >>> updater = SoftUpdate(loss, tau=0.005)  # call updater.step() after each optimiser step
        >>> td = TensorDict({"observation": torch.randn(6, 2), "goal": torch.randn(6, 2),
        ...     "next": {"observation": torch.randn(6, 2), "reward": -torch.ones(6, 1),
        ...              "terminated": torch.zeros(6, 1, dtype=torch.bool)}}, [6])
        >>> loss(td)["loss_hilbert"].shape
        torch.Size([])
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys read by the loss (``next_*`` keys live under ``"next"``)."""

        observation: NestedKey = "observation"
        goal: NestedKey = "goal"
        reward: NestedKey = "reward"
        terminated: NestedKey = "terminated"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = [
        "loss_hilbert",
        "hilbert/v_mean",
        "hilbert/v_min",
        "hilbert/v_max",
        "hilbert/adv_mean",
        "hilbert/adv_positive",
        "hilbert/latent_norm",
    ]

    encoder_network: HilbertEncoder
    encoder_network_params: TensorDictParams
    target_encoder_network_params: TensorDictParams

    def __init__(self, encoder: HilbertEncoder, *, expectile: float = 0.95, discount: float = 0.99):
        super().__init__()
        if not 0.0 < expectile < 1.0:
            raise ValueError(f"expectile must be in (0, 1), got {expectile}")
        if not 0.0 < discount <= 1.0:
            raise ValueError(f"discount must be in (0, 1], got {discount}")
        self.convert_to_functional(encoder, "encoder_network", create_target_params=True)
        self.register_buffer("expectile", torch.tensor(float(expectile)))
        self.register_buffer("discount", torch.tensor(float(discount)))

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass  # no value estimator: the TD target is HILP's, computed in forward

    @property
    def in_keys(self):
        k = self.tensor_keys
        return [k.observation, ("next", k.observation), k.goal, ("next", k.reward), ("next", k.terminated)]

    def _phi(self, params: TensorDictBase, observation: torch.Tensor) -> torch.Tensor:
        with swap_params(params, self.encoder_network):
            return self.encoder_network(observation)

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        obs, next_obs, goal = tensordict.get(k.observation), tensordict.get(("next", k.observation)), tensordict.get(k.goal)
        reward = tensordict.get(("next", k.reward)).reshape(-1).to(obs.dtype)
        mask = 1.0 - tensordict.get(("next", k.terminated)).reshape(-1).to(obs.dtype)
        b = obs.shape[0]

        with torch.no_grad():
            target_phi = self._phi(self.target_encoder_network_params, torch.cat([obs, next_obs, goal]))
            t_s, t_next, t_goal = target_phi.split(b, dim=1)
            target_next_v = hilbert_value(t_next, t_goal)  # [E, B]
            target_v = hilbert_value(t_s, t_goal)

        phi = self._phi(self.encoder_network_params, torch.cat([obs, goal]))
        phi_s, phi_goal = phi.split(b, dim=1)
        v = hilbert_value(phi_s, phi_goal)  # [E, B]
        loss, adv = implicit_value_loss(v, target_v, target_next_v, reward, mask, discount=self.discount,
                                        expectile=self.expectile)

        v = v.detach()
        return TensorDict(
            {
                "loss_hilbert": loss,
                "hilbert/v_mean": v.mean(),
                "hilbert/v_min": v.min(),
                "hilbert/v_max": v.max(),
                "hilbert/adv_mean": adv.mean(),
                "hilbert/adv_positive": (adv >= 0).float().mean(),
                "hilbert/latent_norm": phi_s.detach().norm(dim=-1).mean(),
            },
            batch_size=[],
        )
