import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase, TensorDictModule, TensorDictSequential
from tensordict.nn.distributions import AddStateIndependentNormalScale
from torch import nn
from torchrl.modules import IndependentNormal, ProbabilisticActor, ValueOperator
from torchrl.objectives import SoftUpdate

import torchrl_ebm.objectives.skill_policy as skill_policy
from torchrl_ebm.modules import HilbertEncoder, make_skill_actor, make_skill_critic, make_skill_value
from torchrl_ebm.objectives import sample_unit_skills, SkillPolicyLoss


def _identity_encoder():
    enc = HilbertEncoder(2, latent_dim=2, num_cells=(), ensemble_size=2)
    with torch.no_grad():
        for k in range(2):
            enc.ensemble.params[k]["0", "weight"].copy_(torch.eye(2))
            enc.ensemble.params[k]["0", "bias"].zero_()
    return enc


class _Cat(nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, *xs):
        return self.net(torch.cat(xs, -1))


class _EnsembleCritic(TensorDictModuleBase):
    """Two critics from one Linear's two outputs, the ensemble on the leading dim: ``[E, B, 1]``."""

    in_keys = ["observation", "skill", "action"]
    out_keys = ["state_action_value"]

    def __init__(self, lin):
        super().__init__()
        self.lin = lin

    def forward(self, td):
        q = self.lin(torch.cat([td.get(k) for k in self.in_keys], -1))  # [B, E]
        return TensorDict({"state_action_value": q.movedim(-1, 0).unsqueeze(-1)}, [q.shape[-1], *td.batch_size])


def _hand_networks():
    """V(s, z) = s_x;  Q_k(s, z, a) = (k + 1) * a_x;  pi(. | s, z) = N(0, I)."""
    v_lin = nn.Linear(4, 1)
    q_lin = nn.Linear(6, 2)
    loc_lin = nn.Linear(4, 2)
    with torch.no_grad():
        for lin in (v_lin, q_lin, loc_lin):
            lin.weight.zero_()
            lin.bias.zero_()
        v_lin.weight[0, 0] = 1.0
        q_lin.weight[0, 4] = 1.0
        q_lin.weight[1, 4] = 2.0
    value = ValueOperator(_Cat(v_lin), in_keys=["observation", "skill"], out_keys=["state_value"])
    critic = _EnsembleCritic(q_lin)
    actor = ProbabilisticActor(
        TensorDictSequential(
            TensorDictModule(_Cat(loc_lin), in_keys=["observation", "skill"], out_keys=["loc_raw"]),
            TensorDictModule(AddStateIndependentNormalScale(2), in_keys=["loc_raw"], out_keys=["loc", "scale"]),
        ),
        in_keys=["loc", "scale"],
        distribution_class=IndependentNormal,
    )
    return actor, critic, value


def _batch(n=1, obs=None, next_obs=None, action=None):
    return TensorDict({"observation": obs if obs is not None else torch.randn(n, 2),
                       "action": action if action is not None else torch.rand(n, 2) * 2 - 1,
                       "next": {"observation": next_obs if next_obs is not None else torch.randn(n, 2)}}, [n])


def test_hand_computed_value(monkeypatch):
    # s=(1,0), s'=(2,0), a=(0.5,0), z=(1,0); gamma=0.5, tau=0.9, beta=10.
    # r = <s'-s, z> = 1; Q̄ = (0.5, 1.0) -> min 0.5; V(s)=1 -> adv=-0.5 -> loss_value = 0.1 * 0.25
    # y = 1 + 0.5 * V(s') = 2 -> loss_qvalue = (0.5-2)^2 + (1-2)^2 = 3.25
    # w = exp(-5); log pi(a) = -0.25/2 - log(2 pi) -> loss_actor = -w * log pi(a)
    monkeypatch.setattr(skill_policy, "sample_unit_skills", lambda b, d, device=None: torch.tensor([[1.0, 0.0]]))
    actor, critic, value = _hand_networks()
    loss = SkillPolicyLoss(actor, critic, value, _identity_encoder(), expectile=0.9, temperature=10.0, discount=0.5)
    SoftUpdate(loss, tau=0.005)
    td = _batch(obs=torch.tensor([[1.0, 0.0]]), next_obs=torch.tensor([[2.0, 0.0]]), action=torch.tensor([[0.5, 0.0]]))
    out = loss(td)
    assert math.isclose(out["skill/reward_mean"].item(), 1.0, rel_tol=1e-6)
    assert math.isclose(out["loss_value"].item(), 0.025, rel_tol=1e-6)
    assert math.isclose(out["loss_qvalue"].item(), 3.25, rel_tol=1e-6)
    log_pi = -0.125 - math.log(2 * math.pi)
    assert math.isclose(out["loss_actor"].item(), -math.exp(-5.0) * log_pi, rel_tol=1e-5)


def test_awr_weight_is_capped(monkeypatch):
    monkeypatch.setattr(skill_policy, "sample_unit_skills", lambda b, d, device=None: torch.tensor([[1.0, 0.0]]))
    actor, critic, value = _hand_networks()
    loss = SkillPolicyLoss(actor, critic, value, _identity_encoder(), temperature=10.0)
    SoftUpdate(loss, tau=0.005)
    # adv = min Q̄ - V = 0.9 - (-5) is large -> weight capped at 100
    out = loss(_batch(obs=torch.tensor([[-5.0, 0.0]]), next_obs=torch.tensor([[-5.0, 0.0]]),
                      action=torch.tensor([[0.9, 0.0]])))
    assert out["skill/awr_weight_mean"].item() == 100.0


def _loss(seed=0):
    torch.manual_seed(seed)
    nc = (16, 16)
    enc = HilbertEncoder(2, latent_dim=4, num_cells=nc)
    loss = SkillPolicyLoss(make_skill_actor(2, 4, 2, num_cells=nc), make_skill_critic(2, 4, 2, num_cells=nc),
                           make_skill_value(2, 4, num_cells=nc), enc)
    SoftUpdate(loss, tau=0.005)
    return loss, enc


@pytest.mark.parametrize("term, owner", [("loss_value", "value"), ("loss_qvalue", "qvalue"), ("loss_actor", "actor")])
def test_each_term_trains_only_its_network(term, owner):
    loss, enc = _loss()
    td = _batch(32)
    before = td.clone()
    out = loss(td)
    assert (td == before).all() and set(td.keys(True)) == set(before.keys(True))
    out[term].backward()
    for name in ("actor", "qvalue", "value"):
        grads = [p.grad for p in getattr(loss, f"{name}_network_params").values(True, True)]
        touched = any(g is not None and g.abs().sum() > 0 for g in grads)
        assert touched == (name == owner), (term, name)
    assert all(p.grad is None for p in loss.target_qvalue_network_params.values(True, True))
    assert all(p.grad is None for p in enc.parameters())  # phi is frozen for the skill losses


def test_the_encoder_is_read_but_never_trained_and_all_networks_train():
    loss, enc = _loss()
    params = list(loss.parameters())
    encoder = {id(p) for p in enc.parameters()}
    assert encoder <= {id(p) for p in params}  # a submodule: moved and saved with the loss
    assert len(params) == len({id(p) for p in params})
    out = loss(_batch(64))
    sum(v for k, v in out.items() if k.startswith("loss_")).backward()
    for p in params:
        assert (p.grad is None) == (id(p) in encoder)


def test_state_dict_round_trip():
    a, enc = _loss(0)
    b, _ = _loss(1)
    b.load_state_dict(a.state_dict())  # the encoder's weights included
    td = _batch(16)
    torch.manual_seed(5)
    out_a = a(td)
    torch.manual_seed(5)
    out_b = b(td)
    for k in ("loss_value", "loss_qvalue", "loss_actor"):
        torch.testing.assert_close(out_a[k], out_b[k])


def test_set_keys():
    loss, _ = _loss()
    td = _batch(8)
    torch.manual_seed(0)
    ref = loss(td)
    loss.set_keys(observation="obs", action="act")
    renamed = td.clone().rename_key_("observation", "obs").rename_key_("action", "act")
    renamed.rename_key_(("next", "observation"), ("next", "obs"))
    # the networks read the default keys: rebuild them with the new names for a full check
    with pytest.raises(KeyError):
        torch.manual_seed(0)
        loss(renamed)
    loss.set_keys(observation="observation", action="action")
    torch.manual_seed(0)
    torch.testing.assert_close(loss(td)["loss_value"], ref["loss_value"])
    with pytest.raises(ValueError):
        loss.set_keys(bogus="x")


def test_unit_skills():
    z = sample_unit_skills(1000, 32)
    torch.testing.assert_close(z.norm(dim=-1), torch.ones(1000))
    assert z.mean(0).abs().max() < 0.1


def test_skills_in_the_batch_do_not_change_the_objective_unless_asked_for():
    loss, _ = _loss()
    td = _batch(16)
    collected = td.clone().set("skill", torch.nn.functional.normalize(torch.randn(16, 4), dim=-1))
    torch.manual_seed(3)
    fresh = loss(td)
    torch.manual_seed(3)
    with_skill = loss(collected)  # a planner's / HILP policy's skills in the data are ignored
    torch.testing.assert_close(with_skill["loss_qvalue"], fresh["loss_qvalue"])
    loss.skills = "from_batch"
    given = loss(collected)
    assert not torch.allclose(given["loss_qvalue"], fresh["loss_qvalue"])
    with pytest.raises(KeyError, match="skill"):
        loss(td)
    with pytest.raises(ValueError, match="skills"):
        SkillPolicyLoss(*_hand_networks(), _identity_encoder(), skills="batch")


def test_in_keys_come_from_the_networks_and_value_keys_are_accepted_keys():
    loss, _ = _loss()
    assert loss.in_keys == ["observation", "action", ("next", "observation")]
    loss.skills = "from_batch"
    assert set(loss.in_keys) == {"observation", "skill", "action", ("next", "observation")}
    assert loss.tensor_keys.state_action_value == "state_action_value"
    assert loss.tensor_keys.state_value == "state_value"
    loss.set_keys(state_value="v")  # the value network writes state_value: renaming it breaks the read
    with pytest.raises(KeyError):
        loss(_batch(4).set("skill", torch.zeros(4, 4)))
