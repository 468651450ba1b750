import math

import pytest

import torch
from tensordict import TensorDict
from torch import nn

from torchrl_ebm.modules import ConcatInputs, HilbertEncoder, hilbert_value, make_mlp, make_skill_actor, make_skill_critic, \
    make_skill_value, StackedEnsemble


def test_mlp_layer_order_matches_ogbench():
    net = make_mlp(3, 4, (8, 8))
    kinds = [type(m).__name__ for m in net]
    assert kinds == ["Linear", "GELU", "LayerNorm", "Linear", "GELU", "LayerNorm", "FullPrecisionLinear"]
    assert all(torch.all(m.bias == 0) for m in net if isinstance(m, nn.Linear))
    no_ln = make_mlp(3, 4, (8,), layer_norm=False, activation="relu", activate_last_layer=True)
    assert [type(m).__name__ for m in no_ln] == ["Linear", "ReLU", "FullPrecisionLinear", "ReLU"]


def test_ensemble_members_differ_and_vmap_equals_loop():
    torch.manual_seed(0)
    ens = StackedEnsemble(lambda: make_mlp(3, 2, (16,)), 3)
    x = torch.randn(7, 3)
    out = ens(x)
    assert out.shape == (3, 7, 2)
    assert not torch.allclose(out[0], out[1])  # independent inits
    ens.use_vmap = False
    torch.testing.assert_close(ens(x), out)
    torch.testing.assert_close(ens.member(2, x), out[2])


def test_ensemble_parameters_are_stacked_and_trainable():
    ens = StackedEnsemble(lambda: nn.Linear(3, 2), 2)
    names = dict(ens.named_parameters())
    assert {p.shape for p in names.values()} == {torch.Size([2, 2, 3]), torch.Size([2, 2])}
    ens(torch.randn(4, 3)).sum().backward()
    assert all(p.grad is not None for p in ens.parameters())


def test_hilbert_encoder_shapes_and_value():
    enc = HilbertEncoder(2, latent_dim=8, num_cells=(16, 16), ensemble_size=2)
    obs = torch.randn(5, 2)
    z = enc(obs)
    assert z.shape == (2, 5, 8)
    torch.testing.assert_close(enc.encode(obs), z[0])
    torch.testing.assert_close(enc.encode(obs, member=1), z[1])
    td = enc.latent_module(in_key="obs", out_key="z")(TensorDict(obs=obs, batch_size=[5]))
    torch.testing.assert_close(td["z"], z[0])
    a, b = torch.tensor([[0.0, 0.0]]), torch.tensor([[3.0, 4.0]])
    assert hilbert_value(a, b).item() == -5.0
    assert math.isclose(hilbert_value(a, a).item(), -1e-3, rel_tol=1e-5)  # sqrt(max(0, 1e-6))


def test_skill_networks():
    td = TensorDict(observation=torch.randn(4, 2), skill=torch.randn(4, 8), action=torch.rand(4, 2), batch_size=[4])
    actor = make_skill_actor(2, 8, 2, num_cells=(16, 16))
    out = actor(td.clone())
    assert out["loc"].shape == (4, 2) and torch.allclose(out["scale"], torch.ones(4, 2))  # log-std init 0
    assert out["loc"].abs().max() < 0.5  # 1e-2-scaled head
    dist = actor.get_dist(td.clone())
    assert dist.log_prob(td["action"]).shape == (4,)
    q = make_skill_critic(2, 8, 2, num_cells=(16,), ensemble_size=2)(td.clone())
    assert q["state_action_value"].shape == (2, 4, 1) and q.batch_size == (2, 4)  # ensemble on the leading dim
    v = make_skill_value(2, 8, num_cells=(16,))(td.clone())
    assert v["state_value"].shape == (4, 1)


def test_member_inference_cache_follows_updates_swaps_and_copies():
    import copy

    from tensordict import TensorDict

    from torchrl_ebm.modules import HilbertEncoder

    torch.manual_seed(0)
    enc = HilbertEncoder(2, latent_dim=4, num_cells=(8,))
    x = torch.randn(5, 2)
    with_grad = enc.encode(x).detach()
    with torch.no_grad():
        torch.testing.assert_close(enc.encode(x), with_grad, rtol=0, atol=0)  # the cached copy is member 0
        twin = copy.deepcopy(enc)
        for p in enc.parameters():
            p.add_(0.1)  # an optimizer step: in place
        moved = enc.encode(x)
        assert not torch.equal(moved, with_grad)
        torch.testing.assert_close(twin.encode(x), with_grad, rtol=0, atol=0)  # a copy keeps its own weights
        other = TensorDict.from_module(twin).clone().apply_(lambda t: t.add_(1.0))
        with other.to_module(enc):  # swapped parameters (e.g. a target network) are used, not the cache
            swapped = enc.encode(x)
        with torch.enable_grad(), other.to_module(enc):
            torch.testing.assert_close(swapped, enc.encode(x).detach(), rtol=0, atol=0)
        torch.testing.assert_close(enc.encode(x), moved, rtol=0, atol=0)


def _perturbed(ens: StackedEnsemble) -> StackedEnsemble:
    with torch.no_grad():  # non-trivial LayerNorm affines and biases
        for v in ens.params.values(True, True):
            v.add_(torch.randn_like(v) * 0.3)
    return ens


@pytest.mark.parametrize("rows", [3, 64])  # 64 rows >= 2 x width: LayerNorm affines folded into the next linear
@pytest.mark.parametrize("factory, inputs", [
    (lambda: make_mlp(3, 4, (16, 16)), [(3,)]),
    (lambda: make_mlp(3, 1, (16,)), [(1,), (2,)]),  # torchrl MLP concatenates several inputs
    (lambda: ConcatInputs(make_mlp(5, 2, (16, 16))), [(2,), (3,)]),
    (lambda: make_mlp(3, 4, (16,), layer_norm=False, activation="relu", activate_last_layer=True), [(3,)]),
    (lambda: nn.Sequential(nn.Linear(3, 16, bias=False), nn.LayerNorm(16, elementwise_affine=False), nn.Tanh(),
                           nn.Linear(16, 2)), [(3,)]),
    (lambda: nn.Sequential(nn.Linear(3, 16), nn.LayerNorm(16, bias=False), nn.Linear(16, 2, bias=False)), [(3,)]),
])
def test_batched_layers_equal_vmap_values_and_gradients(factory, inputs, rows):
    torch.manual_seed(0)
    fast = _perturbed(StackedEnsemble(factory, 3))
    assert fast._program is not None  # these members run as batched matmuls
    ref = StackedEnsemble(factory, 3, batched_layers=False)
    ref.load_state_dict(fast.state_dict())
    assert ref._program is None
    xs = [torch.randn(2, rows, *shape) for shape in inputs]  # extra batch dims are kept
    out_fast, out_ref = fast(*xs), ref(*xs)
    assert out_fast.shape == out_ref.shape and out_fast.shape[:3] == (3, 2, rows)
    torch.testing.assert_close(out_fast, out_ref, rtol=1e-5, atol=1e-5)
    weights = torch.randn_like(out_ref)
    (out_fast * weights).sum().backward()
    (out_ref * weights).sum().backward()
    for (key, a), b in zip(fast.named_parameters(), ref.parameters()):
        torch.testing.assert_close(a.grad, b.grad, rtol=1e-4, atol=1e-5, msg=key)


def test_batched_layers_fall_back_to_vmap_for_other_members():
    class Scaled(nn.Module):
        def __init__(self):
            super().__init__()
            self.lin = nn.Linear(3, 2)

        def forward(self, x):
            return 2 * self.lin(x)

    for factory in (Scaled, lambda: nn.Sequential(nn.Linear(3, 4), nn.Dropout(0.0), nn.Linear(4, 2))):
        ens = StackedEnsemble(factory, 2)
        assert ens._program is None
        assert ens(torch.randn(5, 3)).shape == (2, 5, 2)


def test_plain_chain_calls_the_same_ops_and_steps_aside_for_hooks_and_autocast():
    from torchrl_ebm.modules.mlp import call_plain_chain, FullPrecisionLinear, plain_chain

    torch.manual_seed(0)
    net = make_mlp(5, 3, (16, 16))
    with torch.no_grad():
        for p in net.parameters():  # non-trivial LayerNorm affines
            p.add_(torch.randn_like(p) * 0.3)
    layers = plain_chain(net)
    assert [type(m) for m in layers] == [nn.Linear, nn.GELU, nn.LayerNorm] * 2 + [FullPrecisionLinear]
    x = torch.randn(7, 5)
    torch.testing.assert_close(call_plain_chain(layers, x), net(x), rtol=0, atol=0)  # bitwise
    # gradients through the functional ops equal the module's
    wrapped = ConcatInputs(net)
    a, b = x[:, :2].clone().requires_grad_(), x[:, 2:].clone().requires_grad_()
    wrapped(a, b).square().sum().backward()
    grads = [p.grad.clone() for p in net.parameters()]
    net.zero_grad()
    net(torch.cat([a, b], -1)).square().sum().backward()
    for g, p in zip(grads, net.parameters()):
        torch.testing.assert_close(g, p.grad, rtol=0, atol=0)
    # a hook is honoured: the module itself runs
    calls = []
    handle = net[0].register_forward_hook(lambda m, i, o: calls.append(1))
    assert call_plain_chain(layers, x) is None
    wrapped(a, b)
    assert calls == [1]
    handle.remove()
    with torch.autocast("cpu", dtype=torch.bfloat16):  # FullPrecisionLinear's rule needs the module
        assert call_plain_chain(layers, x) is None
        assert wrapped(a, b).dtype == torch.float32
    # not plain: a parametrized layer, dropout
    assert plain_chain(nn.Sequential(nn.Linear(2, 2), nn.Dropout())) is None
    assert plain_chain(nn.utils.parametrizations.spectral_norm(nn.Linear(2, 2))) is None
    # a replaced net is re-read
    wrapped.net = nn.Linear(5, 1)
    assert wrapped(a, b).shape == (7, 1)


def test_member_inference_runs_the_plain_chain_bitwise():
    torch.manual_seed(0)
    enc = HilbertEncoder(2, latent_dim=4, num_cells=(8, 8))
    _perturbed(enc.ensemble)
    x = torch.randn(5, 2)
    with_grad = enc.encode(x, member=1).detach()
    with torch.no_grad():
        torch.testing.assert_close(enc.encode(x, member=1), with_grad, rtol=0, atol=0)
        assert enc.ensemble._inference_members[1][2] is not None  # the cached copy is a plain chain


@pytest.mark.parametrize("factory", ["skill", "goal_const_std", "goal_learned_std"])
def test_gaussian_actor_mean_path_writes_what_the_library_path_writes(factory, monkeypatch):
    """The direct mean path of GaussianActor (deterministic / mean / mode, or no interaction type set) writes
    the same keys and tensors as ProbabilisticActor's own path; sampling and log-probs take the library's path."""
    from tensordict.nn import InteractionType, set_interaction_type
    from torchrl.modules import IndependentNormal, ProbabilisticActor

    from torchrl_ebm.modules import GaussianActor, make_goal_actor

    torch.manual_seed(0)
    if factory == "skill":
        actor, extra = make_skill_actor(3, 4, 2, num_cells=(16, 16)), "skill"
    else:
        actor, extra = make_goal_actor(3, 4, 2, num_cells=(16, 16), const_std=factory == "goal_const_std"), "goal"
    assert isinstance(actor, GaussianActor) and isinstance(actor, ProbabilisticActor)
    td = TensorDict({"observation": torch.randn(5, 3), extra: torch.randn(5, 4)}, batch_size=[5])
    library = ProbabilisticActor.forward  # the path the fast one replaces
    built = []  # distributions built: none on the mean path
    init = IndependentNormal.__init__
    monkeypatch.setattr(IndependentNormal, "__init__", lambda self, *a, **k: (built.append(1), init(self, *a, **k))[1])
    for kind in (None, InteractionType.DETERMINISTIC, InteractionType.MEAN, InteractionType.MODE):
        with set_interaction_type(kind) if kind is not None else torch.no_grad():
            fast = actor(td.clone())
            assert not built, kind
            slow = library(actor, td.clone())
            assert built, kind
            built.clear()
        assert sorted(fast.keys()) == sorted(slow.keys()) == sorted(["observation", extra, "loc_raw", "loc", "scale",
                                                                      "action"])
        for key in slow.keys():
            assert torch.equal(fast[key], slow[key]), (kind, key)
        assert torch.equal(fast["action"], fast["loc"])
    # keyword tensors return the outputs, as ProbabilisticActor's dispatch does
    outputs = actor(observation=td["observation"], **{extra: td[extra]})
    assert isinstance(outputs, tuple) and len(outputs) == 4 and torch.equal(outputs[-1], slow["action"])
    # gradients flow through the mean path to the mean network (a deterministic-action loss may use it)
    out = actor(td.clone())
    out["action"].sum().backward()
    assert all(p.grad is not None for n, p in actor.named_parameters() if "log_std" not in n and "scale" not in n)
    # sampling takes the library's path: actions differ from the mean, and log-probs are written on request
    with set_interaction_type(InteractionType.RANDOM):
        sampled = actor(td.clone())
    assert not torch.equal(sampled["action"], sampled["loc"])
    actor.module[-1].return_log_prob = True
    with set_interaction_type(InteractionType.DETERMINISTIC):
        assert any("log_prob" in str(k) for k in actor(td.clone()).keys())
