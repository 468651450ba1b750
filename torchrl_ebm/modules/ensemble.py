"""Ensembles as stacked parameters: batched matmuls for plain MLPs, ``torch.vmap`` otherwise."""
from __future__ import annotations

import contextlib
import copy
from collections.abc import Callable
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from tensordict import TensorDict
from torch import nn

from torchrl.modules import MLP

from torchrl_ebm.modules.mlp import call_plain_chain, ConcatInputs, FullPrecisionLinear, plain_chain

__all__ = ["StackedEnsemble"]

# stateless elementwise layers the batched path applies as they are
_ELEMENTWISE = (nn.GELU, nn.ReLU, nn.Tanh, nn.ELU, nn.SiLU, nn.Identity)


@dataclass(frozen=True)
class _Layer:
    kind: str  # "linear" | "layer_norm" | "elementwise"
    weight: tuple[str, ...] | None = None  # nested keys into the stacked parameters
    bias: tuple[str, ...] | None = None
    module: nn.Module | None = None  # the elementwise layer / the LayerNorm (for its shape and eps)
    # layer_norm only: out_features of the Linear right after it (its affine may be folded into it)
    next_linear_out: int | None = None
    full_precision: bool = False  # linear only: a FullPrecisionLinear (float32 under autocast)


def _mark_foldable(layers: list[_Layer]) -> list[_Layer]:
    out = []
    for i, layer in enumerate(layers):
        nxt = layers[i + 1] if i + 1 < len(layers) else None
        if layer.kind == "layer_norm" and layer.weight is not None and nxt is not None and nxt.kind == "linear":
            layer = _Layer("layer_norm", layer.weight, layer.bias, layer.module, next_linear_out=nxt.module.out_features)
        out.append(layer)
    return out


def _batched_program(module: nn.Module, prefix: tuple[str, ...] = ()) -> tuple[bool, list[_Layer]] | None:
    """``(concat_inputs, layers)`` when ``module`` is a chain of Linear / LayerNorm / elementwise layers
    (``nn.Sequential`` / torchrl ``MLP`` nesting and a leading :class:`ConcatInputs` allowed), else ``None``."""
    concat = type(module) is MLP  # torchrl's MLP concatenates several inputs
    if type(module) is ConcatInputs:
        concat, module, prefix = True, module.net, ("net",)
    layers = []

    def walk(m: nn.Module, keys: tuple[str, ...]) -> bool:
        if m._forward_hooks or m._forward_pre_hooks:
            return False
        if type(m) in (nn.Sequential, MLP):  # with one input, MLP is a plain Sequential
            return all(walk(child, keys + (name,)) for name, child in m.named_children())
        if type(m) in (nn.Linear, FullPrecisionLinear):
            layers.append(_Layer("linear", keys + ("weight",), keys + ("bias",) if m.bias is not None else None, m,
                                 full_precision=type(m) is FullPrecisionLinear))
            return True
        if type(m) is nn.LayerNorm and len(m.normalized_shape) == 1:
            affine = m.elementwise_affine
            layers.append(_Layer("layer_norm", keys + ("weight",) if affine else None,
                                 keys + ("bias",) if affine and m.bias is not None else None, m))
            return True
        if type(m) in _ELEMENTWISE:
            layers.append(_Layer("elementwise", module=m))
            return True
        return False

    return (concat, _mark_foldable(layers)) if walk(module, prefix) else None


class StackedEnsemble(nn.Module):
    """``size`` independently initialised copies of a module, parameters stacked on dim 0.

    The copies come from calling ``factory`` ``size`` times (each keeps its own init), then
    ``TensorDict.from_modules`` stacks their parameters into one ``TensorDictParams`` of batch
    size ``[size]``; ``forward`` maps a stateless copy of the module over it with
    ``torch.vmap``. Inputs are shared by all members.

    When a member is a plain chain of ``nn.Linear``, ``nn.LayerNorm`` and elementwise activations
    (``nn.Sequential`` / torchrl ``MLP``, optionally behind a :class:`ConcatInputs`), ``forward``
    runs the stacked layers directly instead: one ``baddbmm`` (matmul + bias) per linear layer,
    LayerNorm's affine as one ``addcmul`` or, for batches of at least twice the next layer's
    width, folded into the linear layer after it (``W (g x + c) + b = (W diag g) x + (W c + b)``,
    parameter-sized work instead of a pass over the activations): the same function as the
    vmapped module (equal up to float rounding) in fewer kernels.
    Any other member falls back to ``torch.vmap``.

    Args:
        factory: builds one member (``nn.Module``).
        size: number of members.

    Keyword Args:
        use_vmap: ``False`` runs a Python loop over members instead (same result; for modules
            that vmap cannot batch).
        batched_layers: ``False`` always vmaps the module (the reference the batched path is
            tested against).

    Shapes:
        ``forward(*inputs)``: inputs ``[*B, in_i]`` -> ``[size, *B, out]``.

    Examples:
        >>> ens = StackedEnsemble(lambda: nn.Linear(3, 2), 4)
        >>> ens(torch.zeros(5, 3)).shape
        torch.Size([4, 5, 2])
    """

    def __init__(self, factory: Callable[[], nn.Module], size: int, *, use_vmap: bool = True,
                 batched_layers: bool = True):
        super().__init__()
        if size < 1:
            raise ValueError(f"ensemble size must be >= 1, got {size}")
        members = [factory() for _ in range(size)]
        self.size = size
        self.use_vmap = use_vmap
        self.params = TensorDict.from_modules(*members, as_module=True)
        # A parameter-free skeleton the stacked parameters are swapped into, held in a plain list
        # (not a submodule, so its placeholder tensors are neither trained, moved nor saved).
        self._skeletons = [members[0].to("meta")]
        self._inference_members: dict[int, tuple[int, nn.Module, tuple | None]] = {}
        self._first_key = next(iter(self.params.keys(True, True)))
        self._program = _batched_program(self._skeleton) if batched_layers else None
        # stacked parameters read instead of self.params inside using() (a plain list: a TensorDictParams
        # set as an attribute would be registered as a submodule)
        self._overrides: list[TensorDict] = []

    @property
    def _skeleton(self) -> nn.Module:
        return self._skeletons[0]

    @property
    def _active_params(self) -> TensorDict:
        return self._overrides[-1] if self._overrides else self.params

    @contextlib.contextmanager
    def using(self, params: TensorDict):
        """Within the block, the batched forward reads its stacked parameters from ``params`` (the
        structure of :attr:`params`, e.g. a target copy or a detached view) instead of :attr:`params`:
        what ``params.to_module(ensemble)`` does, with one attribute set instead of a walk over leaves
        (:func:`~torchrl_ebm.objectives.functional.swap_params`). ``params`` must have the ensemble's
        batch size ``[size]`` (as :attr:`params` and its copies have)."""
        if tuple(params.batch_size[:1]) != (self.size,):
            raise ValueError(f"StackedEnsemble.using: params of batch size {tuple(params.batch_size)}, expected "
                             f"({self.size}, ...)")
        self._overrides.append(params)
        try:
            yield self
        finally:
            self._overrides.pop()

    def _call_member(self, params: TensorDict, *inputs: torch.Tensor) -> torch.Tensor:
        with params.to_module(self._skeleton):
            return self._skeleton(*inputs)

    def _batched_forward(self, concat: bool, layers: list[_Layer], inputs: tuple[torch.Tensor, ...]) -> torch.Tensor:
        x = torch.cat(inputs, -1) if concat else inputs[0]
        batch_shape = x.shape[:-1]
        h = x.reshape(1, -1, x.shape[-1]).expand(self.size, -1, -1)  # [E, N, in], shared by all members
        rows = h.shape[1]
        params = self._active_params
        folded = None  # (gain, shift) of a LayerNorm affine left for the next linear layer
        for layer in layers:
            if layer.kind == "linear":
                w = params.get(layer.weight)  # [E, out, in]
                b = None if layer.bias is None else params.get(layer.bias)  # [E, out]
                if folded is not None:  # W (g x + c) + b = (W diag g) x + (W c + b)
                    gain, shift = folded
                    if shift is not None:
                        shift = torch.matmul(w, shift.unsqueeze(-1)).squeeze(-1)
                        b = shift if b is None else b + shift
                    w = w * gain.unsqueeze(-2)
                    folded = None
                if layer.full_precision and torch.is_autocast_enabled(h.device.type):
                    with torch.autocast(h.device.type, enabled=False):
                        h = self._linear(h.to(w.dtype), w, b)
                else:
                    h = self._linear(h, w, b)
            elif layer.kind == "layer_norm":
                h = F.layer_norm(h, layer.module.normalized_shape, eps=layer.module.eps)
                if layer.weight is not None:
                    gain = params.get(layer.weight)
                    shift = None if layer.bias is None else params.get(layer.bias)
                    # folding costs ~E*out*in, the affine ~E*rows*in: fold when there are many rows
                    if layer.next_linear_out is not None and rows >= 2 * layer.next_linear_out:
                        folded = (gain, shift)
                    elif shift is None:
                        h = h * gain.unsqueeze(-2)
                    else:
                        h = torch.addcmul(shift.unsqueeze(-2), h, gain.unsqueeze(-2))
            else:
                h = layer.module(h)
        return h.reshape(self.size, *batch_shape, h.shape[-1])

    @staticmethod
    def _linear(h: torch.Tensor, w: torch.Tensor, b: torch.Tensor | None) -> torch.Tensor:
        if b is None:
            return torch.bmm(h, w.transpose(-1, -2))
        return torch.baddbmm(b.unsqueeze(-2), h, w.transpose(-1, -2))

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        if self.use_vmap and self._program is not None and (self._program[0] or len(inputs) == 1):
            return self._batched_forward(*self._program, inputs)
        if self.use_vmap:
            in_dims = (0,) + (None,) * len(inputs)
            return torch.vmap(self._call_member, in_dims, randomness="error")(self._active_params, *inputs)
        return torch.stack([self._call_member(self._active_params[k], *inputs) for k in range(self.size)])

    def member(self, k: int, *inputs: torch.Tensor) -> torch.Tensor:
        """Output of member ``k`` only: ``[*B, out]``.

        With gradients disabled (planning, evaluation) it runs a cached plain copy of the module
        whose parameters are views of member ``k``'s stacked ones (so it follows training and
        ``load_state_dict``), skipping the per-call parameter swap; a plain MLP copy is called
        layer by layer as functional ops (:func:`~torchrl_ebm.modules.mlp.call_plain_chain`).
        """
        first = self.params.get(self._first_key)
        if self._overrides:
            return self._call_member(self._overrides[-1][k], *inputs)
        if torch.is_grad_enabled() or torch._C._functorch.is_functorch_wrapped_tensor(first):
            return self._call_member(self.params[k], *inputs)  # training, or swapped in under vmap
        # valid while the stacked tensors are the same storage (in-place updates, load_state_dict);
        # rebuilt when they are swapped (to_module with other params), copied or moved
        ptr = first.data_ptr()
        cached = self._inference_members.get(k)
        if cached is None or cached[0] != ptr:
            module = copy.deepcopy(self._skeleton)
            self.params[k].detach().to_module(module)
            chain = plain_chain(module) if type(module) in (nn.Sequential, MLP) else None
            cached = self._inference_members[k] = (ptr, module, chain)
        _, module, chain = cached
        if chain is not None and (len(inputs) == 1 or type(module) is MLP):  # torchrl's MLP concatenates
            out = call_plain_chain(chain, torch.cat(inputs, -1) if len(inputs) > 1 else inputs[0])
            if out is not None:
                return out
        return module(*inputs)
