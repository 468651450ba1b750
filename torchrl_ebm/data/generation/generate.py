"""Generate an OGBench locomaze dataset locally, in the official ``.npz`` format.

Writes ``<out_dir>/<dataset_id>.npz`` (``num_episodes`` episodes) and ``<dataset_id>-val.npz``
(``num_episodes // 10`` more), with OGBench's keys and dtypes (``observations``, ``actions``,
``qpos``, ``qvel`` float32; ``terminals`` bool; ``np.savez_compressed``), so the files load with
``ogbench.load_dataset`` unchanged. A ``<dataset_id>.json`` sidecar records how they were made.
Files are written to temporary names and renamed, so an interrupted run leaves nothing that
looks complete. Datasets larger than ``spill_above_bytes`` (the 5M-transition explore datasets: ~1.5 GB
of arrays) are collected into disk-backed arrays (``np.memmap``, in a temporary folder beside the
output) and compressed from there in 16 MiB pieces, so memory stays bounded whatever the size. With
``resume=True`` such a collection keeps its arrays and a record of the finished episodes in
``<out_dir>/.<dataset_id>-partial/`` when it is interrupted, and the next call with the same settings
continues from there (each episode's seed depends only on its index, so the files are the same as an
uninterrupted run's).
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import multiprocessing as mp
import os
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from torchrl_ebm.checkpoint import atomic_write, atomic_write_text, terminate_cleanly
from torchrl_ebm.cpu import machine_info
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


def _expert_identity(expert: DirectionPolicy | None) -> str | None:
    """What a resumed collection checks its expert against: the sha256 of an expert file, else the policy's class."""
    if expert is None:
        return None
    path = getattr(expert, "path", None)
    if path is not None and Path(path).is_file():
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        return f"sha256:{h.hexdigest()}"
    return f"{type(expert).__module__}.{type(expert).__qualname__}"


class _Partial:
    """The disk-backed arrays of a resumable collection and its record of finished episodes.

    ``<folder>/settings.json`` (what is collected, the arrays' shapes and dtypes), one ``<field>.bin`` per
    array (``np.memmap``), and ``progress.npz`` (``done``, ``reached``, ``flipped`` per episode, the
    collection seconds so far). ``save`` flushes the arrays before it records an episode as done, so a
    record never claims an episode whose rows are not on disk."""

    def __init__(self, folder: Path, settings: dict, arrays: dict[str, np.ndarray], done: np.ndarray,
                 reached: np.ndarray, flipped: np.ndarray, seconds: float):
        self.folder, self.settings, self.arrays = folder, settings, arrays
        self.done, self.reached, self.flipped, self.seconds = done, reached, flipped, seconds

    @staticmethod
    def create(folder: Path, settings: dict, shapes: dict) -> dict[str, np.ndarray]:
        """The arrays, their space reserved, then ``settings.json`` (a folder without it is not a collection);
        on any failure (a full disk) the folder is removed."""
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        try:
            arrays = {k: _reserve(folder / f"{k}.bin", shape, dtype) for k, (shape, dtype) in shapes.items()}
            fields = {k: [list(shape), np.dtype(dtype).str] for k, (shape, dtype) in shapes.items()}
            atomic_write_text(folder / "settings.json", json.dumps({**settings, "fields": fields}, indent=2))
        except BaseException:
            arrays = None
            shutil.rmtree(folder, ignore_errors=True)
            raise
        return arrays

    @staticmethod
    def open(folder: Path, settings: dict) -> _Partial | None:
        """The collection in ``folder`` if it has these settings; None if there is none; an error naming
        the differing settings, or the damaged file, otherwise."""
        if not (folder / "settings.json").is_file():  # none, or one whose arrays were never all reserved
            if folder.exists():
                shutil.rmtree(folder, ignore_errors=True)
            return None
        try:
            saved = json.loads((folder / "settings.json").read_text())
            saved_fields = dict(saved["fields"])
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise OGBenchInputError(f"{folder}: unreadable settings.json of an unfinished collection ({e}); delete "
                                    "the folder or pass overwrite=True") from e
        differ = [f"{k}: {saved.get(k)!r} there, {v!r} now" for k, v in settings.items() if saved.get(k) != v]
        if differ:
            raise OGBenchInputError(f"{folder} holds an unfinished collection with other settings ({'; '.join(differ)}); "
                                    "delete the folder, or pass overwrite=True (recipes: overwrite=true) to start again")
        arrays = {}
        for k, (shape, dtype) in saved_fields.items():
            path, size = folder / f"{k}.bin", int(np.prod(shape)) * np.dtype(dtype).itemsize
            if not path.is_file() or path.stat().st_size != size:
                raise OGBenchInputError(f"{path}: missing or not {size} bytes in an unfinished collection; delete "
                                        f"{folder} or pass overwrite=True")
            arrays[k] = np.memmap(path, dtype=np.dtype(dtype), mode="r+", shape=tuple(shape))
        n = settings["episodes"]
        try:
            with np.load(folder / "progress.npz") as p:
                done, reached, flipped, seconds = p["done"], p["reached"], p["flipped"], float(p["seconds"])
        except FileNotFoundError:  # killed before its first record: nothing is done yet
            done, reached, flipped, seconds = np.zeros(n, bool), np.zeros(n, np.int64), np.zeros(n, bool), 0.0
        except (OSError, ValueError, KeyError) as e:
            raise OGBenchInputError(f"{folder / 'progress.npz'}: unreadable ({e}); delete {folder} or pass "
                                    "overwrite=True") from e
        if done.shape != (n,) or reached.shape != (n,) or flipped.shape != (n,):
            raise OGBenchInputError(f"{folder / 'progress.npz'}: not a record of {n} episodes; delete {folder} or "
                                    "pass overwrite=True")
        return _Partial(folder, saved, arrays, done.astype(bool), reached.astype(np.int64), flipped.astype(bool), seconds)

    def save(self, done: np.ndarray, reached: np.ndarray, flipped: np.ndarray, seconds: float) -> None:
        for a in self.arrays.values():
            a.flush()

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:
                np.savez(f, done=done, reached=reached, flipped=flipped, seconds=np.float64(seconds))

        atomic_write(self.folder / "progress.npz", write)


def _reserve(path: Path, shape, dtype) -> np.memmap:
    """A disk-backed array at ``path``, its space reserved: a full disk is an OSError here, not a SIGBUS later."""
    with open(path, "wb") as f:
        size = int(np.prod(shape)) * np.dtype(dtype).itemsize
        if hasattr(os, "posix_fallocate") and size:
            os.posix_fallocate(f.fileno(), 0, size)
    return np.memmap(path, dtype=dtype, mode="r+", shape=shape)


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
    resume: bool = False,
    save_every_seconds: float = 30.0,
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
        resume: a disk-backed collection (above ``spill_above_bytes``) keeps its arrays and its finished
            episodes in ``<data_dir>/.<dataset_id>-partial/`` (recorded every ``save_every_seconds`` and when
            it is interrupted: an error, Ctrl-C, SIGTERM), and a call with the same settings continues
            from there; the folder goes once both files are written. Without it (the default) an
            interrupted collection leaves nothing. An unfinished folder with other settings is an error
            (``overwrite=True`` starts again). In-memory collections are not resumable. One resumable
            collection of a dataset runs at a time (``flock``): a second waits, then returns the first's files.
        save_every_seconds: how often a resumable collection records its finished episodes.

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
    partial_dir = train_path.parent / f".{task.dataset_id}-partial"
    if train_path.exists() and val_path.exists() and not overwrite:
        if resume and partial_dir.exists():
            _leftover(partial_dir)
        return train_path, val_path
    train_path.parent.mkdir(parents=True, exist_ok=True)
    if resume:  # one resumable collection of a dataset at a time; a second waits, then finds the files
        lock = partial_dir.with_name(partial_dir.name + ".lock")
        with _locked(lock, task.dataset_id):
            if not (train_path.exists() and val_path.exists()) or overwrite:
                _collect_and_write(task, cfg, expert, train_path, val_path, partial_dir, workers=workers,
                                   progress=progress, spill_above_bytes=spill_above_bytes, resume=resume,
                                   overwrite=overwrite, save_every_seconds=save_every_seconds)
            # the files exist: the lock file goes (one waiting on it finds them too; an interrupted collection
            # never gets here and leaves it, empty, beside its kept folder)
            lock.unlink(missing_ok=True)
        return train_path, val_path
    return _collect_and_write(task, cfg, expert, train_path, val_path, partial_dir, workers=workers,
                              progress=progress, spill_above_bytes=spill_above_bytes, resume=resume,
                              overwrite=overwrite, save_every_seconds=save_every_seconds)


def _leftover(partial_dir: Path) -> None:
    """Beside existing files: a kept collection whose episodes are all done is what an interrupted clean-up
    left (removed); another one is an interrupted ``overwrite`` (kept, and said)."""
    try:
        with np.load(partial_dir / "progress.npz") as p:
            finished = bool(p["done"].all())
    except Exception:
        finished = False
    if finished:
        shutil.rmtree(partial_dir, ignore_errors=True)
    else:
        print(f"{partial_dir}: an unfinished collection is kept beside the existing files (overwrite=True continues "
              "it; or delete it)")


@contextlib.contextmanager
def _locked(path: Path, what: str):
    """An exclusive ``flock`` on ``path`` for the block (waits, saying so, while another process holds it)."""
    with open(path, "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            print(f"generate {what}: another process is collecting it; waiting for it ({path})")
            fcntl.flock(f, fcntl.LOCK_EX)
        yield


def _collect_and_write(task: OGBenchTask, cfg: GenerationConfig, expert: DirectionPolicy | None, train_path: Path,
                       val_path: Path, partial_dir: Path, *, workers: int | None, progress: bool,
                       spill_above_bytes: int, resume: bool, overwrite: bool,
                       save_every_seconds: float) -> tuple[Path, Path]:
    """The collection of :func:`generate_dataset` (its arguments, checked) and the files' writing."""
    n_train, n_val = cfg.num_episodes, cfg.num_episodes // 10
    n_total, rows = n_train + n_val, cfg.episode_length + 1
    if workers is None:  # worker start-up (~seconds) only pays off for real datasets
        workers = default_workers(n_total * rows)
    workers = max(1, min(int(workers), n_total))
    chunk = max(1, min(16, n_total // (4 * workers) or 1))

    out: dict[str, np.ndarray] | None = None
    reached = np.zeros(n_total, dtype=np.int64)
    flipped = np.zeros(n_total, dtype=bool)  # ant: the episode turned the ant upside down at some step
    done = np.zeros(n_total, dtype=bool)
    settings = {**asdict(cfg), "episodes": n_total, "rows_per_episode": rows, "expert": _expert_identity(expert)}
    partial = None
    if resume:
        try:
            partial = _Partial.open(partial_dir, settings)
        except OGBenchInputError:
            if not overwrite:
                raise
            shutil.rmtree(partial_dir)  # overwrite: a kept collection of other settings (or damaged) is discarded
    elif overwrite and partial_dir.exists():
        shutil.rmtree(partial_dir)
    earlier_seconds, resumed_episodes = 0.0, 0
    if partial is not None:  # an interrupted collection with these settings: continue it
        out, done, reached, flipped = partial.arrays, partial.done, partial.reached, partial.flipped
        earlier_seconds, resumed_episodes = partial.seconds, int(done.sum())
    remaining = [int(i) for i in np.flatnonzero(~done)]
    chunks = [remaining[s : s + chunk] for s in range(0, len(remaining), chunk)]
    workers = max(1, min(workers, len(chunks)))
    start = last_save = time.perf_counter()
    bar = tqdm(total=n_total, initial=resumed_episodes, desc=f"generate {task.dataset_id}", unit="ep",
               disable=not progress)
    spill: tempfile.TemporaryDirectory | None = None  # created only when the dataset is collected on disk

    def cleanup() -> None:
        if spill is not None:
            spill.cleanup()

    def keep() -> None:  # a resumable collection interrupted: record what is done, keep the folder
        if partial is None:
            return
        try:
            partial.save(done, reached, flipped, earlier_seconds + time.perf_counter() - start)
        except Exception as e:  # (the interruption is what is raised; the last periodic record stays)
            print(f"generate {task.dataset_id}: could not record the finished episodes ({e!r}); {partial.folder} "
                  "keeps its last record")
            return
        print(f"generate {task.dataset_id}: interrupted; {int(done.sum())} of {n_total} episodes kept in "
              f"{partial.folder} (the same call continues from them)")

    def allocate(ep: EpisodeArrays) -> dict[str, np.ndarray]:
        nonlocal spill, partial
        shapes = {k: ((n_total * rows, *getattr(ep, k).shape[1:]), getattr(ep, k).dtype) for k in _FIELDS}
        nbytes = sum(int(np.prod(shape)) * np.dtype(dtype).itemsize for shape, dtype in shapes.values())
        if nbytes <= spill_above_bytes:
            return {k: np.empty(shape, dtype) for k, (shape, dtype) in shapes.items()}
        if resume:
            arrays = _Partial.create(partial_dir, settings, shapes)
            partial = _Partial(partial_dir, settings, arrays, done, reached, flipped, 0.0)
            return arrays
        spill = tempfile.TemporaryDirectory(prefix=f".{task.dataset_id}-arrays-", dir=train_path.parent)
        return {k: _reserve(Path(spill.name) / f"{k}.bin", shape, dtype) for k, (shape, dtype) in shapes.items()}

    shapes_checked = not resumed_episodes

    def place(results):
        nonlocal out, last_save, shapes_checked
        for i, ep in results:
            if out is None:
                out = allocate(ep)
            elif not shapes_checked:  # a kept folder written by other code?
                for k in _FIELDS:
                    if out[k].shape[1:] != getattr(ep, k).shape[1:] or out[k].dtype != getattr(ep, k).dtype:
                        raise OGBenchInputError(f"{partial_dir}: its {k} rows are {out[k].shape[1:]} {out[k].dtype}, "
                                                f"this collection's {getattr(ep, k).shape[1:]} {getattr(ep, k).dtype}; "
                                                "delete the folder or pass overwrite=True")
                shapes_checked = True
            for k in _FIELDS:
                out[k][i * rows : (i + 1) * rows] = getattr(ep, k)
            reached[i] = ep.goals_reached
            if task.agent == "ant":
                flipped[i] = bool(turned_over(ep.qpos).any())
            done[i] = True  # after its rows: a record taken now never claims a half-written episode
        bar.update(len(results))
        if partial is not None and time.perf_counter() - last_save >= save_every_seconds:
            partial.save(done, reached, flipped, earlier_seconds + time.perf_counter() - start)
            last_save = time.perf_counter()

    threads = torch.get_num_threads()  # in-process collection sets one thread for the expert: restored below
    try:
        if not chunks:  # a resumed collection whose episodes are all on disk: only the files are left to write
            pass
        elif workers == 1:
            _init_worker(cfg, expert)
            for c in chunks:
                place(_collect_chunk(c))
        else:
            ctx = mp.get_context("spawn")
            with ctx.Pool(workers, initializer=_init_worker, initargs=(cfg, expert)) as pool:
                try:
                    for results in pool.imap_unordered(_collect_chunk, chunks):
                        place(results)
                except BaseException:  # the arrays go (or are recorded) before the pool's teardown (which can
                    keep()             # block if a worker killed with the parent died holding a queue lock)
                    partial = out = None
                    cleanup()
                    raise
    except BaseException:
        keep()
        partial = out = None  # (a memmap holds its file open)
        cleanup()
        raise
    finally:
        bar.close()
        _WORKER.clear()
        torch.set_num_threads(threads)
    collect_seconds = earlier_seconds + time.perf_counter() - start

    split = n_train * rows
    spilled = spill is not None or partial is not None
    if partial is not None:  # every episode is on disk: recorded, so an interrupted write starts from here
        partial.save(done, reached, flipped, collect_seconds)
    try:  # the disk-backed arrays (if any) are removed once both files are written, or on error
        _atomic_savez(train_path, {k: v[:split] for k, v in out.items()})
        _atomic_savez(val_path, {k: v[split:] for k, v in out.items()})
    finally:
        out = None
        cleanup()
    kept = partial.folder if partial is not None else None
    partial = None
    from torchrl_ebm.trainers.publish import code_version  # (the trainers package imports this one)

    meta = {
        "generator": "torchrl_ebm.data.generation",
        "dataset_id": task.dataset_id,
        "official_ogbench_dataset": task.official,
        "env_source": task.source,
        **asdict(cfg),
        "val_episodes": n_val,
        "train_transitions": n_train * cfg.episode_length,
        "collect_seconds": round(collect_seconds, 2),  # over every call of a resumed collection
        "total_seconds": round(earlier_seconds + time.perf_counter() - start, 2),
        "resumed_from_episodes": resumed_episodes,
        "workers": workers,
        "disk_backed_arrays": spilled,
        # navigate: commanded goals reached per episode (each reached goal is replaced by a new one);
        # stitch: the fraction of episodes that reach their goal; explore: no goal
        "goals_reached_per_episode": None if task.dataset_type == "explore" else
        round(float(reached[:n_train].mean()), 3),
        # ant: the fraction of (training) episodes in which the noisy expert turns the ant upside down
        # (it cannot right itself: the rest of such an episode is spent on its back)
        "episodes_turned_over": round(float(flipped[:n_train].mean()), 4) if task.agent == "ant" else None,
        # when, where and by which code: the times above hold on this machine only
        "generated_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": machine_info(),
        "code": code_version(),
    }
    meta_path = train_path.with_suffix(".json")
    atomic_write_text(meta_path, json.dumps(meta, indent=2))
    if kept is not None:  # after the files and their record: an interruption here leaves a folder the next call removes
        shutil.rmtree(kept, ignore_errors=True)
    return train_path, val_path
