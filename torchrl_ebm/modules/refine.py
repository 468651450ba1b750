"""``refine``: gradient descent on an energy over candidates — the one loop used by training and planning."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

__all__ = ["refine", "RefinementResult", "RefinementError"]


class RefinementError(RuntimeError):
    """The energy's gradient became NaN/inf during refinement."""


@dataclass
class RefinementResult:
    """Every iterate of a refinement.

    Attributes:
        iterates: ``[steps + 1, B, d]``; ``iterates[0]`` is the initial candidate (after no noise).
        energies: ``[steps, B]``: the energy at which each step's gradient was taken.
        grad_norms: ``[steps, B]``: ``||grad_x E||`` of each step.
    """

    iterates: torch.Tensor
    energies: torch.Tensor
    grad_norms: torch.Tensor

    @property
    def final(self) -> torch.Tensor:
        return self.iterates[-1]


def refine(
    energy_fn: Callable[[torch.Tensor], torch.Tensor],
    x0: torch.Tensor,
    *,
    steps: int,
    step_size: float | torch.Tensor,
    noise_scale: float | torch.Tensor = 0.0,
    create_graph: bool = False,
    detach_between_steps: bool = False,
    generator: torch.Generator | None = None,
    value_and_grad: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]] | None = None,
    record: bool = True,
) -> RefinementResult:
    """Refine candidates ``x`` by gradient descent on ``energy_fn``: ``x <- x' - alpha * grad E(x')``.

    Each step optionally perturbs the candidate with Langevin noise first,
    ``x' = x + noise_scale * eps`` (eps ~ N(0, I)), then takes the gradient there (the order of
    Energy-Based Transformers' ``EBT_NLP.forward``).

    Args:
        energy_fn: ``x [B, d] -> energy [B]`` (or ``[B, 1]``); any context is closed over.
        x0: ``[B, d]`` initial candidates.

    Keyword Args:
        steps: number of gradient steps (>= 0).
        step_size: alpha, a float or a tensor broadcastable to ``[B, 1]`` (per-sample step sizes;
            may require grad, e.g. a learnable log-parameterised alpha).
        noise_scale: Langevin noise std (float or tensor broadcastable to ``[B, 1]``).
        create_graph: keep the graph of each gradient (second order: the iterates are
            differentiable functions of the energy's parameters and of alpha). ``False`` for
            planning: iterates are detached and no graph is retained.
        detach_between_steps: with ``create_graph``, cut the graph between steps (each step's
            update stays differentiable w.r.t. the parameters, but not through earlier steps).
        generator: RNG for the Langevin noise.
        value_and_grad: optional ``x -> (energy [B], grad_x [B, d])`` for the same energy, written out
            analytically (e.g. :func:`~torchrl_ebm.modules.composed_energy_and_grad`); it replaces
            autograd's gradient, so training through the refinement is first order in the
            parameters instead of a double backward, and planning builds no graph at all.
        record: keep every iterate, energy and gradient norm (``False``, for planning: the result
            holds the final iterate only, ``iterates [1, B, d]`` and empty ``energies`` /
            ``grad_norms``, and the NaN/inf check is on that iterate: a bad gradient makes it, and
            every later one, non-finite).

    Returns:
        :class:`RefinementResult` with all iterates (``record=False``: the last).

    Raises:
        RefinementError: if a gradient is NaN or inf.

    Examples:
        >>> target = torch.tensor([[1.0, -2.0]])
        >>> res = refine(lambda x: 0.5 * ((x - target) ** 2).sum(-1), torch.zeros(1, 2), steps=50, step_size=0.5)
        >>> torch.allclose(res.final, target, atol=1e-6)
        True
    """
    if steps < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    x = x0 if create_graph else x0.detach()
    iterates, energies, grad_norms = [x], [], []
    analytic = value_and_grad is not None
    # planning runs under torch.no_grad(); autograd's energy gradient still needs a graph
    with torch.enable_grad() if create_graph or not analytic else torch.no_grad():
        for _ in range(steps):
            if not create_graph or detach_between_steps:
                x = x.detach()
            if not analytic and not x.requires_grad:
                x = x.detach().requires_grad_(True)  # a new leaf: the caller's tensor is left alone
            if not (isinstance(noise_scale, (int, float)) and noise_scale == 0):
                eps = torch.randn(x.shape, generator=generator, device=x.device, dtype=x.dtype)
                x = x + noise_scale * eps
            if analytic:
                energy, grad = value_and_grad(x)
                energy = energy.reshape(x.shape[0])
            else:
                energy = energy_fn(x).reshape(x.shape[0])
                (grad,) = torch.autograd.grad(energy.sum(), x, create_graph=create_graph)
            x = x - step_size * grad
            if not create_graph:
                x = x.detach()
            if record:
                iterates.append(x)
                energies.append(energy if create_graph else energy.detach())
                grad_norms.append(grad.detach().norm(dim=-1))
    empty = x0.new_zeros(0, x0.shape[0])
    if not record:
        if steps and not bool(torch.isfinite(x).all()):
            bad = (~torch.isfinite(x)).any(-1).nonzero().flatten()
            raise RefinementError(
                f"refinement: the energy gradient is NaN/inf for {bad.numel()} candidate(s) (first: row "
                f"{int(bad[0])}); lower the step size or check the inputs")
        return RefinementResult(iterates=x.unsqueeze(0), energies=empty, grad_norms=empty)
    norms = torch.stack(grad_norms) if grad_norms else empty
    _check_finite(norms)
    return RefinementResult(
        iterates=torch.stack(iterates),
        energies=torch.stack(energies) if energies else empty,
        grad_norms=norms,
    )


def _check_finite(grad_norms: torch.Tensor) -> None:
    """Raise on a NaN/inf gradient (one check after the loop: no host sync per step).

    A gradient is finite iff its norm is; a bad step makes every later iterate bad, so the
    first bad step is reported.
    """
    finite = torch.isfinite(grad_norms)
    if not finite.all():
        step = int((~finite).any(-1).nonzero()[0])
        bad = (~finite[step]).nonzero().flatten()
        raise RefinementError(
            f"refinement step {step}: the energy gradient is NaN/inf for {bad.numel()} "
            f"candidate(s) (first: row {int(bad[0])}); lower the step size or check the inputs"
        )
