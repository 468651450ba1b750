"""Several seeds of the same losses trained at once: parameters stacked on a seed dim, one vmapped update."""
from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn

__all__ = ["SeedStack"]


def _is_target_key(key: tuple[str, ...]) -> bool:
    return any(part.startswith("target_") and part.endswith("_params") for part in key)


def _online_key(key: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(part[len("target_"):] if part.startswith("target_") and part.endswith("_params") else part
                 for part in key)


class SeedStack(nn.Module):
    """``S`` independently initialised copies (seeds) of a container of losses, as one vmapped model.

    Every parameter and buffer of the ``S`` copies (target parameters included) is stacked on a
    new leading seed dim; a tensor that the copies reach under several names (e.g. an encoder
    shared by two losses) is stacked once and tied under all its names. :meth:`forward` maps
    ``fn(container, batch)`` over the seeds with ``torch.vmap`` (each seed's parameters swapped
    into the first copy, which serves as the template), so one call computes all seeds' losses.
    Since every seed's loss depends only on its own slice, ``out["loss_x"].sum().backward()``
    gives each slice its own gradient, and an elementwise optimizer (Adam) on the stacked
    parameters is exactly ``S`` separate optimizers. :meth:`soft_update` applies torchrl's
    ``SoftUpdate`` rule (``target.lerp_(online, tau)``) to every ``target_*_params`` entry.

    Randomness inside ``fn`` is not allowed (``vmap(randomness="error")``): draw it outside, per
    seed, and pass it in the batch (e.g. ``SkillPolicyLoss`` reads ``skill`` when present). Then
    seed ``s`` follows the same numbers as a separate run fed the same batches.

    Args:
        copies: ``S`` modules of identical structure (e.g. ``nn.ModuleDict`` of losses, each built
            after ``torch.manual_seed(s)``); the first is the template.
        fn: ``fn(container, batch) -> TensorDict`` of scalars (e.g. the sum of the losses' outputs).

    Shapes:
        ``forward(batch [S, B, ...])`` -> TensorDict ``[S]``.
    """

    def __init__(self, copies: Sequence[nn.Module], fn: Callable[[nn.Module, TensorDictBase], TensorDictBase]):
        super().__init__()
        if len(copies) < 1:
            raise ValueError("SeedStack needs at least one copy")
        self.num_seeds = len(copies)
        for copy in copies:  # the targets are updated by soft_update (torchrl would warn otherwise)
            for module in copy.modules():
                associated = getattr(module, "_has_update_associated", None)
                if isinstance(associated, dict):
                    for key in associated:
                        associated[key] = True
        per_copy = [TensorDict.from_module(c) for c in copies]
        keys = list(per_copy[0].keys(True, True))
        for s, td in enumerate(per_copy[1:], 1):
            if set(td.keys(True, True)) != set(keys):
                raise ValueError(f"copy {s} does not have the same parameters and buffers as copy 0")
        first_name: dict[int, tuple] = {}
        self._names: list[tuple] = []  # one name per stacked tensor
        self._slots: dict[tuple, tuple[str, int | str]] = {}  # every name -> ("param", i) | ("buffer", name)
        self.params = nn.ParameterList()
        for key in keys:
            src = per_copy[0].get(key)
            if id(src) in first_name:  # the same tensor under another name: tie
                self._slots[key] = self._slots[first_name[id(src)]]
                continue
            first_name[id(src)] = key
            stacked = torch.stack([td.get(key).detach() for td in per_copy]).clone()
            if isinstance(src, nn.Parameter) and src.requires_grad:
                self._slots[key] = ("param", len(self.params))
                self.params.append(nn.Parameter(stacked))
            else:
                name = f"_buffer{len(self._names)}"
                self.register_buffer(name, stacked)
                self._slots[key] = ("buffer", name)
            self._names.append(key)
        # nested batch sizes (e.g. an ensemble's [members]) gain the seed dim in front
        self._nested = sorted(((k, tuple(per_copy[0].get(k).batch_size)) for k in per_copy[0].keys(True, False)
                               if isinstance(per_copy[0].get(k), TensorDictBase)), key=lambda kv: len(kv[0]))
        self._build()
        self._targets = [(k, _online_key(k)) for k in self._names if _is_target_key(k)]
        # held in a plain list, not as a submodule: its tensors are the stacked ones, swapped in per
        # call, and as a submodule they would appear twice in parameters() and state_dict()
        self._template = [copies[0]]
        self.fn = fn

    def _build(self) -> None:
        get = {"param": lambda i: self.params[i], "buffer": lambda n: getattr(self, n)}
        self._stacked = TensorDict({k: get[kind](i) for k, (kind, i) in self._slots.items()},
                                   batch_size=[self.num_seeds])
        for key, batch_size in self._nested:
            self._stacked.get(key).batch_size = torch.Size([self.num_seeds, *batch_size])

    def _apply(self, fn, recurse=True):
        out = super()._apply(fn, recurse)
        if hasattr(self, "_slots"):
            self._build()  # .to() replaced the stacked tensors
        return out

    def load_state_dict(self, state_dict, strict: bool = True, assign: bool = False):
        out = super().load_state_dict(state_dict, strict=strict, assign=assign)
        self._build()  # with assign=True the stacked tensors are new objects
        return out

    @property
    def template(self) -> nn.Module:
        """The first copy: the module each seed's parameters are swapped into."""
        return self._template[0]

    def forward(self, batch: TensorDictBase) -> TensorDictBase:
        def one_seed(params, data):
            with params.to_module(self.template):
                return self.fn(self.template, data)

        return torch.vmap(one_seed, (0, 0), randomness="error")(self._stacked, batch)

    @torch.no_grad()
    def soft_update(self, tau: float) -> None:
        """``target <- target + (1 - eps) (online - target)``, ``eps = 1 - tau`` (torchrl ``SoftUpdate``)."""
        weight = 1 - (1 - tau)
        torch._foreach_lerp_([self._stacked.get(target) for target, _ in self._targets],
                             [self._stacked.get(online) for _, online in self._targets], weight)

    def seed_params(self, s: int) -> TensorDict:
        """Seed ``s``'s parameters and buffers (views), loadable with ``.to_module(copy)``."""
        return self._stacked[s]

    @torch.no_grad()
    def load_into(self, s: int, module: nn.Module) -> nn.Module:
        """Copy seed ``s``'s values into ``module`` (same structure as the copies) and return it."""
        TensorDict.from_module(module).update_(self.seed_params(s).detach())
        return module
