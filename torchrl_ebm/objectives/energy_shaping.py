"""Energy shaping: train E so that refinement on the composed energy lands on the next latent."""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch  # noqa: I001
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import dispatch
from tensordict.utils import NestedKey
from torch import nn
from torch.nn.utils import parametrize
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.objectives import LossModule

from torchrl_ebm.modules.energy import analytic_grads_available, composed_energy, composed_value_and_grad
from torchrl_ebm.modules.refine import refine

__all__ = ["EnergyShapingLoss"]


def _device_of(module: nn.Module) -> torch.device:
    return next(iter(module.parameters()), torch.empty(0)).device


class EnergyShapingLoss(LossModule):
    """Shapes an energy into a convex-like basin around the target latent (EBT System-2 training).

    For each row ``(z_t, z_target, z_goal)`` (``z_target`` = the latent k steps ahead, ``z_goal``
    a later latent of the same trajectory), a candidate starts at ``x_0 = z_t + sigma_0 * eps``
    and is refined on the composed energy (or on ``E(z_t, x)`` alone,
    ``composed_in_training=False``):

        x_{i+1} = x_i' - alpha_b * grad_x [E(z_t, x_i') + E(x_i', z_goal)],  x_i' = x_i + sigma * eps_i

    back-propagating through the refinement (second order in E: ``grad_x E`` is differentiated in
    the parameters; see ``analytic_gradient``). The loss is

        loss_refine = mean_i ||x_i - z_target||^2          (``loss_on="all"``, i = 1..I)
                    = ||x_I - z_target||^2                  (``loss_on="final"``)

    averaged over rows (squared error summed over latent dims). Per iteration (variable-horizon
    refinement, EBT): I ~ U{min_steps..max_steps}, per-row alpha_b = alpha * exp(u) with
    u ~ U[-log s, log s] (log-uniform in [alpha / s, alpha * s], s = ``step_size_spread``) and sigma ~ U[0, ``langevin_noise``]; ``alpha = exp(log_alpha)``
    is learnable (clamped >= 1e-4, as EBT). A FIFO replay buffer (a torchrl ``ReplayBuffer``) of
    earlier rows with their final refined candidates adds ``replay_fraction * B`` rows per
    batch that start from those stored candidates (EBT's ``CausalReplayBuffer``: rows appended,
    trained like fresh rows); it lives on the energy network's device at construction (build the
    loss after moving the network: no host copy per step on a GPU), is part of the loss's
    ``state_dict``, and is only read and fed in training mode: ``loss.eval()`` (validation) computes
    the loss on the batch's own rows and leaves the buffer as it was.

    Optional terms (off by default): ``contrastive_coef`` * softplus(E_data - E_neg), a logistic
    contrastive loss with data pairs ``E(z_t, z_target)`` low and the detached final candidates
    ``E(z_t, x_I)`` high (EBT's CE over [E_true, E_pred]); ``energy_reg_coef`` * the mean squared
    energy of data and candidate pairs.

    Differences from EBT, on purpose: candidates live in a continuous latent space (no softmax);
    they start at ``z_t``, not at noise; the loss is an L2 distance, not cross-entropy.

    Args:
        energy_network: any module ``(z [B, d], z' [B, d]) -> [B]``
            (e.g. :class:`~torchrl_ebm.modules.TransitionEnergy`); its parameters are trained.

    Keyword Args:
        alpha_init: initial step size.
        step_size_spread: s >= 1 for the per-row step-size randomisation (1: off).
        min_steps: fewest refinement steps per iteration (drawn uniformly up to ``max_steps``).
        max_steps: most refinement steps per iteration.
        langevin_noise: max Langevin noise std (0: off).
        init_noise: sigma_0 of the initial candidate around z_t.
        loss_on: ``"all"`` or ``"final"``.
        composed_in_training: refine on the composed energy (default) or on E(z_t, x).
        detach_between_steps: cut the graph between refinement steps.
        replay_fraction: rows added per batch from the persistent candidate buffer, as a
            fraction of ``B`` (0: off).
        replay_capacity: size of the persistent candidate buffer (0: off).
        contrastive_coef: weight of the optional contrastive term (0: off).
        energy_reg_coef: weight of the optional energy regulariser (0: off).
        analytic_gradient: take the refinement's ``grad_x E`` from the energy's written-out chain
            rule when it has one (:meth:`~torchrl_ebm.modules.TransitionEnergy.energy_and_input_grads`):
            the same iterates and parameter gradients as autograd's (to ~1e-7), with a first-order
            backward instead of a double backward. Other energies use autograd either way.
        compile_gradient: with ``analytic_gradient``, run that gradient through ``torch.compile``
            (fused elementwise kernels; one compilation per batch shape, so a one-off delay).

    Reads ``latent``, ``target_latent``, ``goal_latent`` (rename with :meth:`set_keys`). Returns
    ``loss_refine`` (+ ``loss_contrastive``, ``loss_energy_reg`` when on) and ``ebm/*`` diagnostics
    (``ebm/energy_gap``: the refined energy at the first gradient point minus at the final candidate).

    Examples:
        >>> from torchrl_ebm.modules import TransitionEnergy
        >>> loss = EnergyShapingLoss(TransitionEnergy(4, num_cells=(16,)), max_steps=3)
        >>> td = TensorDict({"latent": torch.zeros(8, 4), "target_latent": torch.ones(8, 4),
        ...                  "goal_latent": 5 * torch.ones(8, 4)}, [8])
        >>> out = loss(td)
        >>> out["loss_refine"].backward()
        >>> loss.log_alpha.grad is not None
        True
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys read by the loss."""

        latent: NestedKey = "latent"
        target_latent: NestedKey = "target_latent"
        goal_latent: NestedKey = "goal_latent"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    #: detached diagnostics returned beside the loss terms
    diagnostics = ("ebm/initial_distance", "ebm/final_distance", "ebm/final_distance_fresh", "ebm/target_step",
                   "ebm/direction_cosine", "ebm/energy_gap", "ebm/alpha", "ebm/steps", "ebm/langevin_noise",
                   "ebm/grad_norm_first", "ebm/grad_norm_last", "ebm/replay_rows")

    def __init__(
        self,
        energy_network: nn.Module,
        *,
        alpha_init: float = 1.0,
        step_size_spread: float = 2.0,
        min_steps: int = 2,
        max_steps: int = 3,
        langevin_noise: float = 0.0,
        init_noise: float = 0.1,
        loss_on: str = "all",
        composed_in_training: bool = True,
        detach_between_steps: bool = False,
        replay_fraction: float = 0.5,
        replay_capacity: int = 4096,
        contrastive_coef: float = 0.0,
        energy_reg_coef: float = 0.0,
        analytic_gradient: bool = True,
        compile_gradient: bool = False,
    ):
        super().__init__()
        if loss_on not in ("all", "final"):
            raise ValueError(f"loss_on must be 'all' or 'final', got {loss_on!r}")
        if not 1 <= min_steps <= max_steps:
            raise ValueError(f"need 1 <= min_steps <= max_steps, got {min_steps}, {max_steps}")
        if alpha_init <= 0 or step_size_spread < 1:
            raise ValueError(f"need alpha_init > 0 and step_size_spread >= 1, got {alpha_init}, {step_size_spread}")
        if not 0.0 <= replay_fraction <= 1.0:
            raise ValueError(f"replay_fraction must be in [0, 1], got {replay_fraction}")
        self.energy_network = energy_network
        self.log_alpha = nn.Parameter(torch.tensor(math.log(alpha_init)))
        self.step_size_spread = float(step_size_spread)
        self.min_steps, self.max_steps = int(min_steps), int(max_steps)
        self.langevin_noise = float(langevin_noise)
        self.init_noise = float(init_noise)
        self.loss_on = loss_on
        self.composed_in_training = bool(composed_in_training)
        self.detach_between_steps = bool(detach_between_steps)
        self.replay_fraction = float(replay_fraction)
        self.contrastive_coef = float(contrastive_coef)
        self.energy_reg_coef = float(energy_reg_coef)
        self.analytic_gradient = bool(analytic_gradient)
        self.compile_gradient = bool(compile_gradient)
        self.replay_buffer = (
            ReplayBuffer(storage=LazyTensorStorage(int(replay_capacity), device=_device_of(energy_network)),
                         sampler=SamplerWithoutReplacement())
            if replay_fraction > 0 and replay_capacity > 0
            else None
        )

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def get_extra_state(self) -> dict:
        """The candidate replay buffer's contents travel with the loss's ``state_dict``."""
        return {"replay": self.replay_buffer.state_dict() if self.replay_buffer is not None else None}

    def set_extra_state(self, state: dict) -> None:
        if state.get("replay") is not None and self.replay_buffer is not None:
            self.replay_buffer.load_state_dict(state["replay"])

    @property
    def in_keys(self):
        k = self.tensor_keys
        return [k.latent, k.target_latent, k.goal_latent]

    @property
    def out_keys(self) -> list[str]:
        """The loss terms (``loss_contrastive`` / ``loss_energy_reg`` when their weights are > 0), then
        the diagnostics: what ``forward`` writes, in the order a keyword-argument call returns them."""
        terms = ["loss_refine"] + (["loss_contrastive"] if self.contrastive_coef > 0 else []) + (
            ["loss_energy_reg"] if self.energy_reg_coef > 0 else [])
        return terms + list(self.diagnostics)

    @property
    def alpha(self) -> torch.Tensor:
        return self.log_alpha.exp().clamp_min(1e-4)

    def energy_fn(self, z_t: torch.Tensor, z_goal: torch.Tensor):
        """The energy refined during training: composed, or one-step if ``composed_in_training=False``."""
        if self.composed_in_training:
            return lambda x: composed_energy(self.energy_network, z_t, x, z_goal)
        return lambda x: self.energy_network(z_t, x)

    def value_and_grad_fn(self, z_t: torch.Tensor, z_goal: torch.Tensor):
        """``x -> (energy, grad_x)`` of :meth:`energy_fn`, analytic; None when autograd is used."""
        energy = self.energy_network
        if not (self.analytic_gradient and analytic_grads_available(energy)):
            return None
        compiled = self.compile_gradient
        if self.composed_in_training:
            return composed_value_and_grad(energy, z_t, z_goal, compiled=compiled)

        def one_step(x):
            e, _, g_next = energy.energy_and_input_grads(z_t, x, compiled=compiled)
            return e, g_next
        return one_step

    def _with_replay(self, z_t, z_target, z_goal, x0):
        """Append replayed rows (their own context, their stored final candidate as the start)."""
        n_replay = int(round(self.replay_fraction * z_t.shape[0]))
        if not self.training or self.replay_buffer is None or n_replay == 0 or len(self.replay_buffer) < n_replay:
            return z_t, z_target, z_goal, x0, 0
        old = self.replay_buffer.sample(n_replay).to(z_t.device)
        return (torch.cat([z_t, old["z_t"]]), torch.cat([z_target, old["z_target"]]),
                torch.cat([z_goal, old["z_goal"]]), torch.cat([x0, old["candidate"]]), n_replay)

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        z_t = tensordict.get(k.latent).detach()
        z_target = tensordict.get(k.target_latent).detach()
        z_goal = tensordict.get(k.goal_latent).detach()
        b, device = z_t.shape[0], z_t.device
        x0 = z_t + self.init_noise * torch.randn_like(z_t)
        z_t, z_target, z_goal, x0, n_replay = self._with_replay(z_t, z_target, z_goal, x0)

        steps = int(torch.randint(self.min_steps, self.max_steps + 1, ()).item())
        spread = math.log(self.step_size_spread)
        scale = torch.exp((torch.rand(z_t.shape[0], 1, device=device) * 2 - 1) * spread)
        noise = float(torch.rand(()).item()) * self.langevin_noise
        with parametrize.cached():  # spectral-norm weights computed once per forward
            result = refine(self.energy_fn(z_t, z_goal), x0, steps=steps, step_size=self.alpha * scale,
                            noise_scale=noise, create_graph=True, detach_between_steps=self.detach_between_steps,
                            value_and_grad=self.value_and_grad_fn(z_t, z_goal))
            errors = ((result.iterates[1:] - z_target) ** 2).sum(-1)  # [I, B']
            loss_refine = errors.mean() if self.loss_on == "all" else errors[-1].mean()
            out = {"loss_refine": loss_refine}
            final = result.final.detach()
            if self.contrastive_coef > 0 or self.energy_reg_coef > 0:
                e_data = self.energy_network(z_t, z_target)
                e_neg = self.energy_network(z_t, final)
                if self.contrastive_coef > 0:
                    out["loss_contrastive"] = self.contrastive_coef * nn.functional.softplus(e_data - e_neg).mean()
                if self.energy_reg_coef > 0:
                    out["loss_energy_reg"] = self.energy_reg_coef * (e_data**2 + e_neg**2).mean()
            e_first = result.energies[0].detach()  # at x_0 (+ the first step's Langevin noise)
            with torch.no_grad():
                e_last = self.energy_fn(z_t, z_goal)(final)

        if self.training and self.replay_buffer is not None:
            fresh = slice(0, b)
            self.replay_buffer.extend(TensorDict({
                "z_t": z_t[fresh], "z_target": z_target[fresh], "z_goal": z_goal[fresh], "candidate": final[fresh],
            }, batch_size=[b]))  # the storage moves rows to its device (no copy when it is the latents')

        move, wanted = final - z_t, z_target - z_t
        cosine = (move * wanted).sum(-1) / (move.norm(dim=-1) * wanted.norm(dim=-1)).clamp_min(1e-8)
        init_dist = (x0 - z_target).norm(dim=-1)
        final_dist = (final - z_target).norm(dim=-1)
        out.update({
            "ebm/initial_distance": init_dist.mean(),
            "ebm/final_distance": final_dist.mean(),
            "ebm/final_distance_fresh": final_dist[:b].mean(),
            "ebm/target_step": wanted.norm(dim=-1).mean(),
            "ebm/direction_cosine": cosine[:b].mean(),
            "ebm/energy_gap": (e_first - e_last).mean(),
            "ebm/alpha": self.alpha.detach(),
            "ebm/steps": torch.tensor(float(steps)),
            "ebm/langevin_noise": torch.tensor(noise),
            "ebm/grad_norm_first": result.grad_norms[0].mean(),
            "ebm/grad_norm_last": result.grad_norms[-1].mean(),
            "ebm/replay_rows": torch.tensor(float(n_replay)),
        })
        return TensorDict({key: v if key.startswith("loss_") else v.detach() for key, v in out.items()}, batch_size=[])
