"""The ant expert's training (torchrl SAC on OGBench's online ant) at toy size: it runs, resumes where it
stopped, saves an actor that the generator's direction policy loads, and measures displacement along
commanded directions."""
import pickle

import numpy as np
import pytest
import torch

from torchrl_ebm.experts import AntDirectionPolicy, direction_displacement, load_ant_expert, make_online_ant_env, \
    train_ant_expert
from torchrl_ebm.errors import OGBenchInputError


def test_the_online_ant_env_rewards_displacement_along_the_direction():
    env = make_online_ant_env(seed=0, resample_interval=1000)
    td = env.rollout(5)
    assert td["observation"].shape == (5, 29) and td["action"].shape == (5, 8)
    # the last two entries are the commanded unit direction; the reward its dot product with the xy step
    assert torch.isfinite(td["next", "reward"]).all() and td["observation"][0, -2:].norm().item() == pytest.approx(1.0)
    env.close()


def test_sac_trains_resumes_and_saves_an_expert_the_generator_loads(compose_cfg, tmp_path):
    cfg = compose_cfg("ant_expert", ["env_steps=200", "random_steps=100", "frames_per_batch=100", "batch_size=32",
                                     "hidden=[16,16]", "checkpoint_interval=100", "eval_episodes=1", "eval_steps=10",
                                     "buffer_size=400"])
    res = train_ant_expert(cfg, tmp_path, progress=False)
    assert res["env_steps"] == 200 and res["updates"] == 101  # one per step once 100 random steps are stored
    assert set(res["expert"]) >= {"displacement_per_step", "falls"} and res["random"]["steps"] == 10
    more = train_ant_expert(compose_cfg("ant_expert", [*[o for o in cfg_overrides(cfg)], "env_steps=300"]), tmp_path,
                            progress=False)
    assert more["env_steps"] == 300 and more["updates"] == 201  # resumed: 100 more steps and updates
    assert more["train_seconds_total"] > res["train_seconds_total"] > 0  # wall time summed over invocations
    again = train_ant_expert(compose_cfg("ant_expert", [*[o for o in cfg_overrides(cfg)], "env_steps=300"]), tmp_path,
                             progress=False)
    assert again["env_steps"] == 300 and again["updates"] == 201  # finished: not trained further
    actor = load_ant_expert(tmp_path / "ant_expert.pt")
    policy = pickle.loads(pickle.dumps(AntDirectionPolicy(tmp_path / "ant_expert.pt")))  # worker processes
    a = policy(np.zeros(29), np.array([1.0, 0.0]))
    assert a.shape == (8,) and np.all(np.abs(a) <= 1.0)
    assert direction_displacement(actor, episodes=1, steps=5)["steps"] == 5
    with pytest.raises(OGBenchInputError, match="not an ant expert"):
        torch.save({"x": 1}, tmp_path / "bad.pt")
        load_ant_expert(tmp_path / "bad.pt")


def cfg_overrides(cfg):
    return [f"{k}={v}" if not isinstance(v, list) else f"{k}=[{','.join(map(str, v))}]"
            for k, v in cfg.items() if k not in ("env_steps", "hydra")]


def test_the_shipped_expert_walks_the_ant_along_commanded_directions():
    """The committed expert (``torchrl_ebm/experts/ant_expert.pt``, trained by recipes/train_ant_expert.py):
    on held-out directions it moves the ant along them, far beyond a random policy, as its training
    measured; in the maze, with the generator's noise, it follows the BFS oracle towards a stitch goal."""
    import json

    from torchrl_ebm import get_task
    from torchrl_ebm.data.generation import LocomazeSimulator, collect_episode
    from torchrl_ebm.experts import DEFAULT_ANT_EXPERT

    record = json.loads(DEFAULT_ANT_EXPERT.with_suffix(".json").read_text())
    assert record["env_steps"] == 400_000
    actor = load_ant_expert(DEFAULT_ANT_EXPERT)
    expert = direction_displacement(actor, episodes=3, steps=100, seed=20_000)
    random = direction_displacement(None, episodes=3, steps=100, seed=20_000)
    assert expert["displacement_per_step"] > 0.5 * record["expert"]["displacement_per_step"]
    assert expert["displacement_per_step"] > 10 * abs(random["displacement_per_step"]) and expert["falls"] == 0

    task = get_task("antmaze-medium-stitch")
    policy = AntDirectionPolicy(DEFAULT_ANT_EXPERT)
    layout = task.layout()
    reached = [collect_episode(LocomazeSimulator(task), layout, policy, dataset_type="stitch", episode_length=200,
                               noise=task.action_noise, goal_tolerance=task.goal_tolerance, seed=0,
                               episode_index=i).goals_reached for i in range(10)]
    assert sum(reached) >= 5  # a goal 4 cells (16 m) away within 200 steps (16 of 20 episodes when trained)


def test_the_generator_queries_the_expert_for_its_deterministic_action():
    """AntDirectionPolicy computes the action from the mean network directly; it is the actor's own
    DETERMINISTIC output (TanhNormal's deterministic sample), also where tanh saturates."""
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from torchrl_ebm.experts import DEFAULT_ANT_EXPERT

    actor, policy = load_ant_expert(DEFAULT_ANT_EXPERT), AntDirectionPolicy(DEFAULT_ANT_EXPERT)
    rng = np.random.default_rng(0)
    for scale in (1.0, 1e3):  # 1e3: inputs far outside the data, so that tanh saturates and the clamp acts
        for _ in range(5):
            ob, direction = scale * rng.standard_normal(29), rng.standard_normal(2)
            x = torch.from_numpy(np.concatenate([ob[2:], direction]).astype(np.float32))[None]
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                want = actor(TensorDict(observation=x, batch_size=[1]))["action"][0].numpy().astype(np.float64)
            np.testing.assert_array_equal(policy(ob, direction), want)
    assert np.abs(policy(1e3 * np.ones(29), np.ones(2))).max() < 1.0  # never exactly +-1 (the safe tanh)
