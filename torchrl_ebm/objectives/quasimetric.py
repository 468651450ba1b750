"""QRL's objectives: the quasimetric value with its Lagrangian constraint, and the latent dynamics (OGBench ``qrl.py``)."""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import dispatch
from tensordict.utils import NestedKey
from torch import nn
from torchrl.objectives import LossModule

from torchrl_ebm.modules.quasimetric import LatentDynamicsCritic, QuasimetricValue

__all__ = ["QuasimetricValueLoss", "LatentDynamicsLoss"]


class QuasimetricValueLoss(LossModule):
    """Quasimetric RL's value objective (Wang et al., 2023; OGBench's ``value_loss``): push the
    quasimetric ``d`` apart on random pairs while keeping every transition within one step,

        max_d E_{s, g random}[d(s, g)]   s.t.  E_{(s, s')}[relu(d(s, s') - 1)^2] <= eps,

    as OGBench's Lagrangian with a softened objective:

        loss_value  = E[100 softplus(5 - d(s, g) / 100)] + sg(lambda) E[relu(d(s, s') - 1)^2],
        loss_lambda = lambda (eps - sg(E[relu(d(s, s') - 1)^2])),    lambda = exp(log_lambda),

    so that gradient descent on ``log_lambda`` is dual ascent (lambda grows while the constraint is
    violated). ``g`` is the batch's value goal (OGBench QRL: a uniformly random dataset state). torchrl
    has no quasimetric loss, hence this one.

    Args:
        value_network: a :class:`~torchrl_ebm.modules.QuasimetricValue`; trained.

    Keyword Args:
        eps: the constraint's margin (OGBench: 0.05).
        lambda_init: initial multiplier (OGBench's ``LogParam``: 1).

    Returns ``loss_value``, ``loss_lambda`` and ``value/d_neg_mean``, ``value/d_pos_mean``,
    ``value/d_pos_loss``, ``value/lambda``.

    Examples:
        >>> from torchrl_ebm.modules import QuasimetricValue
        >>> loss = QuasimetricValueLoss(QuasimetricValue(2, num_cells=(8,), latent_dim=16))
        >>> td = TensorDict({"observation": torch.randn(4, 2), "goal": torch.randn(4, 2),
        ...                  "next": {"observation": torch.randn(4, 2)}}, [4])
        >>> sorted(k for k in loss(td).keys() if k.startswith("loss"))
        ['loss_lambda', 'loss_value']
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys (``goal``: the random value goal; ``s'`` under ``"next"``)."""

        observation: NestedKey = "observation"
        goal: NestedKey = "goal"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = ["loss_value", "loss_lambda", "value/d_neg_mean", "value/d_pos_mean", "value/d_pos_loss",
                "value/lambda"]

    def __init__(self, value_network: QuasimetricValue, *, eps: float = 0.05, lambda_init: float = 1.0):
        super().__init__()
        if eps <= 0:
            raise ValueError(f"eps must be > 0, got {eps}")
        if lambda_init <= 0:
            raise ValueError(f"lambda_init must be > 0, got {lambda_init}")
        self.value = value_network
        self.log_lambda = nn.Parameter(torch.tensor(float(lambda_init)).log())
        self.register_buffer("eps", torch.tensor(float(eps)))

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @property
    def in_keys(self):
        k = self.tensor_keys
        return [k.observation, ("next", k.observation), k.goal]

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        obs, next_obs, goal = tensordict.get(k.observation), tensordict.get(("next", k.observation)), tensordict.get(k.goal)
        b = obs.shape[0]
        latents = self.value.encode(torch.cat([obs, next_obs, goal]))  # one encoder pass
        z, z_next, z_goal = latents.split(b)
        d_neg = self.value.distance(z, z_goal)
        d_pos = self.value.distance(z, z_next)
        d_neg_loss = (100.0 * F.softplus(5.0 - d_neg / 100.0)).mean()
        d_pos_loss = F.relu(d_pos - 1.0).pow(2).mean()
        lam = self.log_lambda.exp()
        return TensorDict({
            "loss_value": d_neg_loss + lam.detach() * d_pos_loss,
            "loss_lambda": lam * (self.eps - d_pos_loss.detach()),
            "value/d_neg_mean": d_neg.detach().mean(), "value/d_pos_mean": d_pos.detach().mean(),
            "value/d_pos_loss": d_pos_loss.detach(), "value/lambda": lam.detach(),
        }, batch_size=[])


class LatentDynamicsLoss(LossModule):
    """QRL's latent dynamics (OGBench's ``dynamics_loss``): the predicted next latent
    ``phi(s) + f([phi(s), a])`` is brought to ``phi(s')`` in the quasimetric, both ways,

        loss_dynamics = E[d(phi(s'), z_pred) + d(z_pred, phi(s'))] / 2,

    training ``f`` and the encoder ``phi``. (The DDPG+BC actor then maximises ``-d(z_pred, phi(g))``
    through :class:`~torchrl_ebm.modules.LatentDynamicsCritic`.)

    Args:
        critic: a :class:`~torchrl_ebm.modules.LatentDynamicsCritic` (its value and dynamics); trained.

    Returns ``loss_dynamics``.

    Examples:
        >>> from torchrl_ebm.modules import LatentDynamicsCritic, QuasimetricValue
        >>> critic = LatentDynamicsCritic(QuasimetricValue(2, num_cells=(8,), latent_dim=16), 2, num_cells=(8,))
        >>> td = TensorDict({"observation": torch.randn(4, 2), "action": torch.zeros(4, 2),
        ...                  "next": {"observation": torch.randn(4, 2)}}, [4])
        >>> bool(LatentDynamicsLoss(critic)(td)["loss_dynamics"] >= 0)
        True
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys (``s'`` under ``"next"``)."""

        observation: NestedKey = "observation"
        action: NestedKey = "action"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = ["loss_dynamics"]

    def __init__(self, critic: LatentDynamicsCritic):
        super().__init__()
        self.critic = critic

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @property
    def in_keys(self):
        k = self.tensor_keys
        return [k.observation, ("next", k.observation), k.action]

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        obs, next_obs = tensordict.get(k.observation), tensordict.get(("next", k.observation))
        value = self.critic.value
        z, z_next = value.encode(torch.cat([obs, next_obs])).split(obs.shape[0])
        pred = self.critic.predict(z, tensordict.get(k.action))
        loss = (value.distance(z_next, pred) + value.distance(pred, z_next)).mean() / 2
        return TensorDict({"loss_dynamics": loss}, batch_size=[])
