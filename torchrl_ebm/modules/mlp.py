"""MLP blocks in OGBench/HILP's layout, built from torchrl's :class:`~torchrl.modules.MLP`."""
from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn
from torchrl.modules import MLP

__all__ = ["ConcatInputs", "FullPrecisionLinear", "make_mlp", "xavier_uniform_init_", "variance_scaling_uniform_"]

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
    ``Dense -> GELU -> LayerNorm`` exactly (``jaxrl_m``'s ``LayerNormMLP``). Weights are
    Xavier-uniform, biases zero (OGBench's ``variance_scaling(1, fan_avg, uniform)``).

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


class ConcatInputs(nn.Module):
    """Concatenates its inputs on the last dim, then applies ``net``: ``(x_1 [*B, d_1], ...) -> net([*B, sum d_i])``.

    Examples:
        >>> ConcatInputs(nn.Linear(5, 1))(torch.zeros(4, 2), torch.zeros(4, 3)).shape
        torch.Size([4, 1])
    """

    def __init__(self, net: nn.Module):
        super().__init__()
        self.net = net

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat(inputs, -1))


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
