"""OGBench datasets as TorchRL offline replay buffers (TED layout, memmapped once)."""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from tensordict import TensorDict
from torchrl.data.datasets.common import BaseDatasetExperienceReplay
from torchrl.data.datasets.utils import _get_root_dir
from torchrl.data.replay_buffers import ImmutableDatasetWriter, Sampler, TensorStorage, Writer

from torchrl_ebm.checkpoint import terminate_cleanly
from torchrl_ebm.data.generation.generate import dataset_paths, default_data_dir, generate_dataset
from torchrl_ebm.data.ogbench_file import read_ogbench_file
from torchrl_ebm.data.ted import ogbench_to_ted
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.tasks import get_task

__all__ = ["OGBenchExperienceReplay"]

_CACHE_FORMAT = 1


class OGBenchExperienceReplay(BaseDatasetExperienceReplay):
    """An OGBench navigation dataset as a TorchRL replay buffer of TED transitions.

    The official ``.npz`` file (``<data_dir>/<dataset_id>[-val].npz``) is validated and
    converted once into a memory-mapped TensorDict under ``<root>/<dataset_id>[-val]``, then
    reused; the cache is rebuilt when the source file changes. Each sample is a TensorDict
    with ``observation``, ``action``, ``traj_id``, ``step_index``, optional ``qpos``/``qvel``,
    and ``("next", "observation" | "done" | "terminated" | "truncated")`` (see
    :func:`~torchrl_ebm.data.ted.ogbench_to_ted`).

    Args:
        dataset_id: task or dataset name, e.g. ``"pointmaze-medium-navigate"`` (``-v0`` optional).

    Keyword Args:
        split: ``"train"`` or ``"val"`` (the ``-val.npz`` file).
        batch_size: default sample size.
        root: cache folder (default ``~/.cache/torchrl/ogbench``).
        data_dir: folder of the ``.npz`` files (default ``$OGBENCH_DATA_DIR`` or ``~/.ogbench/data``).
        download: ``True`` fetches missing files with OGBench's downloader (needs network);
            ``"force"`` also rebuilds the cache.
        generate_if_missing: collect missing files locally with
            :func:`~torchrl_ebm.data.generation.generate_dataset` instead.
        sampler: as for :class:`~torchrl.data.TensorDictReplayBuffer`.
        writer: as for :class:`~torchrl.data.TensorDictReplayBuffer` (default: immutable).
        transform (Transform | None): as for :class:`~torchrl.data.TensorDictReplayBuffer`.
        prefetch: as for :class:`~torchrl.data.TensorDictReplayBuffer`.
        pin_memory: as for :class:`~torchrl.data.TensorDictReplayBuffer`.

    Examples:
        >>> ds = OGBenchExperienceReplay("pointmaze-medium-navigate", batch_size=256)  # doctest: +SKIP
        >>> ds.sample()["next", "observation"].shape  # doctest: +SKIP
        torch.Size([256, 2])
    """

    def __init__(
        self,
        dataset_id: str,
        *,
        split: str = "train",
        batch_size: int | None = None,
        root: str | Path | None = None,
        data_dir: str | Path | None = None,
        download: bool | str = False,
        generate_if_missing: bool = False,
        sampler: Sampler | None = None,
        writer: Writer | None = None,
        transform=None,
        prefetch: int | None = None,
        pin_memory: bool = False,
    ):
        if split not in ("train", "val"):
            raise OGBenchInputError(f"split must be 'train' or 'val', got {split!r}")
        if download not in (True, False, "force"):
            raise OGBenchInputError(f"download must be True, False or 'force', got {download!r}")
        self.task = get_task(dataset_id)
        self.dataset_id = self.task.dataset_id
        self.split = split
        self.data_dir = Path(data_dir).expanduser() if data_dir is not None else default_data_dir()
        self.root = Path(root).expanduser() if root is not None else Path(_get_root_dir("ogbench"))
        train_path, val_path = dataset_paths(self.task, self.data_dir)
        self.source_path = train_path if split == "train" else val_path

        if not self.source_path.exists():
            if generate_if_missing:
                generate_dataset(self.task, self.data_dir)
            elif download:
                import ogbench

                ogbench.download_datasets([self.dataset_id], str(self.data_dir))
        if download == "force" or not self._is_downloaded():
            self._build_cache()
        storage = TensorStorage(TensorDict.load_memmap(self.data_path))
        super().__init__(
            storage=storage,
            sampler=sampler,
            writer=writer if writer is not None else ImmutableDatasetWriter(),
            batch_size=batch_size,
            transform=transform,
            prefetch=prefetch,
            pin_memory=pin_memory,
        )

    # --- BaseDatasetExperienceReplay API ------------------------------------------
    @property
    def data_path_root(self) -> Path:
        return self.root

    @property
    def data_path(self) -> Path:
        return self.root / (self.dataset_id + ("-val" if self.split == "val" else ""))

    def _source_signature(self) -> dict:
        stat = self.source_path.stat()
        return {"format": _CACHE_FORMAT, "source": str(self.source_path.resolve()), "size": stat.st_size,
                "mtime_ns": stat.st_mtime_ns}

    @property
    def _meta_path(self) -> Path:
        return self.data_path / "ogbench_source.json"

    def _is_downloaded(self) -> bool:
        """True when the cache exists and was built from the current source file."""
        if not self._meta_path.exists():
            return False
        if not self.source_path.exists():
            return True  # cache without its source (e.g. the .npz was deleted): still usable
        try:
            return json.loads(self._meta_path.read_text()) == self._source_signature()
        except (OSError, json.JSONDecodeError):
            return False

    def _build_cache(self) -> None:
        if not self.source_path.exists():
            raise OGBenchInputError(
                f"{self.source_path}: dataset file not found. Generate it locally with "
                f"`python recipes/generate_dataset.py task={self.task.name}` "
                f"(or pass generate_if_missing=True / download=True)"
            )
        td = ogbench_to_ted(read_ogbench_file(self.source_path, self.task))
        tmp = self.data_path.with_name(self.data_path.name + f".tmp-{os.getpid()}")
        if tmp.exists():
            shutil.rmtree(tmp)
        with terminate_cleanly():  # a SIGTERM mid-write still removes the half-written cache
            try:
                td.memmap(prefix=tmp)
                (tmp / "ogbench_source.json").write_text(json.dumps(self._source_signature()))
                if self.data_path.exists():
                    shutil.rmtree(self.data_path)
                os.replace(tmp, self.data_path)
            finally:
                if tmp.exists():
                    shutil.rmtree(tmp)
