"""OGBenchVectorEnv: same episodes as the SerialEnv of wrapped envs, partial steps and resets, specs."""
import numpy as np
import pytest
import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs import step_mdp
from torchrl.envs.utils import check_env_specs

from torchrl_ebm.envs import make_task_batch_env, OGBenchVectorEnv
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.evaluation import evaluate_goal_policy
from torchrl_ebm.maze import maze_layout

TASK = "pointmaze-medium-navigate"
KEYS = ("observation", "goal", "task_id", "step_count", "success", "done", "terminated", "truncated")


def test_specs():
    check_env_specs(OGBenchVectorEnv(TASK, [1, 3], seed=0, max_episode_steps=5))


def test_equals_the_serial_env_step_by_step_with_partial_steps():
    vec = OGBenchVectorEnv(TASK, [1, 2, 3, 4, 5], seed=3, max_episode_steps=25)
    ref = make_task_batch_env(TASK, [1, 2, 3, 4, 5], seed=3, max_episode_steps=25)
    a, b = vec.reset(), ref.reset()
    for k in ("observation", "goal", "task_id", "step_count"):
        assert torch.equal(a[k], b[k]), k
    gen = torch.Generator().manual_seed(0)
    for t in range(25):
        act = torch.rand(5, 2, generator=gen) * 2 - 1
        active = torch.tensor([True, t % 2 == 0, True, t < 10, True]).unsqueeze(-1)  # rows 1, 3 pause
        a.update({"action": act, "_step": active})
        b.update({"action": act.clone(), "_step": active.clone()})
        a, b = vec.step(a), ref.step(b)
        for k in KEYS + ("reward",):
            x, y = a["next", k], b["next", k]
            assert torch.equal(x, y.to(x.dtype)), (t, k)
        a, b = step_mdp(a, keep_other=True), step_mdp(b, keep_other=True)
        a.pop("_step", None), b.pop("_step", None)
    assert a["step_count"].squeeze(-1).tolist() == [25, 13, 25, 10, 25]
    vec.close(), ref.close()


def test_partial_reset_only_resets_the_chosen_rows():
    env = OGBenchVectorEnv(TASK, [1, 2], seed=0, max_episode_steps=50)
    td = env.reset()
    td["action"] = torch.ones(2, 2)
    td = step_mdp(env.step(td))
    moved = td["observation"].clone()
    out = env.reset(td.set("_reset", torch.tensor([[True], [False]])))
    assert torch.equal(out["observation"][1], moved[1]) and out["step_count"].squeeze(-1).tolist() == [0, 1]
    assert not torch.equal(out["observation"][0], moved[0])


class _Oracle(nn.Module):
    """The maze's BFS direction toward the goal (the data-collection oracle without noise)."""

    def forward(self, observation, goal):
        layout = maze_layout("medium")
        return torch.as_tensor(np.stack([
            layout.oracle_direction(xy, g) if layout.xy_to_ij(xy) != layout.xy_to_ij(g) else
            (g - xy) / (np.linalg.norm(g - xy) + 1e-6)
            for xy, g in zip(observation.numpy(), goal.numpy())]), dtype=torch.float32)


def test_evaluation_is_identical_with_both_backends():
    policy = TensorDictModule(_Oracle(), in_keys=["observation", "goal"], out_keys=["action"])
    kw = dict(episodes_per_task=2, seed=1, max_episode_steps=150, progress=False)
    fast = evaluate_goal_policy(policy, TASK, vectorized=True, **kw)
    slow = evaluate_goal_policy(policy, TASK, vectorized=False, **kw)
    for k in ("per_task", "episode_lengths", "env_steps", "overall"):
        assert fast[k] == slow[k], k
    assert 0 < fast["overall"] < 1  # 150 steps: the near tasks succeed, the far ones run out of time


def test_custom_cells_equal_the_serial_env_of_custom_envs():
    from functools import partial

    from torchrl.envs import EnvCreator, SerialEnv

    from torchrl_ebm.envs import make_ogbench_env

    cells = [((1, 1), (6, 6)), ((6, 1), (1, 6)), ((1, 1), (6, 6))]
    assert OGBenchVectorEnv(TASK, seed=0, max_episode_steps=3).task_ids == [1, 2, 3, 4, 5]
    vec = OGBenchVectorEnv(TASK, cells=cells, seed=4, max_episode_steps=12)
    ref = SerialEnv(3, [EnvCreator(partial(make_ogbench_env, TASK, init_ij=a, goal_ij=b, seed=4 + w,
                                           max_episode_steps=12)) for w, (a, b) in enumerate(cells)])
    a, b = vec.reset(), ref.reset()
    for k in ("observation", "goal", "task_id"):
        assert torch.equal(a[k], b[k]), k
    assert a["task_id"].squeeze(-1).tolist() == [0, 0, 0] and not torch.equal(a["goal"][0], a["goal"][1])
    gen = torch.Generator().manual_seed(1)
    for t in range(12):
        act = torch.rand(3, 2, generator=gen) * 2 - 1
        a["action"], b["action"] = act, act.clone()
        a, b = vec.step(a), ref.step(b)
        for k in KEYS + ("reward",):
            x, y = a["next", k], b["next", k]
            assert torch.equal(x, y.to(x.dtype)), (t, k)
        a, b = step_mdp(a, keep_other=True), step_mdp(b, keep_other=True)
    vec.close(), ref.close()
    with pytest.raises(OGBenchInputError, match="not a free cell"):
        OGBenchVectorEnv(TASK, cells=[((1, 1), (6, 6)), ((0, 0), (6, 6))])
    with pytest.raises(OGBenchInputError, match="cells must not be empty"):
        OGBenchVectorEnv(TASK, cells=[])
    with pytest.raises(OGBenchInputError, match="needs both init_ij and goal_ij"):
        OGBenchVectorEnv(TASK, cells=[((1, 1), None)])
    with pytest.raises(OGBenchInputError, match="either task_ids or cells"):
        OGBenchVectorEnv(TASK, [1], cells=cells[:1])
    with pytest.raises(OGBenchInputError, match="needs both init_ij and goal_ij"):  # one cell given: the old message
        evaluate_goal_policy(TensorDictModule(_Oracle(), in_keys=["observation", "goal"], out_keys=["action"]), TASK,
                             episodes_per_task=1, init_ij=[1, 1], progress=False)


def test_validation_pairs_evaluate_identically_with_both_backends():
    from torchrl_ebm.evaluation import validation_pairs

    policy = TensorDictModule(_Oracle(), in_keys=["observation", "goal"], out_keys=["action"])
    pairs = validation_pairs("medium")[:3]
    kw = dict(episodes_per_task=2, seed=2, max_episode_steps=120, progress=False, pairs=pairs)
    fast = evaluate_goal_policy(policy, TASK, vectorized=True, **kw)
    slow = evaluate_goal_policy(policy, TASK, vectorized=False, **kw)
    assert list(fast["per_task"]) == ["pair1", "pair2", "pair3"]
    for k in ("per_task", "episode_lengths", "env_steps", "overall"):
        assert fast[k] == slow[k], k
    one = dict(episodes_per_task=2, seed=2, max_episode_steps=60, progress=False, init_ij=pairs[0]["init_ij"],
               goal_ij=pairs[0]["goal_ij"])
    fast, slow = (evaluate_goal_policy(policy, TASK, vectorized=v, **one) for v in (True, False))
    assert list(fast["per_task"]) == ["custom"]
    for k in ("per_task", "episode_lengths", "env_steps"):
        assert fast[k] == slow[k], k


def test_bad_arguments():
    with pytest.raises(OGBenchInputError, match="task_ids"):
        OGBenchVectorEnv(TASK, [])
    with pytest.raises(OGBenchInputError, match="max_episode_steps"):
        OGBenchVectorEnv(TASK, [1], max_episode_steps=0)
    with pytest.raises(OGBenchInputError, match="task_id"):
        OGBenchVectorEnv(TASK, [9])
