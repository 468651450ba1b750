"""torchrl_ebm: goal-conditioned planning with energy-shaped latent world models, TorchRL-native."""
from torchrl_ebm.cpu import enable_mkl_intel_path

enable_mkl_intel_path()  # before anything imports torch (torchrl_ebm/cpu.py: MKL's fast kernels on AMD CPUs)
from torchrl_ebm.allocator import enable_keep_freed_memory  # noqa: E402

enable_keep_freed_memory()  # freed tensors' memory reused, not re-faulted each step (torchrl_ebm/allocator.py)

from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.tasks import OGBenchTask, get_task, list_tasks

__version__ = "0.1.0"
__all__ = ["OGBenchInputError", "OGBenchTask", "get_task", "list_tasks", "__version__"]
