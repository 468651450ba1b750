"""GCBC: the goal-conditioned BC loss (keys, value by hand, gradients, a property of the maths) and the agent
through the trainer (learning, saving, loading, seed stacks)."""
import json
import math

import pytest
import torch
from tensordict import TensorDict

from torchrl_ebm.agents import get_agent, load_agent
from torchrl_ebm.modules import make_goal_actor
from torchrl_ebm.objectives import GoalConditionedBCLoss
from torchrl_ebm.trainers import train


def _batch(n=8, ob=2, act=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    return TensorDict({"observation": torch.randn(n, ob, generator=g), "actor_goal": torch.randn(n, ob, generator=g),
                       "goal": torch.randn(n, ob, generator=g), "action": torch.rand(n, act, generator=g) * 2 - 1}, [n])


def test_hand_computed_value_with_a_zero_mean():
    actor = make_goal_actor(2, 2, 2, num_cells=(8,))
    with torch.no_grad():
        dict(actor.named_parameters())["module.0.module.0.module.net.1.weight"].zero_()  # the mean head: mu = 0
    loss = GoalConditionedBCLoss(actor)
    a = torch.tensor([[0.5, -1.0]])
    out = loss(TensorDict(observation=torch.zeros(1, 2), actor_goal=torch.zeros(1, 2), action=a, batch_size=[1]))
    # -log N(a; 0, I) = ||a||^2 / 2 + log(2 pi) for a 2-D action
    assert out["loss_actor"].item() == pytest.approx(0.5 * 1.25 + math.log(2 * math.pi), rel=1e-6)
    assert out["actor/mse"].item() == pytest.approx(1.25 / 2, rel=1e-6) and out["actor/std"].item() == 1.0  # per dim


def test_with_unit_std_the_loss_is_half_the_squared_error_plus_a_constant():
    torch.manual_seed(1)
    loss = GoalConditionedBCLoss(make_goal_actor(3, 3, 2, num_cells=(16, 16)))
    out = loss(_batch(32, ob=3))
    # (actor/mse is per action dimension, as OGBench logs it: 2 dims)
    assert out["loss_actor"].item() == pytest.approx(0.5 * 2 * out["actor/mse"].item() + math.log(2 * math.pi), rel=1e-5)


def test_keys_gradients_and_the_goal_it_reads():
    torch.manual_seed(0)
    actor = make_goal_actor(2, 2, 2, num_cells=(8,), const_std=False)
    loss = GoalConditionedBCLoss(actor)
    td = _batch()
    before = td.clone()
    out = loss(td)
    assert set(out.keys()) == set(loss.out_keys) and (td == before).all()
    assert loss.in_keys == ["observation", "actor_goal", "action"]
    out["loss_actor"].backward()
    params = list(loss.actor_network_params.values(True, True))
    assert params and all(p.grad is not None and p.grad.abs().sum() > 0 for p in params)  # mean and log-std
    # the actor's goal is the batch's actor_goal, not its value goal
    swapped = td.clone().set("goal", td["actor_goal"] + 10)
    torch.testing.assert_close(loss(swapped)["loss_actor"], out["loss_actor"])
    loss.set_keys(actor_goal="goal")
    assert not torch.allclose(loss(swapped)["loss_actor"], out["loss_actor"])
    values = loss(observation=td["observation"], goal=td["goal"], action=td["action"])  # the keyword call
    assert len(values) == len(loss.out_keys)


TINY = ["agent=gcbc", "size=tiny", "train.steps=40", "train.log_interval=10", "train.val_interval=20",
        "train.val_batches=1", "eval.episodes_per_task=1", "eval.max_episode_steps=10", "logger.backend=csv"]


def test_the_agent_learns_saves_loads_and_stacks_seeds(small_navigate, compose_cfg, data_dir, tmp_path):
    assert get_agent("gcbc").stackable
    common = [f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}", "data.generate_if_missing=false"]
    results = train(compose_cfg("train", [*TINY, *common, "seed=1"]), tmp_path / "one", progress=False)
    assert set(results["final"]) == {"gcbc"} and results["agent"] == "gcbc"
    losses = [float(r.split(",")[-1]) for r in (tmp_path / "one" / "logs" / "scalars" / "loss_actor.csv")
              .read_text().split()]
    assert len(losses) == 4 and losses[-1] < losses[0]
    agent = load_agent(tmp_path / "one" / "gcbc_model.pt")
    assert agent.step == 40 and list(agent.config.model.hidden) == [32, 32]
    # several seeds as one vmapped model give each seed its own run's weights
    train(compose_cfg("train", [*TINY, *common, "seeds=[0,1]", "logger.backend="]), tmp_path / "stack", progress=False)
    stacked = load_agent(tmp_path / "stack" / "seed1" / "gcbc_model.pt").state_dict()
    for k, v in agent.state_dict().items():
        torch.testing.assert_close(stacked[k], v, rtol=1e-4, atol=1e-5, msg=k)
    assert json.loads((tmp_path / "stack" / "seed0" / "results.json").read_text())["seed"] == 0


def test_the_pipeline_runs_it_by_name(compose_cfg, compose_train, tmp_path):
    from torchrl_ebm.trainers.pipeline import run_pipeline

    cfg = compose_cfg("pipeline_smoke", ["agent=gcbc", f"data_dir={tmp_path / 'data'}", f"cache_dir={tmp_path / 'c'}"])
    results = run_pipeline(cfg, tmp_path / "run", compose_stage=compose_train, progress=False)
    assert results["stages"] == ["gcbc"] and set(results["evaluation"]) == {"gcbc"}
    assert "| GCBC |" in (tmp_path / "run" / "report.md").read_text()
    assert (tmp_path / "run" / "figures" / "gcbc_curves.png").read_bytes()[:4] == b"\x89PNG"
