"""torchrl_ebm/allocator.py: the modes, and that a freed tensor's memory is reused instead of faulted in again."""
import json
import os
import platform
import subprocess
import sys

import pytest

from torchrl_ebm.allocator import ALLOCATOR_ENV_VAR, enable_keep_freed_memory, keep_freed_memory

# A training step's pattern: the same 1.5 MB buffers allocated, written and freed every step (HILP's target
# encoder at the cpu size: [2, 768, 256] float32, 384 pages). Counts the page faults of 50 such steps after 5
# warm-up ones.
_PROBE = """
import json, resource
import torchrl_ebm
import torch
from torchrl_ebm.allocator import keep_freed_memory

def step():
    bufs = [torch.empty(2, 768, 256) for _ in range(4)]
    for b in bufs:
        b.fill_(1.0)
    return float(sum(b[0, 0, 0] for b in bufs))

for _ in range(5):
    step()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(50):
    step()
print(json.dumps({"status": keep_freed_memory(), "faults": resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before}))
"""


def _probe(mode: str) -> dict:
    env = {**os.environ, ALLOCATOR_ENV_VAR: mode, "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_modes():
    with pytest.raises(ValueError, match=f"{ALLOCATOR_ENV_VAR} must be one of auto, 0; got 'yes'"):
        enable_keep_freed_memory("yes")
    status = keep_freed_memory()  # this process's, decided when conftest imported torchrl_ebm
    assert set(status) == {"active", "mode", "reason", "mmap_threshold", "trim_threshold"}
    if status["active"]:  # once set it stays
        assert enable_keep_freed_memory("0")["active"] is True


@pytest.mark.skipif(sys.platform != "linux" or platform.libc_ver()[0] != "glibc", reason="glibc's mallopt only")
def test_freed_buffers_are_reused_not_faulted_in_again():
    on, off = _probe("auto"), _probe("0")
    assert on["status"]["active"] is True and on["status"]["mmap_threshold"] == 64 << 20
    assert off["status"]["active"] is False and off["status"]["mmap_threshold"] is None
    # Kept: the warm-up steps' memory is reused; a stray allocation may split the heap once, so one buffer
    # faulted in again (384 pages, seen once in CI) is allowed, faulting every step is not. glibc's defaults
    # hand the freed top of the heap back and fault it in again on most runs (5,159-7,360 faults in 50 steps
    # here) but not all (0 on one run in six, when its dynamic mmap threshold settles in time), so the
    # default's count is not asserted.
    assert on["faults"] <= 2 * 384, on
