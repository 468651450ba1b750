"""Ensembles as stacked parameters called under ``torch.vmap``."""
from __future__ import annotations

import copy
from collections.abc import Callable

import torch
from tensordict import TensorDict
from torch import nn

__all__ = ["StackedEnsemble"]


class StackedEnsemble(nn.Module):
    """``size`` independently initialised copies of a module, parameters stacked on dim 0.

    The copies come from calling ``factory`` ``size`` times (each keeps its own init), then
    ``TensorDict.from_modules`` stacks their parameters into one ``TensorDictParams`` of batch
    size ``[size]``; ``forward`` maps a stateless copy of the module over it with
    ``torch.vmap``. Inputs are shared by all members.

    Args:
        factory: builds one member (``nn.Module``).
        size: number of members.

    Keyword Args:
        use_vmap: ``False`` runs a Python loop over members instead (same result; for modules
            that vmap cannot batch).

    Shapes:
        ``forward(*inputs)``: inputs ``[*B, in_i]`` -> ``[size, *B, out]``.

    Examples:
        >>> ens = StackedEnsemble(lambda: nn.Linear(3, 2), 4)
        >>> ens(torch.zeros(5, 3)).shape
        torch.Size([4, 5, 2])
    """

    def __init__(self, factory: Callable[[], nn.Module], size: int, *, use_vmap: bool = True):
        super().__init__()
        if size < 1:
            raise ValueError(f"ensemble size must be >= 1, got {size}")
        members = [factory() for _ in range(size)]
        self.size = size
        self.use_vmap = use_vmap
        self.params = TensorDict.from_modules(*members, as_module=True)
        # A parameter-free skeleton the stacked parameters are swapped into (not a submodule,
        # so its placeholder tensors are neither trained nor saved).
        object.__setattr__(self, "_skeleton", members[0].to("meta"))
        self._inference_members: dict[int, tuple[int, nn.Module]] = {}
        self._first_key = next(iter(self.params.keys(True, True)))

    def _call_member(self, params: TensorDict, *inputs: torch.Tensor) -> torch.Tensor:
        with params.to_module(self._skeleton):
            return self._skeleton(*inputs)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        if self.use_vmap:
            in_dims = (0,) + (None,) * len(inputs)
            return torch.vmap(self._call_member, in_dims, randomness="error")(self.params, *inputs)
        return torch.stack([self._call_member(self.params[k], *inputs) for k in range(self.size)])

    def member(self, k: int, *inputs: torch.Tensor) -> torch.Tensor:
        """Output of member ``k`` only: ``[*B, out]``.

        With gradients disabled (planning, evaluation) it runs a cached plain copy of the module
        whose parameters are views of member ``k``'s stacked ones (so it follows training and
        ``load_state_dict``), skipping the per-call parameter swap.
        """
        first = self.params.get(self._first_key)
        if torch.is_grad_enabled() or torch._C._functorch.is_functorch_wrapped_tensor(first):
            return self._call_member(self.params[k], *inputs)  # training, or swapped in under vmap
        # valid while the stacked tensors are the same storage (in-place updates, load_state_dict);
        # rebuilt when they are swapped (to_module with other params), copied or moved
        ptr = first.data_ptr()
        cached = self._inference_members.get(k)
        if cached is None or cached[0] != ptr:
            module = copy.deepcopy(self._skeleton)
            self.params[k].detach().to_module(module)
            cached = self._inference_members[k] = (ptr, module)
        return cached[1](*inputs)
