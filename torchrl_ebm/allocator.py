"""glibc's malloc keeps the memory of freed tensors for the next training step instead of returning it.

A CPU training step allocates and frees the same activation and gradient buffers every step (HILP at the cpu
size: hundreds of tensors of 0.1-1.5 MB). torch's CPU allocator is glibc's ``malloc``, which by default serves
large requests with fresh ``mmap``\\ s (above a threshold that it adapts, up to 32 MiB) and hands the top of its
heap back to the kernel once more than twice that threshold is free. Either way the next step's buffers are new
pages, and the first write to each 4 KiB page is a page fault: about 2,000 per HILP step (``ru_minflt``), at
~3 us each on this project's VMs, 5-13% of the step (``docs/results.md``, "Page faults"). Raising the two
thresholds (``mallopt(M_MMAP_THRESHOLD, 64 MiB)``, ``mallopt(M_TRIM_THRESHOLD, 1 GiB)``) lets freed buffers be
reused from the heap: the same computation, no faults after the first steps. Allocations above 64 MiB (datasets,
replay storages) are still mapped and unmapped as before; the process keeps up to 1 GiB of freed heap for reuse.

Why not a library setting: torch has no public CPU caching allocator (its caching allocator is CUDA's), and
glibc's documented ``MALLOC_MMAP_THRESHOLD_`` / ``MALLOC_TRIM_THRESHOLD_`` environment variables only act when
set before the process starts, which a ``python recipes/train.py`` user would have to know to do. ``mallopt``
acts from the moment it is called, so ``import torchrl_ebm`` calls it.

Control it with the environment variable ``TORCHRL_EBM_KEEP_FREED_MEMORY``:

- ``auto`` (default): on Linux with glibc;
- ``0``: never (glibc's defaults).

:func:`keep_freed_memory` reports what was done; each run's ``results.json`` records it. This module imports
nothing heavy (no torch).
"""
from __future__ import annotations

import ctypes
import os
import platform
import sys

__all__ = ["ALLOCATOR_ENV_VAR", "MMAP_THRESHOLD", "TRIM_THRESHOLD", "keep_freed_memory", "enable_keep_freed_memory"]

ALLOCATOR_ENV_VAR = "TORCHRL_EBM_KEEP_FREED_MEMORY"
MMAP_THRESHOLD = 64 << 20  # bytes: larger requests are still mmapped (and returned when freed)
TRIM_THRESHOLD = 1 << 30   # bytes of free heap top kept before any is returned to the kernel
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameter numbers (malloc.h)
_MODES = ("auto", "0")
_status: dict | None = None


def enable_keep_freed_memory(mode: str | None = None) -> dict:
    """Raise glibc's mmap and trim thresholds if ``mode`` (default: ``$TORCHRL_EBM_KEEP_FREED_MEMORY`` or
    ``auto``) asks for it on this machine; returns (and remembers) the status :func:`keep_freed_memory` reports.

    Raises:
        ValueError: for a mode other than ``auto`` or ``0``.
    """
    global _status
    mode = (os.environ.get(ALLOCATOR_ENV_VAR, "auto") if mode is None else str(mode)).strip().lower()
    if mode not in _MODES:
        raise ValueError(f"{ALLOCATOR_ENV_VAR} must be one of {', '.join(_MODES)}; got {mode!r}")

    def done(active: bool, reason: str) -> dict:
        global _status
        _status = {"active": active, "mode": mode, "reason": reason,
                   "mmap_threshold": MMAP_THRESHOLD if active else None,
                   "trim_threshold": TRIM_THRESHOLD if active else None}
        return _status

    if _status is not None and _status["active"]:
        return _status  # set once: the thresholds stay for the life of the process
    if mode == "0":
        return done(False, f"{ALLOCATOR_ENV_VAR}=0: glibc's default thresholds")
    libc_name, _ = platform.libc_ver()
    if sys.platform != "linux" or libc_name != "glibc":
        return done(False, "only for Linux with glibc (mallopt)")
    try:
        libc = ctypes.CDLL(None)
        ok = libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1 and libc.mallopt(_M_TRIM_THRESHOLD,
                                                                                    TRIM_THRESHOLD) == 1
    except (OSError, AttributeError) as err:
        return done(False, f"mallopt is not available: {err}")
    if not ok:
        return done(False, "glibc refused the thresholds (mallopt returned 0)")
    return done(True, "freed heap memory is kept for reuse (mmap threshold 64 MiB, trim threshold 1 GiB)")


def keep_freed_memory() -> dict:
    """``{"active", "mode", "reason", "mmap_threshold", "trim_threshold"}``: whether this process keeps freed
    memory for reuse, and why."""
    return dict(_status) if _status is not None else enable_keep_freed_memory()
