"""The DDPG+BC actor loss of OGBench's GCIQL, CRL and QRL: maximise a critic, stay near the data."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import dispatch, TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.modules import ProbabilisticActor

from torchrl_ebm.objectives.functional import swap_params
from torchrl_ebm.objectives.goal_bc import GoalConditionedBCLoss
from torchrl_ebm.objectives.goal_value import ensemble_values

__all__ = ["GoalConditionedDDPGBCLoss"]


class GoalConditionedDDPGBCLoss(GoalConditionedBCLoss):
    """OGBench's ``actor_loss='ddpgbc'`` (GCIQL, CRL; QRL through its latent dynamics), on the actor goal ``g``:

        a_pi = clip(mu(s, g), -1, 1)             (``const_std``; otherwise a reparameterised sample)
        q    = min_k Q_k(s, a_pi, g)
        loss_actor = -E[q] / sg(E[|q|] + 1e-6) - alpha E[log pi(a | s, g)],

    the Q term normalised by its own stop-gradient scale (OGBench: "to make the loss scale invariant"),
    ``alpha`` the BC weight (OGBench's per-dataset ``--agent.alpha``). The critic is read with its
    current parameters *detached*: the gradient reaches the actor through ``a_pi`` and never the
    critic's weights. torchrl's ``TD3BCLoss`` normalises by ``mean|Q|`` too but weights a squared-error
    BC term and trains its own critics; this loss keeps OGBench's log-likelihood BC term and leaves
    the critic to its own loss.

    Args:
        actor_network: a ``ProbabilisticActor`` reading ``observation``, ``goal``
            (:func:`~torchrl_ebm.modules.make_goal_actor`); trained.
        qvalue_network: reads ``observation``, ``goal``, ``action``; writes ``state_action_value``
            (``[E, B, 1]`` in a ``[E, B]`` tensordict, or ``[B, 1]``); read only.

    Keyword Args:
        alpha: BC weight (OGBench default: GCIQL 0.3, CRL 0.1, QRL 0.003; per dataset in its
            ``hyperparameters.sh``).
        deterministic: ``True`` (OGBench with ``const_std``) uses the clipped mean; ``False`` a
            reparameterised sample (the loss then draws random numbers).

    Reads ``observation``, ``action``, ``actor_goal``. Returns ``loss_actor``, GCBC's ``actor/*``
    diagnostics and ``actor/q_loss``, ``actor/bc_loss``, ``actor/q_mean``, ``actor/q_abs_mean``.

    Examples:
        >>> from torchrl_ebm.modules import EnsembleValue, make_goal_actor
        >>> critic = EnsembleValue(6, in_keys=["observation", "goal", "action"], out_key="state_action_value",
        ...                        num_cells=(8,))
        >>> loss = GoalConditionedDDPGBCLoss(make_goal_actor(2, 2, 2, num_cells=(8,)), critic, alpha=0.3)
        >>> td = TensorDict({"observation": torch.randn(5, 2), "actor_goal": torch.randn(5, 2),
        ...                  "action": torch.zeros(5, 2)}, [5])
        >>> loss(td)["loss_actor"].shape
        torch.Size([])
    """

    @dataclass
    class _AcceptedKeys(GoalConditionedBCLoss._AcceptedKeys):
        """GCBC's keys, and ``state_action_value``: what the critic writes."""

        state_action_value: NestedKey = "state_action_value"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = ["loss_actor", "actor/log_prob", "actor/mse", "actor/std", "actor/q_loss", "actor/bc_loss",
                "actor/q_mean", "actor/q_abs_mean"]

    def __init__(self, actor_network: ProbabilisticActor, qvalue_network: TensorDictModuleBase, *,
                 alpha: float = 0.3, deterministic: bool = True):
        super().__init__(actor_network)
        if alpha < 0:
            raise ValueError(f"alpha (the BC weight) must be >= 0, got {alpha}")
        self.qvalue = qvalue_network  # read with detached parameters (trained by its own loss)
        self.deterministic = bool(deterministic)
        self.register_buffer("alpha", torch.tensor(float(alpha)))

    def _critic(self, inputs: TensorDict) -> torch.Tensor:
        """``min_k Q_k`` ``[B]`` with the critic's parameters detached (gradients flow to the inputs)."""
        params = TensorDict.from_module(self.qvalue).detach()
        return ensemble_values(self.qvalue, params, inputs, self.tensor_keys.state_action_value).min(0).values

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        obs, goal, action = tensordict.get(k.observation), tensordict.get(k.actor_goal), tensordict.get(k.action)
        inputs = TensorDict({k.observation: obs, k.goal: goal}, batch_size=obs.shape[:1])
        with swap_params(self.actor_network_params, self.actor_network):
            dist = self.actor_network.get_dist(inputs)
        pi = dist.mean if self.deterministic else dist.rsample()
        inputs.set(k.action, pi.clamp(-1.0, 1.0))
        q = self._critic(inputs)
        q_loss = -q.mean() / (q.abs().mean().detach() + 1e-6)
        log_prob = dist.log_prob(action)
        bc_loss = -(self.alpha * log_prob).mean()
        return TensorDict({
            "loss_actor": q_loss + bc_loss,
            "actor/log_prob": log_prob.detach().mean(),
            "actor/mse": ((dist.mean.detach() - action) ** 2).mean(),  # OGBench: mean over rows and action dims
            "actor/std": dist.base_dist.scale.detach().mean(),
            "actor/q_loss": q_loss.detach(), "actor/bc_loss": bc_loss.detach(),
            "actor/q_mean": q.detach().mean(), "actor/q_abs_mean": q.detach().abs().mean(),
        }, batch_size=[])
