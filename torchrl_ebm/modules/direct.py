"""``DirectTensorDictModule``: a TensorDictModule that writes its tensor outputs directly."""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import dispatch, skip_existing, TensorDictModule

__all__ = ["DirectTensorDictModule"]


class DirectTensorDictModule(TensorDictModule):
    """:class:`~tensordict.nn.TensorDictModule` whose tensor outputs are written with ``TensorDict.set``.

    Same constructor, keys, ``state_dict`` layout and results as ``TensorDictModule``; only the
    writing differs. Why the library's own does not serve as is: tensordict 0.14's
    ``TensorDictModule`` passes every output through ``TensorDict.from_any``, which, for a plain
    tensor, calls ``importlib.util.find_spec("pandas")`` on each call, a search of the import path when
    pandas is not installed: 50-100 us per output tensor on our 2-core machines, against ~6 us for
    ``set``. A batch-1 planner decision writes six outputs (latent, subgoal, skill, loc_raw, loc,
    scale), so that search was about a third of it. The policies' modules (the planners' and HILP's
    skill modules, the actors' heads) use this class.

    Calls with positional extras, a ``tensordict_out`` or ``inplace`` other than True take
    ``TensorDictModule``'s own path; ``set_skip_existing(True)`` is honoured. Differences: a missing
    in_key raises a ``KeyError`` naming it (``TensorDictModule`` with ``strict=False`` passes ``None``
    to the module); the module must return tensors; ``method``, ``method_kwargs``, ``get_kwargs`` and
    keyword ``in_keys`` are refused.

    Examples:
        >>> from tensordict import TensorDict
        >>> m = DirectTensorDictModule(torch.nn.Linear(2, 3), in_keys=["x"], out_keys=["y"])
        >>> m(TensorDict(x=torch.zeros(4, 2), batch_size=[4]))["y"].shape
        torch.Size([4, 3])
        >>> m(x=torch.zeros(4, 2)).shape   # keyword inputs return the outputs, as TensorDictModule's
        torch.Size([4, 3])
    """

    def __init__(self, module, in_keys, out_keys=None, **kwargs):
        if isinstance(in_keys, dict):
            raise TypeError(f"{type(self).__name__} takes in_keys as a list (the module's positional inputs); "
                            "use TensorDictModule for keyword in_keys")
        unsupported = sorted(k for k in ("method", "method_kwargs", "get_kwargs") if kwargs.get(k) is not None)
        if unsupported:
            raise TypeError(f"{type(self).__name__} calls its module directly; {unsupported} need TensorDictModule")
        super().__init__(module, in_keys=in_keys, out_keys=out_keys, **kwargs)

    @dispatch(auto_batch_size=False)
    def forward(self, tensordict: TensorDictBase, *args, tensordict_out: TensorDictBase | None = None, **kwargs):
        if args or kwargs or tensordict_out is not None or self.inplace is not True:
            return super().forward(tensordict, *args, tensordict_out=tensordict_out, **kwargs)
        if skip_existing() and all(key in tensordict.keys(True) for key in self.out_keys):
            return tensordict  # set_skip_existing(True): as TensorDictModule, outputs already there are kept
        inputs = []
        for key in self.in_keys:
            value = tensordict.get(key, None)
            if value is None:
                raise KeyError(f"{type(self.module).__name__} reads {key!r}, which the tensordict lacks "
                               f"(keys: {sorted(map(str, tensordict.keys(True, True)))})")
            inputs.append(value)
        out = self.module(*inputs)
        if isinstance(out, torch.Tensor):
            out = (out,)
        if not isinstance(out, tuple) or not all(isinstance(t, torch.Tensor) for t in out):
            raise TypeError(f"{type(self).__name__} expects its module to return tensors, got {type(out).__name__}; "
                            "use TensorDictModule for other outputs")
        keys = self.out_keys_source
        if len(out) != len(keys):
            raise RuntimeError(f"{type(self.module).__name__} returned {len(out)} tensors for out_keys {keys}")
        for key, value in zip(keys, out):
            if key != "_":
                tensordict.set(key, value)
        return tensordict
