"""torchrl's ``SoftUpdate`` as one ``torch._foreach_lerp_`` over all target tensors."""
from __future__ import annotations

import torch
from torchrl.objectives import SoftUpdate

__all__ = ["ForeachSoftUpdate"]


class ForeachSoftUpdate(SoftUpdate):
    """:class:`~torchrl.objectives.SoftUpdate` (``target <- target + tau (online - target)``) in one kernel call.

    torchrl's ``step`` walks the source/target TensorDicts and calls ``lerp_`` on each sub-TensorDict
    (building ``.data`` views each time); this one collects the leaf tensors and applies a single
    ``torch._foreach_lerp_`` — the same numbers (tested), about a third of the time for HILP's
    losses. Same constructor (``tau`` or ``eps``) and checks.

    Examples:
        >>> from torchrl_ebm.modules import HilbertEncoder
        >>> from torchrl_ebm.objectives import HilbertRepresentationLoss
        >>> loss = HilbertRepresentationLoss(HilbertEncoder(2, latent_dim=4, num_cells=(8,)))
        >>> updater = ForeachSoftUpdate(loss, tau=0.005)
        >>> updater.step()
    """

    def _pairs(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        sources, targets = self._sources, self._targets
        source_list, target_list = [], []
        for key, source in sources.items(True, True):
            key = (key,) if isinstance(key, str) else key
            target = targets.get(("target_" + key[0], *key[1:]))
            if target.requires_grad:
                raise RuntimeError(f"the target parameter {key} is part of a graph.")
            source_list.append(source)
            target_list.append(target)
        return source_list, target_list

    @torch.no_grad()
    def step(self) -> None:
        if not self.initialized:
            raise RuntimeError(f"{type(self).__name__} must be initialized (`init_()`) before calling step()")
        sources, targets = self._pairs()
        torch._foreach_lerp_(targets, sources, 1 - self.eps)
