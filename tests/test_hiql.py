"""HIQL: its goals (low-level goal and high-level target at k steps), the wiring of its three losses
(advantages as HIQL defines them, gradients reaching exactly their networks, the target value without the
shared representation), its two-level policy, and the agent through the trainer."""
import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage

from torchrl_ebm.agents import get_agent, load_agent
from torchrl_ebm.data import GoalConditionedReplayBuffer
from torchrl_ebm.trainers import train


def _agent(**model):
    cls = get_agent("hiql")
    return cls(cls.make_config({"model": {"hidden": [16], **model}}), "pointmaze-medium-navigate")


def _batch(b=12, seed=0):
    g = torch.Generator().manual_seed(seed)
    r = lambda: torch.randn(b, 2, generator=g)  # noqa: E731
    return TensorDict({"observation": r(), "goal": r(), "actor_goal": r(), "low_actor_goal": r(),
                       "high_actor_target": r(), "action": torch.rand(b, 2, generator=g) * 2 - 1,
                       "next": {"observation": r(), "reward": -torch.ones(b, 1),
                                "terminated": torch.zeros(b, 1, dtype=torch.bool)}}, [b])


def test_low_goal_and_high_target_are_k_steps_ahead_capped_as_hiql_caps_them():
    n, k = 40, 5  # two trajectories of 20 transitions; observation = row index
    td = TensorDict({"observation": torch.arange(n, dtype=torch.float32).unsqueeze(-1),
                     "next": {"observation": torch.arange(1, n + 1, dtype=torch.float32).unsqueeze(-1),
                              "done": ((torch.arange(n) % 20) == 19).unsqueeze(-1)}}, [n])
    cls = get_agent("hiql")
    rb = GoalConditionedReplayBuffer(storage=LazyTensorStorage(n), batch_size=400,
                                     **cls.goal_sampling(cls.make_config({"subgoal_steps": k})),
                                     generator=torch.Generator().manual_seed(0))
    rb.extend(td)
    batch = rb.sample()
    t = batch["observation"].squeeze(-1)
    last = (t // 20) * 20 + 19  # the last source row of t's trajectory: s_T (row 20's obs) is never a goal
    low, high, g = batch["low_actor_goal"].squeeze(-1), batch["high_actor_target"].squeeze(-1), batch["actor_goal"].squeeze(-1)
    torch.testing.assert_close(low, torch.minimum(t + k, last))  # OGBench: s_{min(t + k, final)}
    torch.testing.assert_close(high, torch.minimum(torch.minimum(t + k, last), g))  # s_{min(t + k, g)}
    assert bool((high < low).any()) and bool((high == low).any()) and bool((high == t).any())  # g = s_t at the end


def test_advantages_are_hiqls():
    agent = _agent()
    td = _batch()
    out = agent.loss(td)
    v = lambda s, goal: agent.value(TensorDict(observation=s, goal=goal, batch_size=[12]))["state_value"].mean(0).squeeze(-1)  # noqa: E731
    with torch.no_grad():
        low = v(td["next", "observation"], td["low_actor_goal"]) - v(td["observation"], td["low_actor_goal"])
        high = v(td["high_actor_target"], td["actor_goal"]) - v(td["observation"], td["actor_goal"])
    assert out["low_actor/adv_mean"].item() == pytest.approx(low.mean().item(), abs=1e-6)
    assert out["high_actor/adv_mean"].item() == pytest.approx(high.mean().item(), abs=1e-6)
    # the high actor regresses the representation of its target: its mse is to phi(s, target)
    with torch.no_grad():
        z = agent.goal_rep(td["observation"], td["high_actor_target"])
        mean = agent.high_actor.get_dist(TensorDict(observation=td["observation"], goal=td["actor_goal"],
                                                    batch_size=[12])).mean
    assert out["high_actor/mse"].item() == pytest.approx(((mean - z) ** 2).mean().item(), rel=1e-5)


@pytest.mark.parametrize("rep_grad", [False, True])
def test_each_loss_trains_only_its_networks_and_the_target_holds_no_representation(rep_grad):
    agent = _agent(low_actor_rep_grad=rep_grad)
    rep = {id(p) for p in agent.goal_rep.parameters()}
    owners = {"loss_value": {id(p) for p in agent.value.parameters()} | rep,
              "loss_low_actor": {id(p) for p in agent.low_actor.parameters()} | (rep if rep_grad else set()),
              "loss_high_actor": {id(p) for p in agent.high_actor.parameters()}}
    for term, owned in owners.items():
        agent.zero_grad(set_to_none=True)
        agent.loss(_batch())[term].backward()
        for name, p in agent.named_parameters():
            touched = p.grad is not None and bool(p.grad.abs().sum() > 0)
            assert touched == (id(p) in owned), (term, name)
    target = agent.value_loss.target_value_network_params
    assert all(p.grad is None for p in target.values(True, True))
    assert sum(p.numel() for p in target.values(True, True)) == sum(p.numel() for p in agent.value.net.parameters())


def test_policy_acts_towards_a_normalised_subgoal_and_is_deterministic():
    agent = _agent().eval()
    policy = agent.policy("hiql")
    td = TensorDict(observation=torch.randn(4, 2), goal=torch.randn(4, 2), batch_size=[4])
    a, b = policy(td.clone()), policy(td.clone())
    assert a["action"].shape == (4, 2) and bool((a["action"].abs() <= 1).all())
    torch.testing.assert_close(a["subgoal_rep"].norm(dim=-1), torch.full((4,), math.sqrt(10)))
    torch.testing.assert_close(a["action"], b["action"])


def test_the_agent_trains_and_stacks_seeds(small_navigate, compose_cfg, data_dir, tmp_path):
    common = ["agent=hiql", "size=tiny", "train.steps=10", "train.val_interval=5", "train.val_batches=1",
              "eval.episodes_per_task=1", "eval.max_episode_steps=5", "logger.backend=", f"data.data_dir={data_dir}",
              f"data.cache_dir={tmp_path / 'cache'}", "data.generate_if_missing=false"]
    single = train(compose_cfg("train", [*common, "seed=1"]), tmp_path / "one", progress=False)
    assert set(single["final"]) == {"hiql"}
    assert single["task_settings"] == {}  # OGBench's pointmaze alphas (3 / 3) are HIQL's defaults
    train(compose_cfg("train", [*common, "seeds=[0,1]", "train.val_interval=0"]), tmp_path / "stack", progress=False)
    a = load_agent(tmp_path / "one" / "hiql_model.pt").state_dict()
    b = load_agent(tmp_path / "stack" / "seed1" / "hiql_model.pt").state_dict()
    for k, v in a.items():
        torch.testing.assert_close(b[k], v, rtol=1e-4, atol=1e-5, msg=k)
