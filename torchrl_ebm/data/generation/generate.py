"""Generate an OGBench locomaze dataset locally, in the official ``.npz`` format.

Writes ``<out_dir>/<dataset_id>.npz`` (``num_episodes`` episodes) and ``<dataset_id>-val.npz``
(``num_episodes // 10`` more), with OGBench's keys and dtypes (``observations``, ``actions``,
``qpos``, ``qvel`` float32; ``terminals`` bool; ``np.savez_compressed``), so the files load with
``ogbench.load_dataset`` unchanged. A ``<dataset_id>.json`` sidecar records how they were made.
Files are written to temporary names and renamed, so an interrupted run leaves nothing that
looks complete. Datasets larger than ``spill_above_bytes`` (the 5M-transition explore datasets: ~1.5 GB
of arrays) are collected into disk-backed arrays (``np.memmap``, in a temporary folder beside the
output) and compressed from there in 16 MiB pieces, so memory stays bounded whatever the size.
"""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from torchrl_ebm.checkpoint import atomic_write, atomic_write_text, terminate_cleanly
from torchrl_ebm.data.generation.collect import EpisodeArrays, collect_episode
from torchrl_ebm.data.generation.policies import DirectionPolicy, make_direction_policy
from torchrl_ebm.data.generation.simulator import LocomazeSimulator
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.tasks import get_task, OGBenchTask, turned_over

__all__ = ["GenerationConfig", "generate_dataset", "default_data_dir", "dataset_paths"]

_FIELDS = ("observations", "actions", "terminals", "qpos", "qvel")


def default_data_dir() -> Path:
    """``$OGBENCH_DATA_DIR`` or OGBench's own default ``~/.ogbench/data``."""
    return Path(os.environ.get("OGBENCH_DATA_DIR", "~/.ogbench/data")).expanduser()


def dataset_paths(task: OGBenchTask | str, data_dir: str | Path | None = None) -> tuple[Path, Path]:
    """``(train_path, val_path)`` of a task's dataset files."""
    task = get_task(task)
    root = Path(data_dir).expanduser() if data_dir is not None else default_data_dir()
    return root / f"{task.dataset_id}.npz", root / f"{task.dataset_id}-val.npz"


@dataclass
class GenerationConfig:
    """What to collect. ``None`` fields take the task's OGBench values."""

    task: str
    seed: int = 0
    num_episodes: int | None = None
    episode_length: int | None = None
    noise: float | None = None

    def resolved(self) -> GenerationConfig:
        task = get_task(self.task)
        cfg = GenerationConfig(
            task=task.name,
            seed=int(self.seed),
            num_episodes=task.num_episodes if self.num_episodes is None else int(self.num_episodes),
            episode_length=task.episode_length if self.episode_length is None else int(self.episode_length),
            noise=task.action_noise if self.noise is None else float(self.noise),
        )
        if cfg.num_episodes < 1:
            raise OGBenchInputError(f"num_episodes must be >= 1, got {cfg.num_episodes}")
        if cfg.episode_length < 1:
            raise OGBenchInputError(f"episode_length must be >= 1, got {cfg.episode_length}")
        if not (cfg.noise >= 0 and np.isfinite(cfg.noise)):
            raise OGBenchInputError(f"noise must be a finite number >= 0, got {cfg.noise}")
        return cfg


# --- worker side -------------------------------------------------------------------
_WORKER: dict = {}


def _init_worker(cfg: GenerationConfig, expert: DirectionPolicy | None) -> None:
    if expert is not None:  # a network queried at batch 1: one thread per worker process
        import torch

        torch.set_num_threads(1)
    task = get_task(cfg.task)
    _WORKER["cfg"] = cfg
    _WORKER["task"] = task
    _WORKER["sim"] = LocomazeSimulator(task)
    _WORKER["layout"] = task.layout()
    _WORKER["policy"] = make_direction_policy(task, expert)


def _collect_chunk(episode_indices: list[int]) -> list[tuple[int, EpisodeArrays]]:
    cfg, task = _WORKER["cfg"], _WORKER["task"]
    return [
        (
            i,
            collect_episode(
                _WORKER["sim"],
                _WORKER["layout"],
                _WORKER["policy"],
                dataset_type=task.dataset_type,
                episode_length=cfg.episode_length,
                noise=cfg.noise,
                goal_tolerance=task.goal_tolerance,
                seed=cfg.seed,
                episode_index=i,
            ),
        )
        for i in episode_indices
    ]


# --- driver side -------------------------------------------------------------------
def default_workers(rows: int) -> int:
    """Collection processes for a dataset of ``rows`` rows when none are asked for: one below 200k rows
    (worker start-up, seconds, only pays off for real datasets), else every CPU core, at most 8."""
    return 1 if rows < 200_000 else min(os.cpu_count() or 1, 8)


def _atomic_savez(path: Path, arrays: dict[str, np.ndarray]) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)

    atomic_write(path, write)


@terminate_cleanly()  # a kill (SIGTERM) mid-collection still removes the disk-backed arrays and temporaries
def generate_dataset(
    task: OGBenchTask | str,
    data_dir: str | Path | None = None,
    *,
    seed: int = 0,
    num_episodes: int | None = None,
    episode_length: int | None = None,
    noise: float | None = None,
    workers: int | None = None,
    expert: DirectionPolicy | str | Path | None = None,
    overwrite: bool = False,
    progress: bool = True,
    spill_above_bytes: int = 2**30,
) -> tuple[Path, Path]:
    """Collect a dataset with OGBench's procedure and write the train and ``-val`` files.

    Args:
        task: task name or :class:`OGBenchTask`.
        data_dir: output folder (default: :func:`default_data_dir`).

    Keyword Args:
        seed: base seed; episode ``i`` uses ``SeedSequence([seed, i])``.
        num_episodes: overrides the task's OGBench value.
        episode_length: overrides the task's OGBench value.
        noise: overrides the task's OGBench value.
        workers: collection processes (default: all CPU cores, at most 8; one for small datasets).
        expert: the direction-following policy, or the path of an ``ant_expert.pt``
            (antmaze; default: the expert shipped with the package, :data:`~torchrl_ebm.experts.DEFAULT_ANT_EXPERT`).
        overwrite: regenerate even if both files exist.
        progress: show a tqdm bar.
        spill_above_bytes: datasets whose arrays would take more than this many bytes are collected
            into disk-backed arrays in a temporary folder beside the output (removed afterwards), not
            in memory.

    Returns:
        ``(train_path, val_path)``.
    """
    cfg = GenerationConfig(str(get_task(task).name), seed, num_episodes, episode_length, noise).resolved()
    task = get_task(cfg.task)
    if task.agent != "point" or expert is not None:
        from torchrl_ebm.experts.ant import resolve_expert

        expert = resolve_expert(task, expert)
    make_direction_policy(task, expert)  # fail fast, before any worker starts
    train_path, val_path = dataset_paths(task, data_dir)
    if train_path.exists() and val_path.exists() and not overwrite:
        return train_path, val_path
    train_path.parent.mkdir(parents=True, exist_ok=True)

    n_train, n_val = cfg.num_episodes, cfg.num_episodes // 10
    n_total, rows = n_train + n_val, cfg.episode_length + 1
    if workers is None:  # worker start-up (~seconds) only pays off for real datasets
        workers = default_workers(n_total * rows)
    workers = max(1, min(int(workers), n_total))
    chunk = max(1, min(16, n_total // (4 * workers) or 1))
    chunks = [list(range(s, min(s + chunk, n_total))) for s in range(0, n_total, chunk)]

    out: dict[str, np.ndarray] | None = None
    reached = np.zeros(n_total, dtype=np.int64)
    flipped = np.zeros(n_total, dtype=bool)  # ant: the episode turned the ant upside down at some step
    start = time.perf_counter()
    bar = tqdm(total=n_total, desc=f"generate {task.dataset_id}", unit="ep", disable=not progress)
    spill: tempfile.TemporaryDirectory | None = None  # created only when the dataset is collected on disk

    def cleanup() -> None:
        if spill is not None:
            spill.cleanup()

    def allocate(ep: EpisodeArrays) -> dict[str, np.ndarray]:
        shapes = {k: ((n_total * rows, *getattr(ep, k).shape[1:]), getattr(ep, k).dtype) for k in _FIELDS}
        nbytes = sum(int(np.prod(shape)) * np.dtype(dtype).itemsize for shape, dtype in shapes.values())
        if nbytes <= spill_above_bytes:
            return {k: np.empty(shape, dtype) for k, (shape, dtype) in shapes.items()}
        nonlocal spill
        spill = tempfile.TemporaryDirectory(prefix=f".{task.dataset_id}-arrays-", dir=train_path.parent)
        arrays = {}
        for k, (shape, dtype) in shapes.items():
            path = Path(spill.name) / f"{k}.bin"
            with open(path, "wb") as f:  # reserve the space: a full disk is an OSError here, not a SIGBUS later
                size = int(np.prod(shape)) * np.dtype(dtype).itemsize
                if hasattr(os, "posix_fallocate") and size:
                    os.posix_fallocate(f.fileno(), 0, size)
            arrays[k] = np.memmap(path, dtype=dtype, mode="r+", shape=shape)
        return arrays

    def place(results):
        nonlocal out
        for i, ep in results:
            if out is None:
                out = allocate(ep)
            for k in _FIELDS:
                out[k][i * rows : (i + 1) * rows] = getattr(ep, k)
            reached[i] = ep.goals_reached
            if task.agent == "ant":
                flipped[i] = bool(turned_over(ep.qpos).any())
        bar.update(len(results))

    threads = torch.get_num_threads()  # in-process collection sets one thread for the expert: restored below
    try:
        if workers == 1:
            _init_worker(cfg, expert)
            for c in chunks:
                place(_collect_chunk(c))
        else:
            ctx = mp.get_context("spawn")
            with ctx.Pool(workers, initializer=_init_worker, initargs=(cfg, expert)) as pool:
                try:
                    for results in pool.imap_unordered(_collect_chunk, chunks):
                        place(results)
                except BaseException:  # the arrays go before the pool's teardown (which can block if a worker
                    out = None         # killed with the parent died holding a queue lock)
                    cleanup()
                    raise
    except BaseException:
        out = None  # (a memmap holds its file open)
        cleanup()
        raise
    finally:
        bar.close()
        _WORKER.clear()
        torch.set_num_threads(threads)
    collect_seconds = time.perf_counter() - start

    split = n_train * rows
    spilled = spill is not None
    try:  # the disk-backed arrays (if any) are removed once both files are written, or on error
        _atomic_savez(train_path, {k: v[:split] for k, v in out.items()})
        _atomic_savez(val_path, {k: v[split:] for k, v in out.items()})
    finally:
        out = None
        cleanup()
    meta = {
        "generator": "torchrl_ebm.data.generation",
        "dataset_id": task.dataset_id,
        "official_ogbench_dataset": task.official,
        "env_source": task.source,
        **asdict(cfg),
        "val_episodes": n_val,
        "train_transitions": n_train * cfg.episode_length,
        "collect_seconds": round(collect_seconds, 2),
        "total_seconds": round(time.perf_counter() - start, 2),
        "workers": workers,
        "disk_backed_arrays": spilled,
        # navigate: commanded goals reached per episode (each reached goal is replaced by a new one);
        # stitch: the fraction of episodes that reach their goal; explore: no goal
        "goals_reached_per_episode": None if task.dataset_type == "explore" else
        round(float(reached[:n_train].mean()), 3),
        # ant: the fraction of (training) episodes in which the noisy expert turns the ant upside down
        # (it cannot right itself: the rest of such an episode is spent on its back)
        "episodes_turned_over": round(float(flipped[:n_train].mean()), 4) if task.agent == "ant" else None,
    }
    meta_path = train_path.with_suffix(".json")
    atomic_write_text(meta_path, json.dumps(meta, indent=2))
    return train_path, val_path
