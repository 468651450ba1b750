"""Collectors: a trained agent's policy (and the planner) rolled out by torchrl's Collector and
MultiSyncCollector with real envs, the energy planner as an env transform in ParallelEnv workers, and the
episodes written to a replay buffer and an OGBench file that both loaders read. No warning is silenced."""
import gc
import json
from pathlib import Path

import ogbench
import pytest
import torch
from torchrl.collectors import Collector
from torchrl.data import LazyMemmapStorage, TensorDictReplayBuffer
from torchrl.envs import EnvCreator, ParallelEnv

from torchrl_ebm.data import read_ogbench_file
from torchrl_ebm.envs import make_ogbench_env
from torchrl_ebm.modules import HilbertEncoder, make_skill_actor, TransitionEnergy
from torchrl_ebm.planning import EnergyPlanner, EnergyPlannerTransform, RefinementActor
from torchrl_ebm.trainers import train
from torchrl_ebm.trainers.collect import collect_checkpoint, collect_episodes, write_ogbench_file


def _planner():
    torch.manual_seed(0)
    return EnergyPlanner(HilbertEncoder(2, latent_dim=4, num_cells=(8,)), TransitionEnergy(4, num_cells=(8,)), steps=1)


@pytest.mark.parametrize("workers", [1, 2])  # Collector; MultiSyncCollector with 2 env processes
def test_the_refinement_actor_is_collected_into_episodes_and_an_ogbench_file(workers, tmp_path):
    policy = RefinementActor(_planner(), make_skill_actor(2, 4, 2, num_cells=(8,))).eval()
    episodes = collect_episodes(policy, "pointmaze-medium-navigate", episodes=3, workers=workers,
                                task_ids=list(range(1, workers + 1)), max_episode_steps=8, progress=False)
    assert len(episodes) == 3
    for ep in episodes:  # whole episodes: the time limit (or the goal) ends each, nothing after it
        assert ep.shape[0] <= 8 and bool(ep["next", "done"][-1]) and not bool(ep["next", "done"][:-1].any())
        torch.testing.assert_close(ep["observation"][1:], ep["next", "observation"][:-1])
    path = write_ogbench_file(episodes, tmp_path / "collected.npz")
    ours = read_ogbench_file(path)
    theirs = ogbench.load_dataset(str(path))  # OGBench's own loader: one transition per step
    n = sum(ep.shape[0] for ep in episodes)
    assert ours["observations"].shape == (n + 3, 2) and theirs["observations"].shape[0] == n


def test_the_planner_transform_runs_in_parallel_env_workers_under_a_collector():
    planner = _planner()
    env = ParallelEnv(2, EnvCreator(lambda: make_ogbench_env("pointmaze-medium-navigate", max_episode_steps=5)
                                    .append_transform(EnergyPlannerTransform(planner))))
    collector = Collector(env, make_skill_actor(2, 4, 2, num_cells=(8,)), frames_per_batch=10, total_frames=10,
                          auto_register_policy_transforms=False)
    try:
        (batch,) = list(collector)
    finally:
        collector.shutdown()
        del collector
        gc.collect()
    assert batch.shape == (2, 5) and batch["skill"].shape == (2, 5, 4)
    torch.testing.assert_close(batch["skill"].norm(dim=-1), torch.ones(2, 5))  # unit directions to the subgoal


def test_the_collect_recipe_writes_a_buffer_a_dataset_and_a_summary(small_navigate, compose_cfg, data_dir, tmp_path):
    run = tmp_path / "gcbc"
    train(compose_cfg("train", ["agent=gcbc", "size=tiny", "train.steps=4", "train.val_interval=0",
                                "eval.episodes_per_task=1", "eval.max_episode_steps=3", "logger.backend=",
                                f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}",
                                "data.generate_if_missing=false"]), run, progress=False)
    cfg = compose_cfg("collect", [f"checkpoint={run / 'gcbc_model.pt'}", "episodes=2", "max_episode_steps=6",
                                  "workers=2", "task_ids=[1,2]"])
    from torchrl_ebm.errors import OGBenchInputError
    with pytest.raises(OGBenchInputError, match="needs at least 2 workers"):
        collect_checkpoint(compose_cfg("collect", [f"checkpoint={run / 'gcbc_model.pt'}", "task_ids=[1,2]"]),
                           tmp_path / "refused", progress=False)
    out = collect_checkpoint(cfg, tmp_path / "collect", progress=False)
    summary = json.loads((tmp_path / "collect" / "collect.json").read_text())
    assert summary["episodes"] == 2 and summary["policy"] == "gcbc" and len(summary["lengths"]) == 2
    buffer = TensorDictReplayBuffer(storage=LazyMemmapStorage(summary["transitions"], scratch_dir=tmp_path / "load"))
    buffer.loads(out["replay_buffer"])
    assert len(buffer) == summary["transitions"] == sum(summary["lengths"])
    assert Path(out["dataset"]).exists() and read_ogbench_file(out["dataset"])["terminals"].sum() == 2
