"""MKL's fast kernels on AMD CPUs: what it is, when it applies, and how to turn it off.

PyTorch's x86 wheels do their float32 matmuls with Intel oneMKL. MKL chooses its kernels by asking
whether the CPU is an Intel one (``mkl_serv_intel_cpu_true``) and, on other vendors' CPUs, takes a
generic path that ignores most of the instruction set: on this project's AMD EPYC machines (AVX-512)
MKL's generic AVX2 kernel runs where its AVX-512 one could (256-512-wide ``sgemm`` 1.0-2x slower in our
A/Bs on a noisy VM), and the training updates of every agent are mostly matmuls (``docs/results.md``, speed section). The dispatch
is an internal function of the MKL inside ``libtorch_cpu.so``; a definition of it that is loaded into
the process's global symbol scope *before torch is imported* is the one MKL's calls resolve to. This
module loads such a definition (``torchrl_ebm/_native/mkl_intel_path.c``, built with the package) at
``import torchrl_ebm``, so MKL then picks its kernels by the CPU's instruction set as it does on Intel.

No PyTorch setting does this (``torch.backends.mkl`` has no dispatch control, and MKL's documented
``MKL_ENABLE_INSTRUCTIONS`` / ``MKL_CBWR`` only restrict the Intel path; ``MKL_DEBUG_CPU_TYPE`` was
removed from MKL in 2020), hence a loader of our own.

Control it with the environment variable ``TORCHRL_EBM_MKL_INTEL_PATH``:

- ``auto`` (default): on Linux x86-64 with an ``AuthenticAMD`` CPU that has AVX2 and FMA;
- ``1``: on any Linux x86-64 CPU (on an Intel CPU MKL already takes that path: a no-op);
- ``0``: never (MKL's own choice).

It only takes effect when ``torchrl_ebm`` is imported before ``torch`` (the recipes do); otherwise
:func:`mkl_intel_path` says so. Results are the same computation with a different kernel: equal to
float32 rounding, not bit for bit (``tests/test_cpu.py`` checks matmuls against the default path).
This module imports nothing heavy (no torch), so that it can run first.
"""
from __future__ import annotations

import ctypes
import importlib.util
import os
import platform
import sys
from pathlib import Path

__all__ = ["ENV_VAR", "mkl_intel_path", "enable_mkl_intel_path", "machine_info"]

ENV_VAR = "TORCHRL_EBM_MKL_INTEL_PATH"
_MODES = ("auto", "1", "0")
_status: dict | None = None


def _cpuinfo() -> tuple[str | None, str | None, set[str]]:
    """``(model name, vendor_id, flags)`` from one read of ``/proc/cpuinfo`` (x86 ``flags`` and Arm
    ``Features``, over all cores); ``(None, None, set())`` where it cannot be read."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return None, None, set()

    def first(key: str) -> str | None:
        return next((line.split(":", 1)[1].strip() for line in lines if line.startswith(key)), None)

    flags = {f for line in lines if line.startswith(("flags", "Features")) for f in line.split(":", 1)[1].split()}
    return first("model name"), first("vendor_id"), flags


def _cpu_vendor_and_flags() -> tuple[str | None, set[str]]:
    """``(vendor_id, flags)`` of :func:`_cpuinfo`."""
    _, vendor, flags = _cpuinfo()
    return vendor, flags


def machine_info() -> dict:
    """The machine a result was measured on, recorded beside it: ``{"cpu": model name, "cores": usable CPUs,
    "isa": widest of amx / avx512 / avx2 / other, "torch": version}`` (``None`` where unreadable). Speed figures
    compare only within one machine (the project's CPUs differ 3x between sessions); this says which one.
    Every record of a time (training results, pipeline summaries, benchmarks, the table's cost) carries it."""
    import torch

    model, _, flags = _cpuinfo()
    isa = next((name for name, flag in (("amx", "amx_tile"), ("avx512", "avx512f"), ("avx2", "avx2")) if flag in flags),
               "other" if flags else None)
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count()
    return {"cpu": model or platform.processor() or None, "cores": cores, "isa": isa, "torch": torch.__version__}


def _shim_path() -> str | None:
    spec = importlib.util.find_spec("torchrl_ebm._mkl_intel_path")
    return spec.origin if spec is not None and spec.origin and spec.origin != "built-in" else None


def enable_mkl_intel_path(mode: str | None = None) -> dict:
    """Load the dispatch shim if ``mode`` (default: ``$TORCHRL_EBM_MKL_INTEL_PATH`` or ``auto``) asks for it
    on this machine; returns (and remembers) the status that :func:`mkl_intel_path` reports.

    Raises:
        ValueError: for a mode other than ``auto``, ``1`` or ``0``.
    """
    global _status
    mode = (os.environ.get(ENV_VAR, "auto") if mode is None else str(mode)).strip().lower()
    if mode not in _MODES:
        raise ValueError(f"{ENV_VAR} must be one of {', '.join(_MODES)}; got {mode!r}")
    vendor, flags = _cpu_vendor_and_flags()

    def done(active: bool, reason: str) -> dict:
        global _status
        _status = {"active": active, "mode": mode, "vendor": vendor, "reason": reason}
        return _status

    if _status is not None and _status["active"]:
        return _status  # loaded once: it stays for the life of the process
    if mode == "0":
        return done(False, f"{ENV_VAR}=0: MKL's own dispatch")
    if sys.platform != "linux" or platform.machine().lower() not in ("x86_64", "amd64"):
        return done(False, "only for Linux x86-64 (MKL's CPU dispatch)")
    if mode == "auto" and not (vendor == "AuthenticAMD" and {"avx2", "fma"} <= flags):
        return done(False, f"auto: not an AMD CPU with AVX2 and FMA (vendor {vendor})")
    if "torch" in sys.modules:
        return done(False, "torch was imported before torchrl_ebm: MKL's dispatch is already bound "
                           "(import torchrl_ebm first)")
    path = _shim_path()
    if path is None:
        return done(False, "the shim torchrl_ebm._mkl_intel_path was not built (no C compiler at install)")
    try:
        ctypes.CDLL(path, mode=os.RTLD_GLOBAL | os.RTLD_NOW)
    except OSError as err:
        return done(False, f"could not load {path}: {err}")
    return done(True, "MKL dispatches by instruction set (its Intel path)")


def mkl_intel_path() -> dict:
    """``{"active", "mode", "vendor", "reason"}``: whether MKL was given its Intel path in this process, and why
    (recorded by the benchmark and in each run's results)."""
    return dict(_status) if _status is not None else enable_mkl_intel_path()
