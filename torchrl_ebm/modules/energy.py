"""The transition energy E(z, z') and the composed energy E(z_t, x) + E(x, z_goal)."""
from __future__ import annotations

import warnings
from collections.abc import Sequence

import torch
import torch._dynamo.exc
import torch._inductor.exc
from tensordict import TensorDict  # noqa: F401  (doctest)
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import nn
from torch.nn.utils.parametrizations import spectral_norm
from torchrl.modules import MLP

from torchrl_ebm.modules.mlp import FullPrecisionLinear

__all__ = ["TransitionEnergy", "composed_energy", "composed_energy_and_grad", "composed_value_and_grad"]


def _silu_and_derivative(h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    s = torch.sigmoid(h)
    return h * s, s * (1 + h * (1 - s))  # silu(h), silu'(h)


def _tanh_and_derivative(h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    a = torch.tanh(h)
    return a, 1 - a * a


_ACTIVATION_DERIVATIVES = {nn.SiLU: _silu_and_derivative, nn.Tanh: _tanh_and_derivative}
_DERIVATIVES_BY_NAME = {k.__name__: v for k, v in _ACTIVATION_DERIVATIVES.items()}


def _energy_and_input_grads(weights: list[torch.Tensor], biases: list[torch.Tensor], activations: tuple[str, ...],
                            z: torch.Tensor, z_next: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """TransitionEnergy's MLP on ``[z, z', z' - z]`` and its input gradients, as plain tensor ops."""
    x = torch.cat([z, z_next, z_next - z], -1)
    derivatives = []
    for w, b, act in zip(weights[:-1], biases[:-1], activations):
        x, dx = _DERIVATIVES_BY_NAME[act](nn.functional.linear(x, w, b))
        derivatives.append(dx)
    w_out, b_out = weights[-1], biases[-1]  # [1, w], [1]: the output is a row dot product, float32 under autocast
    energy = (x.to(w_out.dtype) * w_out[0]).sum(-1) + b_out[0]
    g = w_out * derivatives[-1]  # dE/dh of the last hidden layer: [B, w]
    for w, dx in zip(weights[-2:0:-1], derivatives[-2::-1]):
        g = (g @ w) * dx
    g_z, g_next, g_diff = (g @ weights[0]).to(z.dtype).split(z.shape[-1], -1)  # dE/d[z, z', z' - z]
    return energy, g_z - g_diff, g_next + g_diff


_COMPILED = None
_COMPILE_ERRORS = (torch._dynamo.exc.BackendCompilerFailed, torch._inductor.exc.InductorError,
                   torch._inductor.exc.InvalidCxxCompiler, torch._inductor.exc.CppCompileError)


def _compiled_energy_and_input_grads():
    global _COMPILED
    if _COMPILED is None:
        compiled = torch.compile(_energy_and_input_grads, dynamic=False)

        def call(*args):
            with warnings.catch_warnings():  # dynamo reads .grad of the (non-leaf) spectral-norm weights
                warnings.filterwarnings("ignore", message="The .grad attribute of a Tensor that is not a leaf")
                try:
                    return compiled(*args)
                except _COMPILE_ERRORS as err:
                    raise RuntimeError(
                        f"torch.compile of the energy's input gradient failed ({type(err).__name__}: "
                        f"{str(err).splitlines()[0] if str(err) else ''}); run eagerly with train.compile=false "
                        f"(EnergyShapingLoss(compile_gradient=False)): the same numbers, slower"
                    ) from err
        _COMPILED = call
    return _COMPILED


def _spectral_linear(in_features: int, out_features: int, bias: bool = True, device=None,
                     full_precision: bool = False) -> nn.Module:
    linear = FullPrecisionLinear if full_precision else nn.Linear
    return spectral_norm(linear(in_features, out_features, bias=bias, device=device))


class TransitionEnergy(nn.Module):
    """A scalar score of a latent transition: low energy = plausible ``z -> z'``.

    An MLP on ``[z, z', z' - z]`` with spectral normalisation on every linear layer (each layer
    1-Lipschitz, so the landscape is smooth and its gradients bounded) and a smooth activation
    (SiLU), so that second-order gradients through the refinement are informative. The output
    layer is a :class:`~torchrl_ebm.modules.FullPrecisionLinear`: under bfloat16 autocast the
    energy is still float32 (the spectral norms' power iterations are float32 either way).

    Args:
        latent_dim: d.

    Keyword Args:
        num_cells: hidden widths.
        activation: activation class (default ``nn.SiLU``).

    Shapes:
        ``forward(z [*B, d], z_next [*B, d])`` -> ``[*B]``.

    Examples:
        >>> energy = TransitionEnergy(4, num_cells=(16, 16))
        >>> energy(torch.zeros(3, 4), torch.ones(3, 4)).shape
        torch.Size([3])
        >>> td = energy.as_module()(TensorDict(latent=torch.zeros(3, 4), subgoal_latent=torch.ones(3, 4), batch_size=[3]))
        >>> td["energy"].shape
        torch.Size([3])
    """

    def __init__(self, latent_dim: int, *, num_cells: Sequence[int] = (256, 256), activation: type = nn.SiLU):
        super().__init__()
        self._init_kwargs = {"latent_dim": int(latent_dim), "num_cells": tuple(num_cells), "activation": activation}
        self.latent_dim = int(latent_dim)
        self.net = MLP(
            in_features=3 * latent_dim,
            out_features=1,
            num_cells=list(num_cells),
            activation_class=activation,
            layer_class=_spectral_linear,
            layer_kwargs=[{} for _ in num_cells] + [{"full_precision": True}],
        )
        # the layer structure is fixed here: the analytic gradient's per-call bookkeeping is done once
        self._linears = [m for m in self.net if isinstance(m, nn.Linear)]
        self._activations = tuple(type(m) for m in self.net if not isinstance(m, nn.Linear))
        self._weight_cache = None  # eval-mode W / sigma (not state: rebuilt after any change)

    def forward(self, z: torch.Tensor, z_next: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([z, z_next, z_next - z], -1)).squeeze(-1)

    def __reduce__(self):
        """Pickled as its constructor arguments, ``state_dict`` (spectral norm's ``u``, ``v`` included)
        and mode: torch refuses to pickle parametrized modules, and collectors / ``ParallelEnv``
        workers receive policies by pickling. Nothing of the original is modified."""
        state = {k: v.detach().clone() for k, v in self.state_dict().items()}
        return _rebuild_energy, (type(self), self._init_kwargs, state, self.training)

    @property
    def has_input_grads(self) -> bool:
        """Whether :meth:`energy_and_input_grads` is available (the activation's derivative is known)."""
        return bool(self._activations) and all(a in _ACTIVATION_DERIVATIVES for a in self._activations)

    def energy_and_input_grads(self, z: torch.Tensor, z_next: torch.Tensor, *, compiled: bool = False
                               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(E [B], dE/dz [B, d], dE/dz_next [B, d])`` by the chain rule written out (one forward pass
        and one backward sweep of matmuls), a function of the parameters that autograd differentiates
        to first order: refinement trained through it needs no double backward (same values as
        autograd's to ~1e-7; tested). For SiLU and Tanh activations (:attr:`has_input_grads`).

        ``compiled=True`` runs it through ``torch.compile`` (inductor fuses the elementwise chain;
        one compilation per input shape).
        """
        if not self.has_input_grads:
            raise ValueError(
                f"TransitionEnergy has no analytic input gradient for activations "
                f"{[a.__name__ for a in self._activations]} (supported: "
                f"{sorted(a.__name__ for a in _ACTIVATION_DERIVATIVES)}, at least one hidden layer); "
                f"use autograd, as composed_value_and_grad does by returning None"
            )
        fn = _compiled_energy_and_input_grads() if compiled else _energy_and_input_grads
        return fn(self._effective_weights(), [m.bias for m in self._linears],
                  tuple(a.__name__ for a in self._activations), z, z_next)

    def _effective_weights(self) -> list[torch.Tensor]:
        """The spectrally normalised weights ``W / sigma``. In eval mode without gradients (planning)
        spectral norm runs no power iteration, so they only change with the parameters or the ``u``,
        ``v`` buffers: they are cached against those tensors' versions instead of being divided out at
        every decision."""
        if self.training or torch.is_grad_enabled():
            return [m.weight for m in self._linears]
        sources = []
        for m in self._linears:
            sn = m.parametrizations.weight
            sources += [sn.original, *(b for b in sn[0].buffers())]
        key = tuple((t.data_ptr(), t._version, t.device) for t in sources)
        if self._weight_cache is None or self._weight_cache[0] != key:
            self._weight_cache = (key, [m.weight.detach() for m in self._linears])
        return self._weight_cache[1]

    def as_module(
        self, in_keys: Sequence[NestedKey] = ("latent", "subgoal_latent"), out_key: NestedKey = "energy"
    ) -> TensorDictModule:
        """This energy as a TensorDictModule ``(z, z') -> energy``."""
        return TensorDictModule(self, in_keys=list(in_keys), out_keys=[out_key])


def _rebuild_energy(cls, init_kwargs: dict, state: dict, training: bool) -> TransitionEnergy:
    energy = cls(**init_kwargs)
    # assign: the tensors themselves (a collector ships a policy's structure with meta tensors, then
    # sends its weights separately)
    energy.load_state_dict(state, assign=True)
    return energy.train(training)


def composed_energy(energy: nn.Module, z_t: torch.Tensor, x: torch.Tensor, z_goal: torch.Tensor) -> torch.Tensor:
    """``E(z_t, x) + E(x, z_goal)``: low where ``x`` is a plausible next latent *on the way to* the goal."""
    return energy(z_t, x) + energy(x, z_goal)


def composed_energy_and_grad(energy: TransitionEnergy, z_t: torch.Tensor, x: torch.Tensor, z_goal: torch.Tensor,
                             *, compiled: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """``(E(z_t, x) + E(x, z_goal) [B], its gradient in x [B, d])`` from
    :meth:`TransitionEnergy.energy_and_input_grads`, both terms in one call of ``2B`` rows."""
    b = x.shape[0]
    e, g_first, g_second = energy.energy_and_input_grads(torch.cat([z_t, x]), torch.cat([x, z_goal]),
                                                         compiled=compiled)
    return e[:b] + e[b:], g_second[:b] + g_first[b:]


def composed_value_and_grad(energy: nn.Module, z_t: torch.Tensor, z_goal: torch.Tensor, *, compiled: bool = False):
    """``x -> composed_energy_and_grad(energy, z_t, x, z_goal)`` for :func:`~torchrl_ebm.modules.refine`'s
    ``value_and_grad``, or None when ``energy`` has no analytic input gradient (autograd is used)."""
    if not analytic_grads_available(energy):
        return None
    return lambda x: composed_energy_and_grad(energy, z_t, x, z_goal, compiled=compiled)


def analytic_grads_available(energy: nn.Module) -> bool:
    """Whether ``energy`` offers :meth:`TransitionEnergy.energy_and_input_grads`."""
    return bool(getattr(energy, "has_input_grads", False))
