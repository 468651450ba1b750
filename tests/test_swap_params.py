"""swap_params: the same function as tensordict's to_module, with its fast paths taken where they apply."""
import pytest
import torch
from tensordict import TensorDict
from torch import nn

from torchrl_ebm.agents import get_agent
from torchrl_ebm.modules import EnsembleValue, StackedEnsemble
from torchrl_ebm.objectives import functional
from torchrl_ebm.objectives.functional import holds, swap_params
from torchrl_ebm.trainers.benchmark import synthetic_batch
from torchrl_ebm.trainers.offline import update_step


def _value():
    torch.manual_seed(0)
    return EnsembleValue(4, in_keys=["observation", "goal"], out_key="state_value", num_cells=(8, 8), ensemble_size=3)


def _inputs(n=5):
    return TensorDict(observation=torch.randn(n, 2), goal=torch.randn(n, 2), batch_size=[n])


def test_own_parameters_need_no_swap():
    v = _value()
    own = TensorDict.from_module(v, as_module=True)
    assert holds(v, own)
    net = nn.Sequential(nn.Linear(2, 4), nn.Tanh(), nn.Linear(4, 1))  # not an ensemble: the identity check
    assert type(swap_params(TensorDict.from_module(net, as_module=True), net)).__name__ == "nullcontext"
    ctx = swap_params(own, v)
    td = _inputs()
    with ctx:
        out = v(td.copy())["state_value"]
    assert torch.equal(out, v(td.copy())["state_value"])


def test_ensemble_fast_path_matches_to_module_values_and_gradients():
    v = _value()
    td = _inputs()
    # other parameters that require grad (e.g. a seed's slice) and a detached copy (a target)
    other = TensorDict.from_module(v).detach().clone().apply(lambda x: (x + 0.05 * torch.randn_like(x)).requires_grad_())
    assert not holds(v, other)
    with other.to_module(v):
        ref = v(td.copy())["state_value"]
    ref_grads = torch.autograd.grad(ref.square().sum(), list(other.values(True, True)))
    with swap_params(other, v):
        assert v.ensemble._overrides  # the fast path, not the generic swap
        out = v(td.copy())["state_value"]
    grads = torch.autograd.grad(out.square().sum(), list(other.values(True, True)))
    torch.testing.assert_close(out, ref, rtol=0, atol=0)
    for g, r in zip(grads, ref_grads):
        torch.testing.assert_close(g, r)
    # the module's own parameters got no gradient and are in place again
    assert all(p.grad is None for p in v.parameters())
    assert not v.ensemble._overrides
    own = v(td.copy())["state_value"]
    assert not torch.equal(own, out)


def test_restored_after_an_exception():
    v = _value()
    other = TensorDict.from_module(v).detach().clone().zero_()
    with pytest.raises(RuntimeError, match="boom"):
        with swap_params(other, v):
            raise RuntimeError("boom")
    assert not v.ensemble._overrides
    assert v(_inputs().copy())["state_value"].abs().sum() > 0  # not the zeroed copy


def test_generic_fallback_for_other_modules():
    net = nn.Sequential(nn.Linear(2, 4), nn.Tanh(), nn.Linear(4, 1))
    other = TensorDict.from_module(net).detach().clone().zero_()
    x = torch.randn(3, 2)
    with swap_params(other, net):
        assert torch.equal(net(x), torch.zeros(3, 1))
    assert net(x).abs().sum() > 0


def test_wrong_structure_falls_back_to_the_generic_error():
    v = _value()
    other = TensorDict.from_module(v).detach().clone()
    bad = other.get(("ensemble", "params"))[:2]  # two members of three: not this ensemble's parameters
    other.set(("ensemble", "params"), bad)
    with pytest.raises(Exception):
        with swap_params(other, v):
            v(_inputs().copy())


def test_ensemble_using_checks_the_batch_size():
    ens = StackedEnsemble(lambda: nn.Linear(2, 1), 3)
    with pytest.raises(ValueError, match="batch size"):
        with ens.using(ens.params[:2]):
            pass


@pytest.mark.parametrize("name", ["gciql", "gcivl", "crl", "hilp"])
def test_an_update_step_is_unchanged(name, monkeypatch):
    """Two copies of an agent, one with swap_params, one with to_module everywhere: equal losses and parameters after 3 steps."""
    import sys

    cls = get_agent(name)
    cfg = cls.make_config({"model": {"hidden": [16, 16]}})
    batch = synthetic_batch("pointmaze-medium-navigate", 32)

    def run(fast: bool):
        if not fast:
            for mod in [m for k, m in sys.modules.items() if k.startswith("torchrl_ebm.objectives.")]:
                if getattr(mod, "swap_params", None) is functional.swap_params:
                    monkeypatch.setattr(mod, "swap_params", lambda params, module: params.to_module(module))
        torch.manual_seed(0)
        agent = cls(cfg, "pointmaze-medium-navigate")
        update = update_step(agent, agent.make_optimizer())
        outs = [update(batch.clone()) for _ in range(3)]
        monkeypatch.undo()
        return outs, TensorDict.from_module(agent).detach().clone()

    fast_outs, fast_params = run(True)
    slow_outs, slow_params = run(False)
    for a, b in zip(fast_outs, slow_outs):
        for key in a.keys(True, True):
            torch.testing.assert_close(a[key], b[key], rtol=1e-6, atol=1e-6)
    assert (fast_params == slow_params).all()


def test_holds_follows_a_swap_into_the_losss_parameters():
    """Inside a seed stack, the loss's ``<name>_params`` hold other tensors than its network:
    swap_params must then swap (a TensorDictParams' ``parameters()`` would still list the old ones)."""
    from torchrl_ebm.objectives import GoalConditionedValueLoss

    v = _value()
    loss = GoalConditionedValueLoss(v)
    td = _inputs()
    assert holds(v, loss.value_network_params)
    other = TensorDict.from_module(loss).detach().clone().apply(lambda x: x + 0.5)
    with other.to_module(loss):
        assert not holds(v, loss.value_network_params)
        with swap_params(loss.value_network_params, v):
            out = v(td.copy())["state_value"]
    with other.get("value_network_params").to_module(v):
        ref = v(td.copy())["state_value"]
    torch.testing.assert_close(out, ref, rtol=0, atol=0)
