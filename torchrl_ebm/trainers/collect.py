"""Rollouts of a trained agent's policy with torchrl collectors, into a replay buffer and an OGBench file."""
from __future__ import annotations

import gc
import json
import time
from functools import partial
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.data import LazyMemmapStorage, TensorDictReplayBuffer
from torchrl.envs import EnvCreator
from torchrl.envs.utils import ExplorationType
from tqdm.auto import tqdm

from torchrl_ebm.agents import load_agent, OfflineData
from torchrl_ebm.checkpoint import atomic_write, atomic_write_text
from torchrl_ebm.data.ogbench_file import read_ogbench_file
from torchrl_ebm.envs import make_ogbench_env
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.tasks import get_task

__all__ = ["collect_episodes", "write_ogbench_file", "collect_checkpoint"]

_KEYS = ("observation", "goal", "action", "task_id")


def collect_episodes(policy, task, *, episodes: int, task_ids=(1,), workers: int = 1,
                     max_episode_steps: int | None = None, seed: int = 0, deterministic: bool = True,
                     progress: bool = True) -> list[TensorDict]:
    """``episodes`` complete episodes of ``policy`` on ``task``'s evaluation tasks, as torchrl collects them.

    Worker ``w`` (an env process of :class:`~torchrl.collectors.MultiSyncCollector` when ``workers > 1``,
    else the single env of a :class:`~torchrl.collectors.Collector`) runs task
    ``task_ids[w % len(task_ids)]``, seeded ``seed + w``; its env resets when an episode ends (at
    the goal or the time limit); ``workers`` must be at least ``len(task_ids)`` (each task needs a
    worker). Actions are the policy's deterministic ones (as in evaluation) unless
    ``deterministic=False`` (torchrl's ``ExplorationType.RANDOM``: sampled). Batches are cut back into
    episodes with the collector's ``("collector", "traj_ids")``; the first ``episodes`` to finish are
    returned (with several workers, short episodes finish first: the kept set leans towards them), each a TED
    tensordict ``[T]`` (``observation``, ``goal``, ``action``, ``("next", ...)`` with
    ``success``, ``done``). Actions are clipped to [-1, 1], as the env applies them.
    """
    task = get_task(task)
    if episodes < 1 or workers < 1:
        raise OGBenchInputError(f"episodes and workers must be >= 1, got {episodes} and {workers}")
    if workers < len(task_ids):
        raise OGBenchInputError(f"task_ids={list(task_ids)} needs at least {len(task_ids)} workers (one env per task), "
                                f"got workers={workers}")
    steps = task.eval_episode_length if max_episode_steps is None else int(max_episode_steps)
    makers = [EnvCreator(partial(make_ogbench_env, task, task_id=int(task_ids[w % len(task_ids)]), seed=seed + w,
                                 max_episode_steps=steps)) for w in range(workers)]
    # our policies need no transform from the env (auto_register_policy_transforms=False: nothing appended)
    common = {"frames_per_batch": workers * min(steps, 200), "total_frames": -1,
              "auto_register_policy_transforms": False,
              "exploration_type": ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM}
    collector = (Collector(makers[0], policy, **common) if workers == 1
                 else MultiSyncCollector(makers, policy, **common))
    done_episodes, running = [], {}
    bar = tqdm(total=episodes, desc=f"collect {task.name}", disable=not progress, leave=False)
    try:
        for batch in collector:
            rows = batch.reshape(-1) if batch.ndim == 1 else torch.cat([batch[w] for w in range(batch.shape[0])])
            ids = rows.get(("collector", "traj_ids")).reshape(-1)
            for traj in torch.unique_consecutive(ids).tolist():
                part = rows[ids == traj]
                running.setdefault(traj, []).append(part)
                if bool(part.get(("next", "done"))[-1]):
                    done_episodes.append(torch.cat(running.pop(traj)))
                    bar.update(1)
            if len(done_episodes) >= episodes:
                break
    finally:
        bar.close()
        collector.shutdown()
        del collector  # torchrl's weight-sync scheme must be finalised now (at interpreter exit it can hang)
        gc.collect()
    out = []
    for ep in done_episodes[:episodes]:
        keep = TensorDict({k: ep.get(k) for k in _KEYS if k in ep.keys()}, batch_size=ep.batch_size)
        keep.set("action", keep.get("action").clamp(-1.0, 1.0))
        keep.set("next", TensorDict({k: ep.get(("next", k)) for k in ("observation", "success", "done", "terminated",
                                                                         "truncated")}, batch_size=ep.batch_size))
        out.append(keep)
    return out


def write_ogbench_file(episodes: list[TensorDict], path: str | Path) -> Path:
    """The episodes as an OGBench dataset file (``observations`` with each episode's final state,
    ``actions`` (zeros on that final row, which has no action), ``terminals`` = 1 on it), readable
    by ``ogbench.load_dataset`` and :class:`~torchrl_ebm.data.OGBenchExperienceReplay`; checked by
    reading it back."""
    obs, act, term = [], [], []
    for ep in episodes:
        o = torch.cat([ep.get("observation"), ep.get(("next", "observation"))[-1:]])
        a = torch.cat([ep.get("action"), torch.zeros_like(ep.get("action")[:1])])
        t = torch.zeros(o.shape[0], dtype=torch.bool)
        t[-1] = True
        obs.append(o), act.append(a), term.append(t)
    path = Path(path)

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, observations=torch.cat(obs).numpy(), actions=torch.cat(act).numpy(),
                                terminals=torch.cat(term).numpy())
        read_ogbench_file(tmp)  # refuse to publish a file our own reader would refuse

    atomic_write(path, write)
    return path


def collect_checkpoint(cfg: DictConfig, out_dir: str | Path, *, progress: bool = True) -> dict:
    """``recipes/collect.py``: ``cfg.episodes`` episodes of a saved agent's policy (``cfg.policy``, default
    the agent's first method: the energy planner for ``ebm``) into ``<out>/replay_buffer`` (a torchrl
    ``TensorDictReplayBuffer`` on a ``LazyMemmapStorage``, dumped), ``<out>/<task>-collected.npz`` (OGBench's
    format) and ``<out>/collect.json`` (success and length of each episode)."""
    agent = load_agent(cfg.checkpoint, device="cpu")
    task = get_task(cfg.task or agent.task.name)
    torch.manual_seed(cfg.seed)
    name = cfg.policy or agent.available_methods()[0]
    policy = agent.policy(name, OfflineData(task, cfg.data.data_dir, cfg.data.cache_dir))
    start = time.perf_counter()
    episodes = collect_episodes(policy, task, episodes=int(cfg.episodes), task_ids=list(cfg.task_ids),
                                workers=int(cfg.workers), max_episode_steps=cfg.max_episode_steps, seed=int(cfg.seed),
                                deterministic=bool(cfg.deterministic), progress=progress)
    seconds = time.perf_counter() - start
    out_dir = Path(out_dir)
    flat = torch.cat(episodes)
    buffer = TensorDictReplayBuffer(storage=LazyMemmapStorage(flat.shape[0], scratch_dir=out_dir / "memmap"))
    buffer.extend(flat)
    buffer.dumps(out_dir / "replay_buffer")
    npz = write_ogbench_file(episodes, out_dir / f"{task.name}-collected.npz")
    summary = {
        "task": task.name, "agent": agent.name, "policy": name, "checkpoint": str(cfg.checkpoint),
        "episodes": len(episodes), "workers": int(cfg.workers), "transitions": int(flat.shape[0]),
        "success": [bool(ep.get(("next", "success"))[-1]) for ep in episodes],
        "lengths": [int(ep.shape[0]) for ep in episodes], "seconds": seconds,
        "replay_buffer": str(out_dir / "replay_buffer"), "dataset": str(npz),
        "config": OmegaConf.to_container(cfg, resolve=True),
    }
    summary["success_rate"] = sum(summary["success"]) / len(episodes)
    atomic_write_text(out_dir / "collect.json", json.dumps(summary, indent=2))
    return summary
