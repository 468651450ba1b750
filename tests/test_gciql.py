"""GCIQL: its IQL value/critic loss and the DDPG+BC / AWR actor losses (values by hand, gradients reaching
exactly their networks, targets untouched, the DDPG+BC term's scale invariance) and the agent through the
trainer (one seed and a seed stack agree)."""
import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.objectives import SoftUpdate

from torchrl_ebm.agents import get_agent, load_agent
from torchrl_ebm.modules import make_goal_actor
from torchrl_ebm.objectives import GoalConditionedAWRLoss, GoalConditionedDDPGBCLoss, GoalConditionedIQLLoss
from torchrl_ebm.trainers import train


class _HandValue(TensorDictModuleBase):
    """V(s, g) = 2 * s_x + g_y: an ensemble of one, ``[1, B, 1]``."""

    in_keys = ["observation", "goal"]
    out_keys = ["state_value"]

    def __init__(self):
        super().__init__()
        self.lin = nn.Linear(4, 1, bias=False)
        with torch.no_grad():
            self.lin.weight.copy_(torch.tensor([[2.0, 0.0, 0.0, 1.0]]))

    def forward(self, td):
        v = self.lin(torch.cat([td["observation"], td["goal"]], -1))
        return TensorDict({"state_value": v.unsqueeze(0)}, [1, *td.batch_size])


class _HandCritic(TensorDictModuleBase):
    """Q_k(s, a, g) = scale * ((k + 1) * s_x + a_x) for k = 0, 1: ``[2, B, 1]``."""

    in_keys = ["observation", "goal", "action"]
    out_keys = ["state_action_value"]

    def __init__(self, scale=1.0):
        super().__init__()
        self.lin = nn.Linear(6, 2, bias=False)
        with torch.no_grad():
            self.lin.weight.zero_()
            self.lin.weight[0, 0], self.lin.weight[1, 0] = scale, 2 * scale
            self.lin.weight[:, 4] = scale

    def forward(self, td):
        q = self.lin(torch.cat([td["observation"], td["goal"], td["action"]], -1))  # [B, E]
        return TensorDict({"state_action_value": q.movedim(-1, 0).unsqueeze(-1)}, [2, *td.batch_size])


def _batch():
    return TensorDict({"observation": torch.tensor([[1.0, 0.0]]), "goal": torch.tensor([[0.0, 3.0]]),
                       "actor_goal": torch.tensor([[0.0, 3.0]]), "action": torch.tensor([[0.5, 0.0]]),
                       "next": {"observation": torch.tensor([[2.0, 0.0]]), "reward": -torch.ones(1, 1),
                                "terminated": torch.zeros(1, 1, dtype=torch.bool)}}, [1])


def _zero_mean_actor():
    actor = make_goal_actor(2, 2, 2, num_cells=(8,))
    with torch.no_grad():
        dict(actor.named_parameters())["module.0.module.0.module.net.1.weight"].zero_()  # mean 0, sigma 1
    return actor


def test_iql_losses_by_hand():
    # V(s, g) = 2 + 3 = 5; Q̄(s, a, g) = (1.5, 2.5): min 1.5, diff -3.5 < 0: weight 0.1 -> 0.1 * 12.25
    # V(s', g) = 4 + 3 = 7, target = -1 + 0.5 * 7 = 2.5; Q = (1.5, 2.5): (1.5 - 2.5)^2 + 0 = 1
    loss = GoalConditionedIQLLoss(_HandValue(), _HandCritic(), expectile=0.9, discount=0.5)
    SoftUpdate(loss, tau=0.005)
    out = loss(_batch())
    assert out["loss_value"].item() == pytest.approx(1.225, rel=1e-6)
    assert out["loss_qvalue"].item() == pytest.approx(1.0, rel=1e-6)
    assert out["qvalue/target_mean"].item() == pytest.approx(2.5)
    # at the goal (terminated): the target is the reward alone
    done = _batch()
    done["next", "terminated"] = torch.ones(1, 1, dtype=torch.bool)
    done["next", "reward"] = torch.zeros(1, 1)
    assert loss(done)["qvalue/target_mean"].item() == 0.0


def test_ddpgbc_actor_loss_by_hand_and_its_scale_invariance():
    actor = _zero_mean_actor()
    # a_pi = 0: Q = (1, 2), min 1: q_loss = -1 / 1; bc = -0.3 * log N((0.5, 0); 0, 1) = 0.3 * (log(2 pi) + 0.125)
    out = GoalConditionedDDPGBCLoss(actor, _HandCritic(), alpha=0.3)(_batch())
    assert out["actor/q_loss"].item() == pytest.approx(-1.0, rel=1e-5)
    assert out["loss_actor"].item() == pytest.approx(-1.0 + 0.3 * (math.log(2 * math.pi) + 0.125), rel=1e-5)
    # the Q term is divided by its own stop-gradient scale: scaling the critic changes neither the loss nor
    # the actor's gradient
    grads = []
    for scale in (1.0, 7.0):
        actor.zero_grad(set_to_none=True)
        loss = GoalConditionedDDPGBCLoss(actor, _HandCritic(scale), alpha=0.3)(_batch())
        loss["loss_actor"].backward()
        grads.append(torch.cat([p.grad.reshape(-1) for p in actor.parameters()]))
        assert loss["loss_actor"].item() == pytest.approx(out["loss_actor"].item(), rel=1e-5)
    torch.testing.assert_close(grads[0], grads[1])


def test_ddpgbc_gradient_reaches_the_actor_through_the_action_and_never_the_critic():
    actor, critic = _zero_mean_actor(), _HandCritic()
    GoalConditionedDDPGBCLoss(actor, critic, alpha=0.0)(_batch())["loss_actor"].backward()
    assert critic.lin.weight.grad is None
    # d(-min Q / |Q|)/d a_x = -1 at a_pi = 0: the head's bias moves the mean's x along +1
    head_bias = dict(actor.named_parameters())["module.0.module.0.module.net.1.bias"]
    assert head_bias.grad[0].item() == pytest.approx(-1.0, rel=1e-5) and head_bias.grad[1].item() == 0.0


def test_awr_with_a_critic_uses_iql_advantages():
    # adv = min Q(s, a, g) - V(s, g) = min(1.5, 2.5) - 5 = -3.5; w = exp(-3.5 * 0.3)
    out = GoalConditionedAWRLoss(_zero_mean_actor(), _HandValue(), _HandCritic(), alpha=0.3)(_batch())
    assert out["actor/adv_mean"].item() == pytest.approx(-3.5)
    assert out["loss_actor"].item() == pytest.approx(math.exp(-1.05) * (math.log(2 * math.pi) + 0.125), rel=1e-5)


def _random_batch(b=16):
    g = torch.Generator().manual_seed(0)
    return TensorDict({"observation": torch.randn(b, 2, generator=g), "goal": torch.randn(b, 2, generator=g),
                       "actor_goal": torch.randn(b, 2, generator=g), "action": torch.rand(b, 2, generator=g) * 2 - 1,
                       "next": {"observation": torch.randn(b, 2, generator=g), "reward": -torch.ones(b, 1),
                                "terminated": torch.zeros(b, 1, dtype=torch.bool)}}, [b])


@pytest.mark.parametrize("actor_loss", ["ddpgbc", "awr"])
def test_each_loss_trains_only_its_network_and_never_the_target(actor_loss):
    cls = get_agent("gciql")
    agent = cls(cls.make_config({"model": {"hidden": [16]}, "loss": {"actor_loss": actor_loss}}),
                "pointmaze-medium-navigate")
    td = _random_batch()
    for term, owner in (("loss_value", agent.value), ("loss_qvalue", agent.critic), ("loss_actor", agent.actor)):
        agent.zero_grad(set_to_none=True)
        agent.loss(td)[term].backward()
        owned = {id(p) for p in owner.parameters()}
        for p in agent.parameters():
            touched = p.grad is not None and bool(p.grad.abs().sum() > 0)
            assert touched == (id(p) in owned), term
        assert all(p.grad is None for p in agent.iql_loss.target_qvalue_network_params.values(True, True))


def test_unknown_actor_loss_is_refused():
    from torchrl_ebm.errors import OGBenchInputError

    cls = get_agent("gciql")
    with pytest.raises(OGBenchInputError, match="actor_loss"):
        cls(cls.make_config({"loss": {"actor_loss": "td3"}}), "pointmaze-medium-navigate")


def test_the_agent_trains_with_its_task_settings_and_stacks_seeds(small_navigate, compose_cfg, data_dir, tmp_path):
    common = ["agent=gciql", "size=tiny", "train.steps=12", "train.val_interval=6", "train.val_batches=1",
              "eval.episodes_per_task=1", "eval.max_episode_steps=5", f"data.data_dir={data_dir}",
              f"data.cache_dir={tmp_path / 'cache'}", "data.generate_if_missing=false"]
    single = train(compose_cfg("train", [*common, "seed=1"]), tmp_path / "one", progress=False)
    assert set(single["final"]) == {"gciql"}
    assert single["task_settings"] == {"loss.alpha": 0.003}  # OGBench's pointmaze alpha
    assert single["config"]["agent"]["loss"]["alpha"] == 0.003
    # the logged hyperparameters are the agent as trained, not the composed config before the task's settings
    assert "'alpha': 0.003" in (tmp_path / "one" / "logs" / "texts" / "hparams0.txt").read_text()
    model = load_agent(tmp_path / "one" / "gciql_model.pt")
    assert model.actor_loss.alpha.item() == pytest.approx(0.003)
    train(compose_cfg("train", [*common, "seeds=[0,1]", "train.val_interval=0"]), tmp_path / "stack", progress=False)
    a = model.state_dict()
    b = load_agent(tmp_path / "stack" / "seed1" / "gciql_model.pt").state_dict()
    for k, v in a.items():  # targets included: the seed stack updates them as the single run does
        torch.testing.assert_close(b[k], v, rtol=1e-4, atol=1e-5, msg=k)
