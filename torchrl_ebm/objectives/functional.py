"""Running a loss's network with a given set of parameters, without tensordict's swap where none is needed.

torchrl's LossModules keep each network's parameters in ``<name>_params`` and run the network under
``params.to_module(network)``. That swap walks every leaf, sets it on the module and builds the
tensordict that restores the old ones: on 2 CPU cores about 0.2-0.4 ms per call, a dozen calls per
update step (GCIQL, HILP), about a fifth of the per-step dispatch overhead measured with tiny networks
(docs/results.md). Two cases need no generic swap:

- the network's parameters all live in :class:`~torchrl_ebm.modules.StackedEnsemble` containers (the
  value and critic ensembles): each ensemble reads its stacked parameters from the given tensordict
  for the duration (:meth:`StackedEnsemble.using`), one attribute instead of a walk over leaves;
- the network already holds exactly those tensors (a loss's own ``<name>_params``: torchrl builds them
  with ``TensorDict.from_module`` from the network, which keeps its parameters): nothing to do (an
  identity check of every leaf, about half the cost of the swap).

Anything else goes through ``params.to_module(network)`` as before; the result is the same function
in every case (tested against ``to_module``).
"""
from __future__ import annotations

import contextlib
import itertools
import weakref

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn

from torchrl_ebm.modules.ensemble import StackedEnsemble

__all__ = ["swap_params"]

# module -> [(key prefix of an ensemble's stacked parameters, the ensemble)], or None when some
# parameter of the module lies outside every StackedEnsemble
_ENSEMBLE_LAYOUT: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _ensemble_layout(module: nn.Module):
    if module in _ENSEMBLE_LAYOUT:
        return _ENSEMBLE_LAYOUT[module]
    layout, covered = [], set()
    for name, sub in module.named_modules():
        if isinstance(sub, StackedEnsemble):
            prefix = tuple(name.split(".")) if name else ()
            layout.append((prefix + ("params",), sub))
            covered.update(id(t) for t in itertools.chain(sub.parameters(), sub.buffers()))
    own = list(itertools.chain(module.parameters(), module.buffers()))
    result = layout if layout and all(id(t) in covered for t in own) else None
    _ENSEMBLE_LAYOUT[module] = result
    return result


def _leaves(params: TensorDictBase) -> list[torch.Tensor]:
    # values(), not parameters(): a TensorDictParams' registered parameters do not follow a swap into it
    return list(params.values(True, True))


def holds(module: nn.Module, params: TensorDictBase) -> bool:
    """Whether ``module`` runs with exactly the tensors of ``params`` now: the leaves of
    ``TensorDict.from_module(module)`` (which, unlike ``module.parameters()``, follows a swap into a
    TensorDictParams inside it, e.g. a seed stack's) are those of ``params``, in order."""
    own = _leaves(TensorDict.from_module(module))
    theirs = _leaves(params)
    return len(own) == len(theirs) and all(a is b for a, b in zip(own, theirs))


def swap_params(params: TensorDictBase, module: nn.Module) -> contextlib.AbstractContextManager:
    """``with swap_params(params, module):`` runs ``module`` with ``params`` in place of its own,
    like ``with params.to_module(module):`` (the same function), faster where it can be (module docstring).

    Examples:
        >>> from tensordict import TensorDict
        >>> net = nn.Linear(2, 1)
        >>> zeros = TensorDict.from_module(net).detach().clone().zero_()
        >>> with swap_params(zeros, net):
        ...     net(torch.ones(1, 2)).item()
        0.0
    """
    layout = _ensemble_layout(module)
    if layout is not None:  # exact whatever the module holds now: the ensembles read params' tensors
        stack = contextlib.ExitStack()
        try:
            for prefix, ensemble in layout:
                stack.enter_context(ensemble.using(params.get(prefix)))
        except (KeyError, ValueError):  # not the ensembles' structure: the generic swap
            stack.close()
            return params.to_module(module)
        return stack
    if holds(module, params):
        return contextlib.nullcontext()
    return params.to_module(module)
