"""DirectTensorDictModule: TensorDictModule's results and state_dict, without TensorDict.from_any per output."""
import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential

from torchrl_ebm.modules import DirectTensorDictModule, HilbertEncoder, make_goal_actor, make_skill_actor, TransitionEnergy
from torchrl_ebm.planning import EnergyPlanner, RefinementActor


class _TwoOut(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.lin = torch.nn.Linear(3, 4)

    def forward(self, x, y):
        h = self.lin(x) + y.sum(-1, keepdim=True)
        return h, h.relu()


def test_same_outputs_keys_and_state_dict_as_tensordict_module():
    torch.manual_seed(0)
    net = _TwoOut()
    plain = TensorDictModule(net, in_keys=["x", ("nested", "y")], out_keys=["h", ("out", "r")])
    direct = DirectTensorDictModule(net, in_keys=["x", ("nested", "y")], out_keys=["h", ("out", "r")])
    td = TensorDict(x=torch.randn(5, 3), nested=TensorDict(y=torch.randn(5, 2), batch_size=[5]), batch_size=[5])
    a, b = plain(td.clone()), direct(td.clone())
    assert set(a.keys(True, True)) == set(b.keys(True, True))
    for key in a.keys(True, True):
        assert torch.equal(a[key], b[key])
    assert direct.state_dict().keys() == plain.state_dict().keys()
    assert direct.in_keys == plain.in_keys and direct.out_keys == plain.out_keys
    out = td.clone()
    assert direct(out) is out  # in place, as TensorDictModule's default


def test_keyword_call_and_missing_key_and_bad_outputs():
    m = DirectTensorDictModule(torch.nn.Linear(2, 3), in_keys=["x"], out_keys=["y"])
    assert m(x=torch.zeros(4, 2)).shape == (4, 3)  # dispatch: outputs returned, as TensorDictModule's
    with pytest.raises(KeyError, match="'x'"):
        m(TensorDict(z=torch.zeros(1, 2), batch_size=[1]))
    bad = DirectTensorDictModule(lambda x: {"y": x}, in_keys=["x"], out_keys=["y"])
    with pytest.raises(TypeError, match="expects its module to return tensors"):
        bad(TensorDict(x=torch.zeros(1, 2), batch_size=[1]))
    with pytest.raises(TypeError, match="in_keys as a list"):
        DirectTensorDictModule(torch.nn.Linear(2, 3), in_keys={"x": "input"}, out_keys=["y"])
    with pytest.raises(TypeError, match="method"):
        DirectTensorDictModule(torch.nn.Linear(2, 3), in_keys=["x"], out_keys=["y"], method="forward")


def test_skip_existing_is_honoured_as_by_tensordict_module():
    from tensordict.nn import set_skip_existing

    m = DirectTensorDictModule(torch.nn.Linear(2, 3), in_keys=["x"], out_keys=["y"])
    td = TensorDict(x=torch.zeros(4, 2), y=torch.full((4, 3), 7.0), batch_size=[4])
    with set_skip_existing(True):
        assert torch.equal(m(td.clone())["y"], td["y"])
    assert not torch.equal(m(td.clone())["y"], td["y"])


def test_policies_never_convert_outputs_through_from_any(monkeypatch):
    """The reason for the class: a planner decision (planner + skill actor) and a goal actor's decision
    write every output without TensorDict.from_any (a search of the import path per output tensor)."""
    calls = []
    original = TensorDict.from_any.__func__

    def counting(cls, obj, *args, **kwargs):
        calls.append(type(obj).__name__)
        return original(cls, obj, *args, **kwargs)

    monkeypatch.setattr(TensorDict, "from_any", classmethod(counting))
    planner = EnergyPlanner(HilbertEncoder(2, latent_dim=4, num_cells=(8,)), TransitionEnergy(4, num_cells=(8,)), steps=1)
    policies = [RefinementActor(planner, make_skill_actor(2, 4, 2, num_cells=(8,))), make_goal_actor(2, 2, 2, num_cells=(8,))]
    for policy in policies:
        with torch.no_grad():
            td = policy(TensorDict(observation=torch.zeros(3, 2), goal=torch.ones(3, 2), batch_size=[3]))
        assert td["action"].shape == (3, 2)
    assert calls == []
    # ... while the library's own module does convert each output
    TensorDictSequential(TensorDictModule(torch.nn.Identity(), in_keys=["goal"], out_keys=["g"]))(
        TensorDict(goal=torch.ones(3, 2), batch_size=[3]))
    assert calls == ["Tensor"]
