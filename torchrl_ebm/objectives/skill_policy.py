"""HILP's skill policy loss: IQL on the intrinsic reward <phi(s') - phi(s), z> with an AWR actor."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import dispatch, TensorDictModule
from tensordict.utils import NestedKey
from torchrl.modules import ProbabilisticActor
from torchrl.objectives import LossModule

from torchrl_ebm.modules.hilbert import HilbertEncoder
from torchrl_ebm.objectives.expectile import expectile_loss
from torchrl_ebm.objectives.functional import swap_params

__all__ = ["SkillPolicyLoss", "sample_unit_skills"]


def sample_unit_skills(batch: int, dim: int, *, device=None, generator: torch.Generator | None = None) -> torch.Tensor:
    """``[batch, dim]`` skills uniform on the unit sphere (normalised standard Gaussians)."""
    z = torch.randn(batch, dim, device=device, generator=generator)
    return z / z.norm(dim=-1, keepdim=True).clamp_min(1e-12)


class SkillPolicyLoss(LossModule):
    """Trains HILP's skill-conditioned actor, critic and value with a frozen Hilbert encoder.

    HILP's ``loss_fn`` (skill part). For each batch element a fresh unit skill
    ``z ~ Uniform(S^{d-1})`` (HILP ``master``) and the intrinsic reward
    ``r = <phi(s') - phi(s), z>`` with phi = member 0 of the *online* encoder under
    ``no_grad`` (no gradient reaches the encoder):

    - value (IQL V-step): ``adv = min_k Q̄_k(s, z, a) - V(s, z)``,
      ``loss_value = E[|tau - 1(adv < 0)| adv^2]``, tau = 0.9;
    - critic: ``y = r + gamma * V(s', z)`` (no done mask, as HILP),
      ``loss_qvalue = E[sum_k (Q_k(s, z, a) - y)^2]``;
    - actor (AWR): ``w = min(exp(beta * (min_k Q̄_k - V)), 100)``, beta = 10,
      ``loss_actor = -E[w * log pi(a | s, z)]``.

    Q̄ is the Polyak target critic (``SoftUpdate``, tau 0.005); V and Q̄ are detached wherever
    they are not the term's own network. The critic ensemble is on the leading dimension
    (``state_action_value [E, B, 1]``, as torchrl's ``IQLLoss``); a critic returning ``[B, 1]`` is
    an ensemble of one. The encoder is a submodule (it moves and is saved with the loss) that is
    only read under ``no_grad``: no gradient reaches it (HILP trains it with the representation loss).

    Args:
        actor_network: ``ProbabilisticActor`` reading ``observation``, ``skill``.
        qvalue_network: TensorDictModule ``(observation, skill, action) -> state_action_value``,
            ``[E, B, 1]`` for an ensemble returning a ``[E, B]`` tensordict
            (:func:`~torchrl_ebm.modules.make_skill_critic`), or ``[B, 1]``.
        value_network: TensorDictModule ``(observation, skill) -> state_value [B, 1]``.
        encoder: the (frozen here) :class:`~torchrl_ebm.modules.HilbertEncoder`.

    Keyword Args:
        expectile: IQL value expectile (HILP: 0.9).
        temperature: AWR inverse temperature beta (HILP: 10).
        max_weight: AWR weight cap (HILP: 100).
        discount: gamma (HILP: 0.99).
        skills: ``"sample"`` (default): draw fresh unit skills for every batch, whatever the batch
            holds under ``skill`` (data collected by a planner or the HILP policy carries its own
            skills, which must not change the objective); ``"from_batch"``: train on the batch's
            ``skill`` (drawn by the caller, e.g. per seed outside a vmapped update), an error if absent.

    Reads ``observation``, ``("next", "observation")``, ``action`` (and ``skill`` with
    ``skills="from_batch"``). Returns ``loss_value``,
    ``loss_qvalue``, ``loss_actor`` and ``skill/*`` diagnostics.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.objectives import SoftUpdate
        >>> from torchrl_ebm.modules import make_skill_actor, make_skill_critic, make_skill_value
        >>> enc = HilbertEncoder(2, latent_dim=4, num_cells=(8,))
        >>> loss = SkillPolicyLoss(make_skill_actor(2, 4, 2, num_cells=(8,)),
        ...     make_skill_critic(2, 4, 2, num_cells=(8,)), make_skill_value(2, 4, num_cells=(8,)), enc)
        >>> updater = SoftUpdate(loss, tau=0.005)
        >>> td = TensorDict({"observation": torch.randn(5, 2), "action": torch.rand(5, 2),
        ...     "next": {"observation": torch.randn(5, 2)}}, [5])
        >>> sorted(k for k in loss(td).keys() if k.startswith("loss_"))
        ['loss_actor', 'loss_qvalue', 'loss_value']
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys (``skill`` is what the networks read the sampled skill from;
        ``state_action_value`` / ``state_value`` what the critic / value write)."""

        observation: NestedKey = "observation"
        action: NestedKey = "action"
        skill: NestedKey = "skill"
        state_action_value: NestedKey = "state_action_value"
        state_value: NestedKey = "state_value"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = [
        "loss_value",
        "loss_qvalue",
        "loss_actor",
        "skill/reward_mean",
        "skill/reward_std",
        "skill/v_mean",
        "skill/q_mean",
        "skill/adv_mean",
        "skill/awr_weight_mean",
        "skill/log_prob",
        "skill/action_std",
    ]

    actor_network: ProbabilisticActor
    actor_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams
    qvalue_network: TensorDictModule
    qvalue_network_params: TensorDictParams
    target_qvalue_network_params: TensorDictParams
    value_network: TensorDictModule
    value_network_params: TensorDictParams
    target_value_network_params: TensorDictParams

    def __init__(
        self,
        actor_network: ProbabilisticActor,
        qvalue_network: TensorDictModule,
        value_network: TensorDictModule,
        encoder: HilbertEncoder,
        *,
        expectile: float = 0.9,
        temperature: float = 10.0,
        max_weight: float = 100.0,
        discount: float = 0.99,
        skills: str = "sample",
    ):
        super().__init__()
        if not 0.0 < expectile < 1.0:
            raise ValueError(f"expectile must be in (0, 1), got {expectile}")
        if skills not in ("sample", "from_batch"):
            raise ValueError(f"skills must be 'sample' or 'from_batch', got {skills!r}")
        self.skills = skills
        self.convert_to_functional(actor_network, "actor_network")
        self.convert_to_functional(qvalue_network, "qvalue_network", create_target_params=True)
        self.convert_to_functional(value_network, "value_network")
        self.encoder = encoder  # read under no_grad only (trained by the representation loss)
        self.skill_dim = encoder.latent_dim
        self.register_buffer("expectile", torch.tensor(float(expectile)))
        self.register_buffer("temperature", torch.tensor(float(temperature)))
        self.register_buffer("max_weight", torch.tensor(float(max_weight)))
        self.register_buffer("discount", torch.tensor(float(discount)))

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    @property
    def in_keys(self):
        """What the networks read (less the skill, unless ``skills="from_batch"``), plus the next observation."""
        k, keys = self.tensor_keys, []
        for net in (self.actor_network, self.qvalue_network, self.value_network):
            for key in net.in_keys:
                if key not in keys and (key != k.skill or self.skills == "from_batch"):
                    keys.append(key)
        for key in (k.observation, ("next", k.observation), k.action):
            if key not in keys:
                keys.append(key)
        return keys

    def _inputs(self, observation, skill, action=None) -> TensorDict:
        k = self.tensor_keys
        td = TensorDict({k.observation: observation, k.skill: skill}, batch_size=observation.shape[:1])
        if action is not None:
            td.set(k.action, action)
        return td

    def _q(self, params, td) -> torch.Tensor:
        """``[E, B]`` values of the critic ensemble (E = 1 for a critic without an ensemble dim)."""
        with swap_params(params, self.qvalue_network):
            out = self.qvalue_network(td.copy())
        q = out[self.tensor_keys.state_action_value]
        return (q if out.batch_dims > td.batch_dims else q.unsqueeze(0)).squeeze(-1)

    def _v(self, td) -> torch.Tensor:
        with swap_params(self.value_network_params, self.value_network):
            return self.value_network(td.copy())[self.tensor_keys.state_value].squeeze(-1)

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        obs, next_obs, action = (
            tensordict.get(k.observation),
            tensordict.get(("next", k.observation)),
            tensordict.get(k.action),
        )
        if self.skills == "from_batch":
            skill = tensordict.get(k.skill, None)
            if skill is None:
                raise KeyError(f"SkillPolicyLoss(skills='from_batch') needs the batch's {k.skill!r} key")
        else:
            skill = sample_unit_skills(obs.shape[0], self.skill_dim, device=obs.device)
        with torch.no_grad():
            phi = self.encoder.encode(torch.cat([obs, next_obs]))
            phi_s, phi_next = phi.split(obs.shape[0])
            reward = ((phi_next - phi_s) * skill).sum(-1)

        cur = self._inputs(obs, skill, action)
        with torch.no_grad():
            target_q = self._q(self.target_qvalue_network_params, cur).min(0).values
            next_v = self._v(self._inputs(next_obs, skill))
            y = reward + self.discount * next_v

        v = self._v(cur)
        adv_v = target_q - v
        loss_value = expectile_loss(adv_v, self.expectile).mean()

        q = self._q(self.qvalue_network_params, cur)
        loss_qvalue = ((q - y) ** 2).sum(0).mean()

        adv = (target_q - v.detach()).detach()
        weight = torch.exp(self.temperature * adv).clamp_max(self.max_weight)
        with swap_params(self.actor_network_params, self.actor_network):
            dist = self.actor_network.get_dist(cur.copy())
        log_prob = dist.log_prob(action)
        loss_actor = -(weight * log_prob).mean()

        return TensorDict(
            {
                "loss_value": loss_value,
                "loss_qvalue": loss_qvalue,
                "loss_actor": loss_actor,
                "skill/reward_mean": reward.mean(),
                "skill/reward_std": reward.std(correction=0),
                "skill/v_mean": v.detach().mean(),
                "skill/q_mean": q.detach().mean(),
                "skill/adv_mean": adv.mean(),
                "skill/awr_weight_mean": weight.mean(),
                "skill/log_prob": log_prob.detach().mean(),
                "skill/action_std": dist.base_dist.scale.detach().mean()
                if hasattr(dist, "base_dist")
                else torch.tensor(float("nan")),
            },
            batch_size=[],
        )
