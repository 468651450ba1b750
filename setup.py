"""The one compiled part: a 10-line shim for MKL's CPU dispatch on non-Intel x86 CPUs (torchrl_ebm/cpu.py).
Optional: without a C compiler the package installs without it and runs at MKL's default speed."""
from setuptools import Extension, setup

setup(ext_modules=[Extension("torchrl_ebm._mkl_intel_path", ["torchrl_ebm/_native/mkl_intel_path.c"],
                             optional=True)])
