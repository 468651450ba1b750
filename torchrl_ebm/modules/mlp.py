"""MLP blocks in OGBench/HILP's layout, built from torchrl's :class:`~torchrl.modules.MLP`."""
from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.modules import module as _module_globals
from torchrl.modules import MLP

__all__ = ["ConcatInputs", "FullPrecisionLinear", "make_mlp", "xavier_uniform_init_", "variance_scaling_uniform_",
           "plain_chain", "call_plain_chain"]

_ACTIVATIONS = {"gelu": nn.GELU, "relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}


def make_mlp(
    in_features: int,
    out_features: int,
    num_cells: Sequence[int],
    *,
    layer_norm: bool = True,
    activation: str = "gelu",
    activate_last_layer: bool = False,
    final_init_scale: float | None = None,
) -> MLP:
    """An MLP with OGBench's layer order ``Linear -> activation -> LayerNorm`` per hidden layer.

    torchrl's ``MLP`` orders a hidden layer as ``Linear -> norm -> activation``; passing the
    activation as ``norm_class`` and LayerNorm as ``activation_class`` yields OGBench's
    ``Dense -> GELU -> LayerNorm`` order (``jaxrl_m``'s ``LayerNormMLP``). Weights are
    Xavier-uniform, biases zero (OGBench's ``variance_scaling(1, fan_avg, uniform)``).
    One deliberate difference: ``"gelu"`` is torch's exact (erf) GELU, while flax's ``nn.gelu``
    defaults to the tanh approximation; the two differ by less than 5e-4 anywhere, and on our CPUs
    the exact one is the faster at training sizes.

    Args:
        in_features: input size.
        out_features: output size.
        num_cells: hidden widths, e.g. ``(512, 512, 512)``.

    Keyword Args:
        layer_norm: LayerNorm after each hidden activation.
        activation: ``"gelu"`` (OGBench) or ``"relu"`` (HILP's actor trunk), ...
        activate_last_layer: also activate (and normalise) the output layer.
        final_init_scale: variance scale of the last layer's init (:func:`variance_scaling_uniform_`;
            OGBench's actor head: 1e-2).

    Examples:
        >>> net = make_mlp(2, 32, (64, 64))
        >>> net(torch.zeros(5, 2)).shape
        torch.Size([5, 32])
    """
    if activation not in _ACTIVATIONS:
        raise ValueError(f"activation must be one of {sorted(_ACTIVATIONS)}, got {activation!r}")
    num_cells = [int(c) for c in num_cells]
    act = _ACTIVATIONS[activation]
    # the output layer is a FullPrecisionLinear: float32 outputs under mixed precision
    layers = {"layer_class": _linear, "layer_kwargs": [{} for _ in num_cells] + [{"full_precision": True}]}
    if layer_norm and num_cells:
        widths = num_cells + ([out_features] if activate_last_layer else [])
        net = MLP(
            in_features=in_features,
            out_features=out_features,
            num_cells=num_cells,
            norm_class=act,
            activation_class=nn.LayerNorm,
            activation_kwargs=[{"normalized_shape": w, "eps": 1e-6} for w in widths],  # flax LayerNorm eps
            activate_last_layer=activate_last_layer,
            **layers,
        )
    else:
        net = MLP(
            in_features=in_features,
            out_features=out_features,
            num_cells=num_cells,
            activation_class=act,
            activate_last_layer=activate_last_layer,
            **layers,
        )
    xavier_uniform_init_(net)
    last = [m for m in net.modules() if isinstance(m, nn.Linear)][-1]
    if final_init_scale is not None:
        variance_scaling_uniform_(last.weight, final_init_scale)
    return net


def variance_scaling_uniform_(weight: torch.Tensor, scale: float) -> torch.Tensor:
    """JAX's ``variance_scaling(scale, "fan_avg", "uniform")`` (OGBench's and HILP's ``default_init(scale)``):
    uniform with variance ``scale * 2 / (fan_in + fan_out)``, i.e. Xavier-uniform times ``sqrt(scale)``
    (the actors' mean heads use ``scale = 1e-2``: weights a tenth of Xavier's).

    Examples:
        >>> w = variance_scaling_uniform_(torch.empty(256, 256), 1e-2)
        >>> round(float(w.abs().max()) / (6 / 512) ** 0.5, 1) <= 0.1
        True
    """
    nn.init.xavier_uniform_(weight)
    with torch.no_grad():
        return weight.mul_(scale ** 0.5)


def _linear(in_features: int, out_features: int, bias: bool = True, device=None, dtype=None,
            full_precision: bool = False) -> nn.Linear:
    cls = FullPrecisionLinear if full_precision else nn.Linear
    return cls(in_features, out_features, bias=bias, device=device, dtype=dtype)


def xavier_uniform_init_(module: nn.Module) -> nn.Module:
    """Xavier-uniform weights and zero biases for every ``nn.Linear`` in ``module`` (in place)."""
    for m in module.modules():
        if isinstance(m, nn.Linear):
            nn.init.xavier_uniform_(m.weight)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
    return module


# stateless elementwise layers a plain chain calls through their own ``forward``
_CHAIN_ELEMENTWISE = (nn.GELU, nn.ReLU, nn.Tanh, nn.ELU, nn.SiLU, nn.Identity)


def plain_chain(module: nn.Module) -> tuple[nn.Module, ...] | None:
    """The layers of ``module`` in call order when it is a plain chain, else ``None``.

    A plain chain is ``nn.Sequential`` / torchrl ``MLP`` nesting (an ``MLP`` called with one input
    is a ``Sequential``) of ``nn.Linear``, :class:`FullPrecisionLinear`, 1-D ``nn.LayerNorm`` and the
    stateless activations (GELU, ReLU, Tanh, ELU, SiLU, Identity); a parametrized layer (e.g. spectral
    norm) is not one. :func:`call_plain_chain` runs such a chain as the functional ops of its layers.

    Examples:
        >>> len(plain_chain(make_mlp(2, 3, (8, 8))))   # Linear, GELU, LayerNorm twice, then Linear
        7
        >>> plain_chain(nn.Sequential(nn.Dropout())) is None
        True
    """
    layers = []

    def walk(m: nn.Module) -> bool:
        if type(m) in (nn.Sequential, MLP):
            return all(walk(child) for child in m.children())
        if type(m) in (nn.Linear, FullPrecisionLinear) or type(m) in _CHAIN_ELEMENTWISE or (
                type(m) is nn.LayerNorm and len(m.normalized_shape) == 1):
            layers.append(m)
            return True
        return False

    return tuple(layers) if walk(module) else None


def _hooked(modules) -> bool:
    """Whether ``nn.Module.__call__`` would do more than call ``forward`` (the test of its fast path)."""
    g = _module_globals
    if (g._global_forward_hooks or g._global_forward_pre_hooks or g._global_backward_hooks
            or g._global_backward_pre_hooks or torch._C._get_tracing_state()):
        return True
    return any(m._forward_hooks or m._forward_pre_hooks or m._backward_hooks or m._backward_pre_hooks
               for m in modules)


def call_plain_chain(layers: tuple[nn.Module, ...], x: torch.Tensor) -> torch.Tensor | None:
    """``x`` through the layers of a :func:`plain_chain` as direct ``F.linear`` / ``F.layer_norm`` /
    activation calls, the same ops ``nn.Module.__call__`` would reach (bitwise the same result),
    without its per-layer dispatch (hook and tracing checks: ~2-3 us a layer on our 2-core machines,
    a tenth of a batch-1 decision). Returns ``None`` (the caller runs the module itself) when a layer
    or a global hook is registered, under ``torch.jit`` tracing, under ``torch.autocast`` (:class:`FullPrecisionLinear`'s
    float32 rule) and while ``torch.compile`` traces.
    """
    if torch.is_autocast_enabled(x.device.type) or torch.compiler.is_compiling() or _hooked(layers):
        return None
    for m in layers:
        t = type(m)
        if t is nn.Linear or t is FullPrecisionLinear:
            x = F.linear(x, m.weight, m.bias)
        elif t is nn.LayerNorm:
            x = F.layer_norm(x, m.normalized_shape, m.weight, m.bias, m.eps)
        else:
            x = m.forward(x)
    return x


class ConcatInputs(nn.Module):
    """Concatenates its inputs on the last dim, then applies ``net``: ``(x_1 [*B, d_1], ...) -> net([*B, sum d_i])``.

    When ``net`` is a :func:`plain_chain` (the MLPs of this package), its layers are called as
    functional ops (:func:`call_plain_chain`: the same ops and result, less per-layer dispatch).

    Examples:
        >>> ConcatInputs(nn.Linear(5, 1))(torch.zeros(4, 2), torch.zeros(4, 3)).shape
        torch.Size([4, 1])
    """

    def __init__(self, net: nn.Module):
        super().__init__()
        self.net = net

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        x = torch.cat(inputs, -1)
        chain = self.__dict__.get("_chain")
        if chain is None or chain[0] is not self.net:  # built once per net (a replaced net is re-read)
            chain = self._chain = (self.net, plain_chain(self.net))
        out = None if chain[1] is None else call_plain_chain(chain[1], x)
        return self.net(x) if out is None else out


class FullPrecisionLinear(nn.Linear):
    """An ``nn.Linear`` that computes in its parameters' dtype even under ``torch.autocast``.

    Output layers use it so that mixed precision (bfloat16 hidden layers) still returns float32
    values, latents and means: bfloat16 keeps ~3 significant digits, too coarse for TD targets
    such as ``r + gamma * V`` with ``|V| ~ 100``. Same parameters and ``state_dict`` as ``nn.Linear``.

    Examples:
        >>> lin = FullPrecisionLinear(4, 2)
        >>> with torch.autocast("cpu", dtype=torch.bfloat16):
        ...     lin(torch.zeros(3, 4, dtype=torch.bfloat16)).dtype
        torch.float32
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if torch.is_autocast_enabled(x.device.type):
            with torch.autocast(x.device.type, enabled=False):
                return super().forward(x.to(self.weight.dtype))
        return super().forward(x)
