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
