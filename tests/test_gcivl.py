"""GCIVL: its value loss and AWR actor loss (values by hand, gradients reaching exactly their networks, targets
untouched) and the agent through the trainer (one seed and a seed stack agree)."""
import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.objectives import SoftUpdate

from torchrl_ebm.agents import load_agent
from torchrl_ebm.modules import make_goal_actor
from torchrl_ebm.objectives import GoalConditionedAWRLoss, GoalConditionedValueLoss
from torchrl_ebm.trainers import train


class _HandValue(TensorDictModuleBase):
    """V_k(s, g) = (k + 1) * s_x for k = 0, 1: the ensemble on the leading dim."""

    in_keys = ["observation", "goal"]
    out_keys = ["state_value"]

    def __init__(self):
        super().__init__()
        self.lin = nn.Linear(4, 2, bias=False)
        with torch.no_grad():
            self.lin.weight.zero_()
            self.lin.weight[0, 0], self.lin.weight[1, 0] = 1.0, 2.0

    def forward(self, td):
        v = self.lin(torch.cat([td["observation"], td["goal"]], -1))  # [B, E]
        return TensorDict({"state_value": v.movedim(-1, 0).unsqueeze(-1)}, [2, *td.batch_size])


def _batch():
    return TensorDict({"observation": torch.tensor([[1.0, 0.0]]), "goal": torch.tensor([[0.0, 3.0]]),
                       "actor_goal": torch.tensor([[0.0, 3.0]]), "action": torch.zeros(1, 2),
                       "next": {"observation": torch.tensor([[2.0, 0.0]]), "reward": -torch.ones(1, 1),
                                "terminated": torch.zeros(1, 1, dtype=torch.bool)}}, [1])


def test_value_loss_by_hand():
    # V(s) = (1, 2), V(s') = (2, 4); r = -1, gamma = 0.5: q = -1 + 0.5 * min(2, 4) = 0, adv = 0 - 1.5 < 0:
    # weight 1 - 0.9 = 0.1; q_k = (0, 1): loss = 0.1 * ((0 - 1)^2 + (1 - 2)^2) = 0.2
    loss = GoalConditionedValueLoss(_HandValue(), expectile=0.9, discount=0.5)
    SoftUpdate(loss, tau=0.005)
    out = loss(_batch())
    assert out["loss_value"].item() == pytest.approx(0.2, rel=1e-6) and out["value/adv_mean"].item() == -1.5


def test_awr_actor_loss_by_hand_and_its_cap():
    value, actor = _HandValue(), make_goal_actor(2, 2, 2, num_cells=(8,))
    with torch.no_grad():
        dict(actor.named_parameters())["module.0.module.0.module.net.1.weight"].zero_()  # mean 0, sigma 1
    # adv = mean(2, 4) - mean(1, 2) = 1.5; log pi(0) = -log(2 pi)
    out = GoalConditionedAWRLoss(actor, value, alpha=0.1)(_batch())
    assert out["actor/adv_mean"].item() == pytest.approx(1.5)
    assert out["loss_actor"].item() == pytest.approx(math.exp(0.15) * math.log(2 * math.pi), rel=1e-5)
    capped = GoalConditionedAWRLoss(actor, value, alpha=10.0)(_batch())  # exp(15) -> 100
    assert capped["actor/weight_mean"].item() == 100.0


def test_each_loss_trains_only_its_network_and_never_the_target():
    from torchrl_ebm.agents import get_agent

    cls = get_agent("gcivl")
    agent = cls(cls.make_config({"model": {"hidden": [16]}}), "pointmaze-medium-navigate")
    g = torch.Generator().manual_seed(0)
    b = 16
    td = TensorDict({"observation": torch.randn(b, 2, generator=g), "goal": torch.randn(b, 2, generator=g),
                     "actor_goal": torch.randn(b, 2, generator=g), "action": torch.rand(b, 2, generator=g) * 2 - 1,
                     "next": {"observation": torch.randn(b, 2, generator=g), "reward": -torch.ones(b, 1),
                              "terminated": torch.zeros(b, 1, dtype=torch.bool)}}, [b])
    for term, owner in (("loss_value", agent.value), ("loss_actor", agent.actor)):
        agent.zero_grad(set_to_none=True)
        agent.loss(td)[term].backward()
        owned = {id(p) for p in owner.parameters()}
        for p in agent.parameters():
            touched = p.grad is not None and bool(p.grad.abs().sum() > 0)
            assert touched == (id(p) in owned), term
        assert all(p.grad is None for p in agent.value_loss.target_value_network_params.values(True, True))


def test_the_agent_trains_and_stacks_seeds(small_navigate, compose_cfg, data_dir, tmp_path):
    common = ["agent=gcivl", "size=tiny", "train.steps=12", "train.val_interval=6", "train.val_batches=1",
              "eval.episodes_per_task=1", "eval.max_episode_steps=5", "logger.backend=", f"data.data_dir={data_dir}",
              f"data.cache_dir={tmp_path / 'cache'}", "data.generate_if_missing=false"]
    single = train(compose_cfg("train", [*common, "seed=1", "eval.interval=6"]), tmp_path / "one", progress=False)
    assert set(single["final"]) == {"gcivl"}
    stack = train(compose_cfg("train", [*common, "seeds=[0,1]", "train.val_interval=0", "eval.interval=6"]),
                  tmp_path / "stack", progress=False)
    # periodic evaluations of a seed stack: each seed's parameters at that step, as its own run evaluates them
    assert [h["step"] for h in stack[1]["history"]] == [h["step"] for h in single["history"]] == [6]
    assert stack[1]["history"][0]["gcivl"]["episode_lengths"] == single["history"][0]["gcivl"]["episode_lengths"]
    a = load_agent(tmp_path / "one" / "gcivl_model.pt").state_dict()
    b = load_agent(tmp_path / "stack" / "seed1" / "gcivl_model.pt").state_dict()
    for k, v in a.items():  # targets included: the seed stack updates them as the single run does
        torch.testing.assert_close(b[k], v, rtol=1e-4, atol=1e-5, msg=k)
