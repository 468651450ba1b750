"""Run setup shared by every training and evaluation entry point: device, precision, seeding, metrics."""
from __future__ import annotations

import contextlib
import functools
import random
import warnings
from collections.abc import Callable

import numpy as np
import torch

from torchrl_ebm.cpu import _cpu_vendor_and_flags
from torchrl_ebm.errors import OGBenchInputError

__all__ = ["seed_everything", "resolve_device", "autocast", "PRECISIONS", "MetricMeans", "log_metrics",
           "set_threads", "launcher_threads", "cpu_bfloat16_support", "SlowPrecisionWarning"]

PRECISIONS = {"float32": None, "bfloat16": torch.bfloat16}


def seed_everything(seed: int) -> None:
    """Seeds Python's, NumPy's and torch's global generators."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def launcher_threads() -> int | None:
    """Threads per job when this process is one job of a hydra multirun launched in parallel: the
    machine's cores divided by the jobs that run at once (joblib's ``n_jobs``; submitit's
    ``cpus_per_task``), at least 1; None outside such a sweep."""
    import os

    try:
        from hydra.core.hydra_config import HydraConfig

        hc = HydraConfig.get()
    except (ImportError, ValueError):  # not under hydra
        return None
    if str(hc.mode) != "RunMode.MULTIRUN":
        return None
    launcher = hc.launcher or {}
    cores = os.cpu_count() or 1
    if launcher.get("cpus_per_task"):  # submitit
        return max(1, int(launcher.cpus_per_task))
    if "submitit" in str(launcher.get("_target_", "")):  # submitit without cpus_per_task: jobs share the node
        return 1
    n_jobs = launcher.get("n_jobs")  # joblib: -1 = every core
    if n_jobs is not None:
        n_jobs = cores if int(n_jobs) < 0 else int(n_jobs)
        return max(1, cores // max(1, n_jobs))
    return None


def set_threads(threads: int | None) -> int | None:
    """``torch.set_num_threads``: ``threads`` when given, else :func:`launcher_threads` under a parallel
    hydra sweep (two processes with torch's default thread count on a small machine slow each other's
    small ops down by ~80x, OpenMP spinning). Returns the count set (None: torch's default)."""
    threads = int(threads) if threads else launcher_threads()
    if threads:
        torch.set_num_threads(threads)
    return threads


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


class SlowPrecisionWarning(UserWarning):
    """Mixed precision asked for where it is slower than float32 (a CPU without bfloat16 instructions)."""


@functools.cache
def cpu_bfloat16_support() -> bool | None:
    """Whether this CPU has bfloat16 matmul instructions (AMX-BF16 or AVX512-BF16 in ``/proc/cpuinfo``'s
    ``flags``, Arm's ``bf16`` in its ``Features``); None where that cannot be read."""
    flags = _cpu_vendor_and_flags()[1]
    if not flags:
        return None
    return bool(flags & {"amx_bf16", "avx512_bf16", "bf16"})  # x86 AMX / AVX512-BF16; Arm's bf16 feature


def autocast(precision: str, device: torch.device, *, warn: bool = True) -> Callable[[], contextlib.AbstractContextManager]:
    """A factory of the context for a training step's forward (the value is checked here, once):
    ``torch.autocast`` to bfloat16 for ``precision="bfloat16"`` (matmuls in bfloat16, outputs,
    losses and optimizer in float32), a no-op for ``"float32"``.

    bfloat16 on a CPU without bfloat16 instructions (no AMX-BF16 / AVX512-BF16) emulates them and is
    slower than float32 (measured 1.4-2.4x slower on an AVX-512 Xeon without AMX): that warns
    (:class:`SlowPrecisionWarning`; ``warn=False`` for measurements that time it on purpose)."""
    if precision not in PRECISIONS:
        raise OGBenchInputError(f"train.precision={precision!r}: expected one of {sorted(PRECISIONS)}")
    dtype = PRECISIONS[precision]
    if warn and dtype is not None and device.type == "cpu" and cpu_bfloat16_support() is False:
        warnings.warn("train.precision=bfloat16 on a CPU without bfloat16 instructions (no AMX-BF16 or "
                      "AVX512-BF16 in /proc/cpuinfo): bfloat16 is emulated there and slower than float32; use "
                      "train.precision=float32 (mixed precision pays on AMX CPUs and on GPUs, docs/gpu.md)",
                      SlowPrecisionWarning, stacklevel=2)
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
