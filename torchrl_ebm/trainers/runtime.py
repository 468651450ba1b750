"""Run setup shared by every training and evaluation entry point: device, precision, seeding, metrics."""
from __future__ import annotations

import contextlib
import functools
import random
from collections.abc import Callable

import numpy as np
import torch

from torchrl_ebm.errors import OGBenchInputError

__all__ = ["seed_everything", "resolve_device", "autocast", "PRECISIONS", "MetricMeans", "log_metrics",
           "set_threads"]

PRECISIONS = {"float32": None, "bfloat16": torch.bfloat16}


def seed_everything(seed: int) -> None:
    """Seeds Python's, NumPy's and torch's global generators."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def set_threads(threads: int | None) -> None:
    """``torch.set_num_threads`` when given: two processes with torch's default thread count on a
    small machine slow each other's small ops down by ~80x (OpenMP spinning)."""
    if threads:
        torch.set_num_threads(int(threads))


def resolve_device(name: str) -> torch.device:
    """``device`` as a torch device, with a clear error when it is not available here."""
    try:
        device = torch.device(name)
    except RuntimeError as err:
        raise OGBenchInputError(f"device={name!r} is not a torch device (cpu, cuda, cuda:1, ...)") from err
    if device.type == "cuda" and not torch.cuda.is_available():
        raise OGBenchInputError(f"device={name!r} was asked for but CUDA is not available on this machine")
    if device.type == "cuda" and device.index is not None and device.index >= torch.cuda.device_count():
        raise OGBenchInputError(f"device={name!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    return device


def autocast(precision: str, device: torch.device) -> Callable[[], contextlib.AbstractContextManager]:
    """A factory of the context for a training step's forward (the value is checked here, once):
    ``torch.autocast`` to bfloat16 for ``precision="bfloat16"`` (matmuls in bfloat16, outputs,
    losses and optimizer in float32), a no-op for ``"float32"``."""
    if precision not in PRECISIONS:
        raise OGBenchInputError(f"train.precision={precision!r}: expected one of {sorted(PRECISIONS)}")
    dtype = PRECISIONS[precision]
    return contextlib.nullcontext if dtype is None else functools.partial(torch.autocast, device.type, dtype=dtype)


class MetricMeans:
    """Accumulates detached scalar tensors without host syncs; ``.pop()`` returns floats."""

    def __init__(self):
        self._sums: dict[str, torch.Tensor] = {}
        self._count = 0

    def add(self, metrics) -> None:
        for k, v in metrics.items():
            v = v.detach()
            self._sums[k] = self._sums[k] + v if k in self._sums else v.clone()
        self._count += 1

    def pop(self) -> dict[str, float]:
        out = {k: (v / max(self._count, 1)).item() for k, v in self._sums.items()}
        self._sums, self._count = {}, 0
        return out


def log_metrics(logger, metrics: dict[str, float], step: int) -> None:
    if logger is not None:
        for k, v in metrics.items():
            logger.log_scalar(k, v, step=step)
