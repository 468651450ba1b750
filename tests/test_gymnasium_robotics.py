"""gymnasium-robotics' PointMaze / AntMaze behind our task factory: geometry, observations, success,
evaluation tasks, the generator and the pipeline, all on the real gymnasium-robotics envs."""
import json

import numpy as np
import pytest
import torch

from torchrl_ebm.data.generation import generate_dataset
from torchrl_ebm.data.generation.collect import collect_episode
from torchrl_ebm.data.generation.policies import PointMassDirectionPolicy, make_direction_policy
from torchrl_ebm.data.generation.simulator import LocomazeSimulator
from torchrl_ebm.data.ogbench_file import read_ogbench_file
from torchrl_ebm.envs import make_ogbench_env
from torchrl_ebm.envs.vector_env import OGBenchVectorEnv
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.tasks import GymRoboticsTask, get_task
from torchrl_ebm.trainers.pipeline import run_pipeline

POINT = "PointMaze_Medium-v3"


def test_task_factory_accepts_gym_robotics_mazes_and_names_the_unsupported_ones():
    task = get_task(POINT)
    assert isinstance(task, GymRoboticsTask) and task.source == "gymnasium-robotics" and not task.official
    assert (task.name, task.dataset_id, task.agent, task.maze) == (POINT, f"{POINT}-navigate", "point", "medium")
    assert task.observation_dim == 4 and task.action_dim == 2 and task.goal_tolerance == 0.45
    assert task.eval_episode_length == 600 and get_task("PointMaze_Large-v3").eval_episode_length == 800
    assert task.settings_name == "pointmaze-medium-navigate"  # OGBench's per-task settings of the same map
    assert get_task("AntMaze_Large-v5").observation_dim == 29
    for bad in ("PointMaze_UMaze-v3", "AntMaze_Medium_Diverse_GR-v4"):
        with pytest.raises(OGBenchInputError, match=f"{bad}.*not supported"):
            get_task(bad)
    with pytest.raises(OGBenchInputError, match="no env 'PointMaze_Medium-v99'"):
        get_task("PointMaze_Medium-v99").make_gym_env()


@pytest.mark.parametrize("name", ["PointMaze_Medium-v3", "PointMaze_Large-v3"])
def test_layout_matches_gym_robotics_geometry_and_the_oracle_stays_in_free_cells(name):
    env = get_task(name).make_gym_env()
    base = env.unwrapped
    maze = base._inner.maze
    layout = base.layout()
    rng = np.random.default_rng(0)
    for ij in layout.free_cells:
        np.testing.assert_allclose(layout.ij_to_xy(ij), maze.cell_rowcol_to_xy(np.array(ij)), atol=1e-12)
        for _ in range(3):  # any point inside the cell maps back to it, as gymnasium-robotics' own conversion
            xy = np.asarray(layout.ij_to_xy(ij)) + rng.uniform(-0.49, 0.49, 2) * layout.maze_unit
            assert layout.xy_to_ij(xy) == tuple(maze.cell_xy_to_rowcol(xy)) == ij
    # the oracle's next cell is a free 4-neighbour one hop closer to the goal
    goal = layout.free_cells[-1]
    for ij in layout.free_cells:
        sub = layout.xy_to_ij(layout.oracle_subgoal(layout.ij_to_xy(ij), layout.ij_to_xy(goal)))
        if ij != goal:
            assert abs(sub[0] - ij[0]) + abs(sub[1] - ij[1]) == 1 and layout.maze_map[sub] == 0
            assert layout.cell_distance(sub, goal) == layout.cell_distance(ij, goal) - 1
    env.close()


def test_observation_success_and_evaluation_tasks():
    env = get_task(POINT).make_gym_env()
    base = env.unwrapped
    ogbench = get_task("pointmaze-medium-navigate").make_gym_env().unwrapped
    assert [(t["init_ij"], t["goal_ij"]) for t in base.task_infos] == \
        [(t["init_ij"], t["goal_ij"]) for t in ogbench.task_infos]
    for k in range(1, 6):
        ob, info = env.reset(seed=k, options={"task_id": k})
        init, goal = base.task_infos[k - 1]["init_ij"], base.task_infos[k - 1]["goal_ij"]
        # OGBench's reset noise: a quarter cell around each centre
        assert np.abs(ob[:2] - base.ij_to_xy(init)).max() <= 0.25 + 1e-9
        assert np.abs(info["goal"][:2] - base.ij_to_xy(goal)).max() <= 0.25 + 1e-9
        assert ob.shape == info["goal"].shape == (4,) and not info["success"]
    # the flat observation is gymnasium-robotics' own point observation [x, y, vx, vy]
    for _ in range(20):
        ob, reward, terminated, truncated, info = env.step(env.action_space.sample())
    np.testing.assert_array_equal(ob, base._loco._get_obs()[0])
    assert reward == 0.0 and not terminated and not info["success"]
    # success and termination: gymnasium-robotics' 0.45 radius around the goal
    goal_xy = base.cur_goal_xy
    base.set_xy(goal_xy + np.array([0.3, 0.3]))  # 0.42 away
    _, reward, terminated, _, info = env.step(np.zeros(2))
    assert info["success"] and terminated and reward == 1.0
    assert np.linalg.norm(base._inner.goal - goal_xy) == 0.0
    # the position noise comes from NumPy's global RNG, as OGBench's (TaskResetWrapper seeds it)
    np.random.seed(7)
    a = env.reset(seed=7, options={"task_id": 3})[0]
    np.random.seed(7)
    b = env.reset(seed=7, options={"task_id": 3})[0]
    np.testing.assert_array_equal(a, b)
    env.close()


def test_torchrl_envs_run_the_five_tasks_until_the_time_limit():
    env = make_ogbench_env(POINT, task_id=2, seed=0)
    td = env.rollout(1000)
    assert td.shape == (600,) and td["next", "truncated"][-1].item() and td["goal"].shape == (600, 4)
    env.set_seed(0)
    assert (env.reset()["observation"] == td[0]["observation"]).all()  # seeded episodes reproduce
    vec = OGBenchVectorEnv(POINT, [1, 2, 3, 4, 5], seed=0)
    td = vec.rollout(3)
    assert td["next", "observation"].shape == (5, 3, 4) and td["task_id"][:, 0, 0].tolist() == [1, 2, 3, 4, 5]
    vec.close()


def test_generator_collects_navigate_data_with_the_point_mass_oracle(tmp_path):
    task = get_task(POINT)
    assert isinstance(make_direction_policy(task), PointMassDirectionPolicy)
    sim, layout = LocomazeSimulator(task), task.layout()
    # without noise, the velocity-tracking oracle reaches several navigate goals, never entering a wall
    ep = collect_episode(sim, layout, PointMassDirectionPolicy(), dataset_type="navigate", episode_length=1000,
                         noise=0.0, goal_tolerance=task.goal_tolerance, seed=0, episode_index=0)
    cells = layout.xy_to_ij_array(ep.observations[:, :2])
    assert (layout.maze_map[cells[:, 0], cells[:, 1]] == 0).all()
    travelled = np.linalg.norm(np.diff(ep.observations[:, :2], axis=0), axis=-1).sum()
    assert travelled > 20  # > 20 cells of 1 m in 1000 steps (the speed limit allows 50)
    np.testing.assert_array_equal(ep.observations, np.concatenate([ep.qpos, ep.qvel], -1))

    train, val = generate_dataset(POINT, tmp_path, num_episodes=4, episode_length=100, workers=1, progress=False)
    assert train.name == f"{POINT}-navigate.npz"
    arrays = read_ogbench_file(train, task)
    assert arrays["observations"].shape == (4 * 101, 4) and arrays["actions"].shape == (4 * 101, 2)
    assert np.abs(arrays["actions"]).max() <= 1.0
    meta = json.loads(train.with_suffix(".json").read_text())
    assert meta["env_source"] == "gymnasium-robotics" and meta["official_ogbench_dataset"] is False


def test_ant_maze_env_and_its_generator_needs_an_expert(tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    env = make_ogbench_env("AntMaze_Medium-v5", task_id=1, seed=0)
    assert list((tmp_path / "tmp").iterdir()) == []  # gymnasium-robotics' maze file, removed once read
    td = env.rollout(5)
    assert td["observation"].shape == (5, 29) and td["goal"].shape == (5, 29)
    assert td["next", "observation"][-1, 2] > 0  # the torso stands above the floor
    with pytest.raises(OGBenchInputError, match="expert"):
        generate_dataset("AntMaze_Medium-v5", tmp_path, num_episodes=1, episode_length=5, progress=False)


def test_pipeline_runs_end_to_end_and_says_these_are_not_ogbench_numbers(tmp_path, compose_cfg, compose_train):
    cfg = compose_cfg("pipeline_smoke", [f"task={POINT}", f"data_dir={tmp_path / 'data'}",
                                         f"cache_dir={tmp_path / 'cache'}", "with_agents.ebm=[]"])
    results = run_pipeline(cfg, tmp_path / "run", compose_stage=compose_train, progress=False)
    assert results["task"] == POINT and set(results["evaluation"]) == {"hilp", "hilp_plan", "ebm"}
    assert (tmp_path / "data" / f"{POINT}-navigate.npz").is_file()
    report = (tmp_path / "run" / "report.md").read_text()
    assert "Not OGBench numbers" in report and "gymnasium-robotics" in report
    hilp = torch.load(tmp_path / "run" / "hilp" / "hilp_model.pt", weights_only=False)
    assert hilp["state_dict"]["encoder.ensemble.params.0.weight"].shape[-1] == 4  # [x, y, vx, vy] in
