"""CRL's contrastive critic loss (binary NCE over the batch), as in OGBench's ``impls/agents/crl.py``."""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import dispatch, TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from torchrl_ebm.objectives.functional import swap_params

__all__ = ["ContrastiveCriticLoss"]


class ContrastiveCriticLoss(LossModule):
    """Contrastive RL's critic (Eysenbach et al., 2022; OGBench's ``contrastive_loss``): every row's
    ``(s_i, a_i)`` is classified against every row's value goal ``g_j``,

        logits_k[i, j] = <phi_k(s_i, a_i), psi_k(g_j)> / sqrt(d),
        loss_critic    = mean_{k, i, j} BCE(logits_k[i, j], 1(i = j)),

    binary NCE: the diagonal pairs (``g_i`` a future state of ``s_i``'s trajectory, geometric offsets)
    are positives, the ``B - 1`` others in each row negatives. No reward, no bootstrap, no target
    network. torchrl has no contrastive critic loss, hence this one.

    Args:
        critic_network: reads ``observation``, ``action``, ``goal``; returns ``phi``, ``psi``
            ``[E, B, d]`` (:class:`~torchrl_ebm.modules.BilinearCritic`); trained.

    Returns ``loss_critic`` and ``critic/binary_accuracy``, ``critic/categorical_accuracy``,
    ``critic/logits_pos``, ``critic/logits_neg`` (OGBench's diagnostics, logits averaged over members).

    Examples:
        >>> from torchrl_ebm.modules import BilinearCritic
        >>> loss = ContrastiveCriticLoss(BilinearCritic(2, 2, num_cells=(8,), latent_dim=4))
        >>> td = TensorDict(observation=torch.randn(6, 2), action=torch.zeros(6, 2), goal=torch.randn(6, 2),
        ...                 batch_size=[6])
        >>> loss(td)["loss_critic"].shape
        torch.Size([])
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys: what the loss reads (the goal is the value goal)."""

        observation: NestedKey = "observation"
        action: NestedKey = "action"
        goal: NestedKey = "goal"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = ["loss_critic", "critic/binary_accuracy", "critic/categorical_accuracy", "critic/logits_pos",
                "critic/logits_neg"]

    critic_network: TensorDictModuleBase
    critic_network_params: TensorDictParams
    target_critic_network_params: TensorDictParams

    def __init__(self, critic_network: TensorDictModuleBase):
        super().__init__()
        self.convert_to_functional(critic_network, "critic_network")

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @property
    def in_keys(self):
        k = self.tensor_keys
        return [k.observation, k.action, k.goal]

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        obs = tensordict.get(k.observation)
        inputs = TensorDict({"observation": obs, "action": tensordict.get(k.action), "goal": tensordict.get(k.goal)},
                            batch_size=obs.shape[:1])
        with swap_params(self.critic_network_params, self.critic_network):
            out = self.critic_network(inputs)
        phi, psi = out.get("phi"), out.get("psi")
        if phi.dim() == 2:  # an ensemble of one written without its dim
            phi, psi = phi.unsqueeze(0), psi.unsqueeze(0)
        logits = torch.einsum("eik,ejk->eij", phi, psi) / math.sqrt(phi.shape[-1])  # [E, B, B]
        eye = torch.eye(logits.shape[-1], dtype=logits.dtype, device=logits.device)
        loss = F.binary_cross_entropy_with_logits(logits, eye.expand_as(logits))
        with torch.no_grad():
            mean = logits.mean(0)
            off = 1.0 - eye
            return TensorDict({
                "loss_critic": loss,
                "critic/binary_accuracy": ((mean > 0) == eye.bool()).float().mean(),
                "critic/categorical_accuracy": (mean.argmax(1) == torch.arange(mean.shape[0], device=mean.device)).float().mean(),
                "critic/logits_pos": (mean * eye).sum() / eye.sum(),
                "critic/logits_neg": (mean * off).sum() / off.sum().clamp_min(1.0),
            }, batch_size=[])
