import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import SoftUpdate

from torchrl_ebm.modules import HilbertEncoder
from torchrl_ebm.objectives import HilbertRepresentationLoss


def _linear_encoder(scales=(1.0, 2.0)):
    """phi_k(x) = scales[k] * x: a two-member ensemble of single linear layers, d = 2."""
    enc = HilbertEncoder(2, latent_dim=2, num_cells=(), ensemble_size=len(scales))
    with torch.no_grad():
        for k, s in enumerate(scales):
            enc.ensemble.params[k]["0", "weight"].copy_(torch.eye(2) * s)
            enc.ensemble.params[k]["0", "bias"].zero_()
    return enc


def _batch(obs, next_obs, goal, reward, terminated):
    t = lambda x: torch.tensor(x, dtype=torch.float32)  # noqa: E731
    return TensorDict(
        {"observation": t(obs), "goal": t(goal),
         "next": {"observation": t(next_obs), "reward": t(reward).unsqueeze(-1),
                  "terminated": torch.tensor(terminated).unsqueeze(-1)}},
        batch_size=[len(obs)],
    )


def _random_batch(n=16):
    return _batch(torch.randn(n, 2).tolist(), torch.randn(n, 2).tolist(), torch.randn(n, 2).tolist(),
                  [-1.0] * n, [False] * n)


def test_hand_computed_value():
    # phi_0 = x, phi_1 = 2x; gamma = 0.5, tau = 0.9.
    # sample 1: s=(0,0), s'=(1,0), g=(3,0), r=-1: V̄(s',g)=(-2,-4), V̄(s,g)=(-3,-6), q=-1+0.5*(-4)=-3,
    #   adv = -3 - (-4.5) = 1.5 >= 0 -> w=0.9; q_k = (-2, -3); terms 0.9*(1)^2, 0.9*(3)^2
    # sample 2: s=g=(3,0) (success, r=0, m=0): V=-1e-3 both; q=0; adv=1e-3 -> w=0.9; terms 0.9*1e-6 each
    # sample 3: s=(0,0), s'=(-1,0), g=(1,0): V̄(s',g)=(-2,-4), V̄(s,g)=(-1,-2), q=-3, adv=-1.5 -> w=0.1;
    #   q_k = (-2, -3); terms 0.1*(1)^2, 0.1*(1)^2
    td = _batch([[0, 0], [3, 0], [0, 0]], [[1, 0], [4, 0], [-1, 0]], [[3, 0], [3, 0], [1, 0]],
                [-1.0, 0.0, -1.0], [False, True, False])
    loss = HilbertRepresentationLoss(_linear_encoder(), expectile=0.9, discount=0.5)
    with pytest.warns(UserWarning, match="No target network updater"):
        out = loss(td)
    expected = ((0.9 + 0.9e-6 + 0.1) + (8.1 + 0.9e-6 + 0.1)) / 3
    assert math.isclose(out["loss_hilbert"].item(), expected, rel_tol=1e-6)
    assert math.isclose(out["hilbert/adv_positive"].item(), 2 / 3, rel_tol=1e-6)


def test_true_temporal_distance_is_a_fixed_point():
    """On a corridor walked towards the goal, phi(x) = x (times 1 per step) gives zero TD error (gamma=1)."""
    s = torch.arange(0.0, 8.0)
    obs = torch.stack([s, torch.zeros(8)], -1)
    goal = torch.tensor([[12.0, 0.0]]).expand(8, 2)
    td = TensorDict({"observation": obs, "goal": goal,
                     "next": {"observation": obs + torch.tensor([1.0, 0.0]), "reward": -torch.ones(8, 1),
                              "terminated": torch.zeros(8, 1, dtype=torch.bool)}}, [8])
    loss = HilbertRepresentationLoss(_linear_encoder((1.0, 1.0)), discount=1.0)
    SoftUpdate(loss, tau=0.005)
    assert loss(td)["loss_hilbert"].item() < 1e-10


def test_gradients_reach_online_encoder_only_and_input_untouched():
    torch.manual_seed(0)
    enc = HilbertEncoder(2, latent_dim=4, num_cells=(8,))
    loss = HilbertRepresentationLoss(enc)
    SoftUpdate(loss, tau=0.005)
    td = _random_batch()
    before = td.clone()
    loss(td)["loss_hilbert"].backward()
    assert (td == before).all()
    assert set(td.keys(True)) == set(before.keys(True))
    online = dict(loss.encoder_network_params.items(True, True))
    # V depends on phi(s) - phi(g) only, so neither the output layer's bias nor the shift of the
    # LayerNorm feeding it (it only adds W c to that bias) gets a gradient
    last_layer = max(int(k[-2]) for k in online)
    output_bias = [k for k in online if k[-1] == "bias" and int(k[-2]) in (last_layer, last_layer - 1)]
    assert len(output_bias) == 2
    for k, p in online.items():
        if k in output_bias:
            assert p.grad is None or p.grad.abs().max() < 1e-6
        else:
            assert p.grad is not None and p.grad.abs().sum() > 0, k
    online = list(online.values())
    assert all(p.grad is None for p in loss.target_encoder_network_params.values(True, True))
    # the optimiser sees each parameter once and never the targets
    params = list(loss.parameters())
    assert len(params) == len({id(p) for p in params}) == len(online)
    # parameters are the encoder's own (training the loss trains the module users keep)
    assert {id(p) for p in enc.parameters()} == {id(p) for p in params}


def test_vmap_equals_loop():
    torch.manual_seed(1)
    enc = HilbertEncoder(2, latent_dim=4, num_cells=(8,))
    loss = HilbertRepresentationLoss(enc)
    SoftUpdate(loss, tau=0.005)
    td = _random_batch()
    a = loss(td)
    enc.ensemble.use_vmap = False
    b = loss(td)
    torch.testing.assert_close(a["loss_hilbert"], b["loss_hilbert"])


def test_set_keys():
    loss = HilbertRepresentationLoss(_linear_encoder())
    SoftUpdate(loss, tau=0.005)
    td = _random_batch()
    ref = loss(td)["loss_hilbert"]
    loss.set_keys(observation="obs", goal="g")
    renamed = td.rename_key_("observation", "obs").rename_key_("goal", "g")
    renamed.rename_key_(("next", "observation"), ("next", "obs"))
    torch.testing.assert_close(loss(renamed)["loss_hilbert"], ref)
    assert ("next", "obs") in loss.in_keys
    with pytest.raises(ValueError):
        loss.set_keys(not_a_key="x")


def test_state_dict_round_trip_and_soft_update():
    torch.manual_seed(2)
    a = HilbertRepresentationLoss(HilbertEncoder(2, latent_dim=4, num_cells=(8,)))
    updater = SoftUpdate(a, tau=0.5)
    with torch.no_grad():
        for p in a.encoder_network_params.values(True, True):
            p.add_(1.0)
    target_before = a.target_encoder_network_params.clone()
    updater.step()
    for (k, t0), t1, p in zip(target_before.items(True, True), a.target_encoder_network_params.values(True, True),
                              a.encoder_network_params.values(True, True)):
        torch.testing.assert_close(t1, 0.5 * t0 + 0.5 * p.data)
    b = HilbertRepresentationLoss(HilbertEncoder(2, latent_dim=4, num_cells=(8,)))
    SoftUpdate(b, tau=0.5)
    b.load_state_dict(a.state_dict())
    td = _random_batch()
    torch.testing.assert_close(a(td)["loss_hilbert"], b(td)["loss_hilbert"])


def test_training_on_a_chain_learns_temporal_distance():
    """A few hundred steps on a 1-D chain: latent distance becomes monotone in step distance."""
    torch.manual_seed(3)
    n = 10
    enc = HilbertEncoder(1, latent_dim=4, num_cells=(32,))
    loss = HilbertRepresentationLoss(enc, discount=0.9)
    up = SoftUpdate(loss, tau=0.05)
    opt = torch.optim.Adam(loss.parameters(), lr=3e-3)
    for _ in range(600):
        s = torch.randint(0, n - 1, (128,))
        g = torch.minimum(s + torch.randint(1, n, (128,)), torch.tensor(n - 1))
        g = torch.where(torch.rand(128) < 0.2, s, g)
        success = (g == s).unsqueeze(-1)
        nxt = torch.where(s == g, s, s + 1)
        td = TensorDict({"observation": s.float().unsqueeze(-1), "goal": g.float().unsqueeze(-1),
                         "next": {"observation": nxt.float().unsqueeze(-1), "reward": success.float() - 1,
                                  "terminated": success}}, [128])
        opt.zero_grad()
        loss(td)["loss_hilbert"].backward()
        opt.step()
        up.step()
    with torch.no_grad():
        z = enc.encode(torch.arange(n).float().unsqueeze(-1))
        d = (z - z[0]).norm(dim=-1)
    assert (d[1:] > d[:-1]).all()
