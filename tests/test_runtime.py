"""Run setup: mixed precision warns where it is slower (a CPU without bfloat16 instructions)."""
import warnings

import pytest
import torch

from torchrl_ebm.trainers import runtime


def test_bfloat16_on_a_cpu_without_bfloat16_units_warns(monkeypatch):
    monkeypatch.setattr(runtime, "cpu_bfloat16_support", lambda: False)
    with pytest.warns(runtime.SlowPrecisionWarning, match="slower than float32"):
        runtime.autocast("bfloat16", torch.device("cpu"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        runtime.autocast("float32", torch.device("cpu"))  # float32 never warns
        runtime.autocast("bfloat16", torch.device("cpu"), warn=False)  # a benchmark times it on purpose
        monkeypatch.setattr(runtime, "cpu_bfloat16_support", lambda: True)
        runtime.autocast("bfloat16", torch.device("cpu"))  # AMX / AVX512-BF16: no warning


def test_the_cpu_flags_are_read():
    assert runtime.cpu_bfloat16_support() in (True, False, None)
