import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from torchrl_ebm import OGBenchInputError
from torchrl_ebm.envs import make_ogbench_env, make_task_batch_env
from torchrl_ebm.maze import maze_layout

MEDIUM_GOALS = {1: (20, 20), 2: (20, 0), 3: (4, 12), 4: (0, 20), 5: (0, 0)}
MEDIUM_STARTS = {1: (0, 0), 2: (0, 20), 3: (8, 16), 4: (16, 20), 5: (20, 4)}


def test_specs_keys_and_dtypes():
    env = make_ogbench_env("pointmaze-medium-navigate", task_id=3, seed=0)
    check_env_specs(env)
    td = env.reset()
    assert td["observation"].dtype == torch.float32 and td["goal"].dtype == torch.float32
    assert td["task_id"].item() == 3
    # the goal is task 3's goal cell centre plus at most ±1 noise per coordinate; same for the start
    assert (td["goal"] - torch.tensor(MEDIUM_GOALS[3], dtype=torch.float32)).abs().max() <= 1.0
    assert (td["observation"] - torch.tensor(MEDIUM_STARTS[3], dtype=torch.float32)).abs().max() <= 1.0
    r = env.rollout(10)
    assert r["next", "success"].shape == (10, 1) and r["next", "success"].dtype == torch.bool
    assert (r["goal"] == r["goal"][0]).all() and (r["next", "goal"] == r["goal"][0]).all()  # constant in an episode
    assert env.base_env._env.spec.max_episode_steps == 1000


def test_seeded_envs_are_reproducible():
    a = make_ogbench_env("pointmaze-medium-navigate", task_id=1, seed=5).reset()
    b = make_ogbench_env("pointmaze-medium-navigate", task_id=1, seed=5).reset()
    c = make_ogbench_env("pointmaze-medium-navigate", task_id=1, seed=6).reset()
    assert torch.equal(a["observation"], b["observation"]) and torch.equal(a["goal"], b["goal"])
    assert not torch.equal(a["observation"], c["observation"])


def _oracle_policy(td):
    layout = maze_layout("medium")
    xy, goal = td["observation"].numpy(), td["goal"].numpy()
    direction = np.array(layout.oracle_direction(xy, goal))
    if layout.xy_to_ij(xy) == layout.xy_to_ij(goal):
        direction = (goal - xy) / (np.linalg.norm(goal - xy) + 1e-6)
    td["action"] = torch.as_tensor(direction, dtype=torch.float32)
    return td


def test_success_flag_and_termination_at_goal():
    env = make_ogbench_env("pointmaze-medium-navigate", task_id=3, seed=0)
    r = env.rollout(200, policy=_oracle_policy)
    assert r["next", "success"][-1].item() and r["next", "terminated"][-1].item()
    assert not r["next", "success"][:-1].any()
    assert len(r) < 200
    final_xy = r["next", "observation"][-1]
    assert (final_xy - r["goal"][-1]).norm() <= 1.0


def test_custom_start_and_goal():
    env = make_ogbench_env("pointmaze-medium-navigate", init_ij=(1, 1), goal_ij=(1, 2), seed=0)
    td = env.reset()
    assert td["task_id"].item() == 0
    assert (td["goal"] - torch.tensor([4.0, 0.0])).abs().max() <= 1.0
    with pytest.raises(OGBenchInputError, match="free cell"):
        make_ogbench_env("pointmaze-medium-navigate", init_ij=(0, 0), goal_ij=(1, 2))
    with pytest.raises(OGBenchInputError, match="task_id"):
        make_ogbench_env("pointmaze-medium-navigate", task_id=6)


def test_reset_options_override_the_bound_task():
    env = make_ogbench_env("pointmaze-medium-navigate", task_id=1, seed=0)
    td = env.reset(options={"task_id": 4})
    assert td["task_id"].item() == 4
    assert (td["goal"] - torch.tensor(MEDIUM_GOALS[4], dtype=torch.float32)).abs().max() <= 1.0


def test_serial_env_one_task_per_worker():
    env = make_task_batch_env("pointmaze-medium-navigate", task_ids=[1, 2, 3, 4, 5], seed=0)
    check_env_specs(env)
    td = env.reset()
    assert td["task_id"].squeeze(-1).tolist() == [1, 2, 3, 4, 5]
    for w, k in enumerate(range(1, 6)):
        assert (td["goal"][w] - torch.tensor(MEDIUM_GOALS[k], dtype=torch.float32)).abs().max() <= 1.0
    r = env.rollout(3)
    assert r.shape == (5, 3) and r["next", "success"].shape == (5, 3, 1)
    env.close()


def test_parallel_env_one_task_per_worker():
    env = make_task_batch_env("pointmaze-medium-navigate", task_ids=[2, 5], parallel=True, seed=0)
    try:
        check_env_specs(env)
        td = env.reset()
        assert td["task_id"].squeeze(-1).tolist() == [2, 5]
        r = env.rollout(2, auto_reset=False, tensordict=td)
        assert r.shape == (2, 2)
    finally:
        env.close()


def test_unknown_task():
    with pytest.raises(OGBenchInputError, match="unknown task"):
        make_ogbench_env("pointmaze-tiny-navigate")
