"""MKL's Intel path on AMD CPUs (torchrl_ebm/cpu.py): the modes, the import-order rule, and that a matmul
gives the same numbers (to float32 rounding) with and without it."""
import json
import os
import subprocess
import sys

import pytest

from torchrl_ebm.cpu import _cpu_vendor_and_flags, _cpuinfo, _shim_path, enable_mkl_intel_path, ENV_VAR, mkl_intel_path

_PROBE = """
import json, sys
first = sys.argv[1]
if first == "torchrl_ebm":
    import torchrl_ebm
import torch
from torchrl_ebm.cpu import mkl_intel_path
torch.manual_seed(0)
a, b = torch.randn(300, 257), torch.randn(257, 129)
c, bmm = a @ b, torch.bmm(a.expand(2, 300, 257), b.expand(2, 257, 129))
print(json.dumps({"status": mkl_intel_path(), "sum": c.double().sum().item(), "c": c[:4, :4].tolist(),
                  "bmm": (bmm[1] - c).abs().max().item(), "norm": c.norm().item()}))
"""


def _probe(first: str, mode: str) -> dict:
    env = {**os.environ, ENV_VAR: mode, "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", _PROBE, first], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_modes():
    with pytest.raises(ValueError, match=f"{ENV_VAR} must be one of auto, 1, 0; got 'yes'"):
        enable_mkl_intel_path("yes")
    status = mkl_intel_path()  # this process's, decided when conftest imported torchrl_ebm
    assert set(status) == {"active", "mode", "vendor", "reason"}
    if status["active"]:  # once loaded it stays: a later call cannot unload it
        assert enable_mkl_intel_path("0")["active"] is True


def test_the_shim_is_built_and_exports_the_dispatch_symbol():
    import ctypes

    path = _shim_path()
    assert path is not None, "pip install -e . builds torchrl_ebm._mkl_intel_path (a C compiler is on CI)"
    assert ctypes.CDLL(path).mkl_serv_intel_cpu_true() == 1


def test_import_order_and_same_numbers():
    on, off, late = _probe("torchrl_ebm", "1"), _probe("torchrl_ebm", "0"), _probe("torch", "1")
    assert off["status"]["active"] is False
    assert late["status"]["active"] is False and "imported before torchrl_ebm" in late["status"]["reason"]
    vendor, flags = _cpu_vendor_and_flags()
    import platform

    if sys.platform == "linux" and platform.machine() == "x86_64":
        assert on["status"]["active"] is True, on["status"]
        auto = _probe("torchrl_ebm", "auto")
        assert auto["status"]["active"] is (vendor == "AuthenticAMD" and {"avx2", "fma"} <= flags)
    # another kernel, the same product to float32 rounding (257-term dot products of N(0, 1) entries)
    assert on["norm"] == pytest.approx(off["norm"], rel=1e-5)
    assert on["sum"] == pytest.approx(off["sum"], abs=1e-3 * 16)
    for row_on, row_off in zip(on["c"], off["c"]):
        assert row_on == pytest.approx(row_off, rel=1e-4, abs=1e-4)
    assert on["bmm"] < 1e-4 and off["bmm"] < 1e-4  # the batched path agrees with mm under both


def test_machine_info_names_the_cpu_its_cores_and_widest_vector_unit():
    import os

    import torch

    from torchrl_ebm.cpu import machine_info

    info = machine_info()
    assert set(info) == {"cpu", "cores", "isa", "torch"} and info["torch"] == torch.__version__
    assert 1 <= info["cores"] <= os.cpu_count()
    assert info["isa"] in ("amx", "avx512", "avx2", "other", None)
    _, flags = _cpu_vendor_and_flags()
    assert (info["isa"] == "avx2") == ("avx2" in flags and "avx512f" not in flags and "amx_tile" not in flags)
    model, vendor, all_flags = _cpuinfo()  # one read of /proc/cpuinfo gives all three
    assert (vendor, all_flags) == _cpu_vendor_and_flags() and (info["cpu"] == model or model is None)
