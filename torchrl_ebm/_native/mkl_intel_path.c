/* Tells Intel oneMKL (linked into PyTorch's x86 wheels) that the CPU is an Intel one, so that it
 * dispatches to the kernels it picks by the CPU's instruction set (AVX2 / AVX-512) instead of its
 * slower code path for other vendors' CPUs. MKL asks this function; a definition loaded into the
 * global symbol scope before torch is imported is found first. See torchrl_ebm/cpu.py. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

__attribute__((visibility("default"))) int mkl_serv_intel_cpu_true(void) { return 1; }

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_mkl_intel_path",
                                    "mkl_serv_intel_cpu_true for MKL's dispatch (torchrl_ebm.cpu)", -1, NULL};

PyMODINIT_FUNC PyInit__mkl_intel_path(void) { return PyModule_Create(&module); }
