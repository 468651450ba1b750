import math

import pytest
import torch
from tensordict import TensorDict
from torch import nn

import torchrl_ebm.objectives.energy_shaping as energy_shaping
from torchrl_ebm.modules import composed_energy, HilbertEncoder, TransitionEnergy
from torchrl_ebm.objectives import EnergyShapingLoss


class QuadraticEnergy(nn.Module):
    """E(a, b) = 0.5 * c * ||b - a||^2 (a learnable c); composed minimiser: the midpoint of z_t and z_goal."""

    def __init__(self):
        super().__init__()
        self.c = nn.Parameter(torch.tensor(1.0))

    def forward(self, a, b):
        return 0.5 * self.c * ((b - a) ** 2).sum(-1)


def _td(z_t, z_target, z_goal):
    t = lambda x: torch.tensor(x, dtype=torch.float32)  # noqa: E731
    return TensorDict(latent=t(z_t), target_latent=t(z_target), goal_latent=t(z_goal), batch_size=[len(z_t)])


def _exact_loss(energy, **kw):
    defaults = dict(alpha_init=0.25, step_size_spread=1.0, init_noise=0.0, replay_fraction=0.0, langevin_noise=0.0)
    return EnergyShapingLoss(energy, **{**defaults, **kw})


def test_hand_computed_value_and_alpha_gradient():
    # z_t = 0, z_goal = (4, 0): grad of the composed quadratic = 2x - z_t - z_goal.
    # x1 = alpha * z_goal = (1, 0); x2 = 0.5 x1 + 0.25 z_goal = (1.5, 0); target (2, 1).
    td = _td([[0, 0]], [[2, 1]], [[4, 0]])
    one = _exact_loss(QuadraticEnergy(), min_steps=1, max_steps=1)
    out = one(td)
    assert math.isclose(out["loss_refine"].item(), 2.0, rel_tol=1e-6)  # ||(1,0) - (2,1)||^2
    out["loss_refine"].backward()
    # d loss / d alpha = 2 (x1 - t) . z_goal = -8; d / d log alpha = alpha * -8 = -2
    assert math.isclose(one.log_alpha.grad.item(), -2.0, rel_tol=1e-5)
    two_all = _exact_loss(QuadraticEnergy(), min_steps=2, max_steps=2, loss_on="all")
    assert math.isclose(two_all(td)["loss_refine"].item(), (2.0 + 1.25) / 2, rel_tol=1e-6)
    two_final = _exact_loss(QuadraticEnergy(), min_steps=2, max_steps=2, loss_on="final")
    assert math.isclose(two_final(td)["loss_refine"].item(), 1.25, rel_tol=1e-6)
    one_step_energy = _exact_loss(QuadraticEnergy(), min_steps=1, max_steps=1, composed_in_training=False)
    # E(z_t, x) alone has its minimum at z_t: x stays at 0 -> loss ||t||^2 = 5
    assert math.isclose(one_step_energy(td)["loss_refine"].item(), 5.0, rel_tol=1e-6)


def test_refinement_on_the_composed_quadratic_reaches_its_minimiser():
    torch.manual_seed(0)
    z_t, z_g = torch.randn(6, 3), torch.randn(6, 3)
    energy = QuadraticEnergy()
    from torchrl_ebm.modules import refine

    res = refine(lambda x: composed_energy(energy, z_t, x, z_g), z_t, steps=100, step_size=0.2)
    torch.testing.assert_close(res.final, (z_t + z_g) / 2, atol=1e-5, rtol=0)


def test_gradients_reach_energy_and_alpha_never_the_encoder():
    torch.manual_seed(1)
    enc = HilbertEncoder(2, latent_dim=4, num_cells=(8,))
    energy = TransitionEnergy(4, num_cells=(16,))
    loss = EnergyShapingLoss(energy, max_steps=3)
    obs, target, goal = torch.randn(8, 2), torch.randn(8, 2), torch.randn(8, 2)
    # latents that still carry the encoder's graph: the loss must not send gradients through them
    td = TensorDict(latent=enc.encode(obs), target_latent=enc.encode(target), goal_latent=enc.encode(goal),
                    batch_size=[8])
    out = loss(td)
    out["loss_refine"].backward()
    named = dict(energy.named_parameters())
    # the loss sees E only through grad_x E, so the output bias (a constant shift) gets no gradient
    output_bias = "net.2.bias"
    assert named[output_bias].grad is None or named[output_bias].grad.abs().max() == 0
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for n, p in named.items() if n != output_bias), [
        n for n, p in named.items() if p.grad is None]
    assert loss.log_alpha.grad is not None and loss.log_alpha.grad != 0
    assert all(p.grad is None for p in enc.parameters())
    assert {id(p) for p in loss.parameters()} == {id(p) for p in energy.parameters()} | {id(loss.log_alpha)}


def test_replay_buffer_feeds_initial_candidates(monkeypatch):
    torch.manual_seed(2)
    loss = EnergyShapingLoss(TransitionEnergy(3, num_cells=(8,)), replay_fraction=0.5, replay_capacity=64,
                             max_steps=2)
    seen = []
    real_refine = energy_shaping.refine

    def spy(fn, x0, **kw):
        seen.append(x0.detach().clone())
        return real_refine(fn, x0, **kw)

    monkeypatch.setattr(energy_shaping, "refine", spy)
    first = TensorDict(latent=torch.randn(8, 3), target_latent=torch.randn(8, 3), goal_latent=torch.randn(8, 3),
                       batch_size=[8])
    out1 = loss(first)
    assert out1["ebm/replay_rows"].item() == 0 and len(loss.replay_buffer) == 8
    stored = loss.replay_buffer[:]
    # stored candidates are the final refined candidates, with their own contexts
    assert torch.equal(stored["z_t"], first["latent"])
    second = TensorDict(latent=torch.randn(8, 3), target_latent=torch.randn(8, 3), goal_latent=torch.randn(8, 3),
                        batch_size=[8])
    out2 = loss(second)
    assert out2["ebm/replay_rows"].item() == 4 and seen[1].shape == (12, 3)
    replayed = seen[1][8:]
    # each replayed start is one of the stored final candidates
    assert all((stored["candidate"] == row).all(-1).any() for row in replayed)
    assert len(loss.replay_buffer) == 16  # FIFO keeps growing up to capacity


def test_optional_terms_and_keys():
    torch.manual_seed(3)
    loss = EnergyShapingLoss(TransitionEnergy(3, num_cells=(8,)), contrastive_coef=0.1, energy_reg_coef=0.01,
                             replay_fraction=0.0)
    td = TensorDict(z=torch.randn(4, 3), nxt=torch.randn(4, 3), g=torch.randn(4, 3), batch_size=[4])
    loss.set_keys(latent="z", target_latent="nxt", goal_latent="g")
    out = loss(td)
    assert {"loss_refine", "loss_contrastive", "loss_energy_reg"} <= set(out.keys())
    assert out["loss_contrastive"].requires_grad and not out["ebm/alpha"].requires_grad
    with pytest.raises(ValueError):
        loss.set_keys(bogus="x")
    with pytest.raises(ValueError, match="loss_on"):
        EnergyShapingLoss(TransitionEnergy(3), loss_on="middle")


def test_training_on_synthetic_latents_points_refinement_at_the_target():
    """On straight-line latents (target one unit towards the goal), a short training run makes the
    refined candidate move towards the target."""
    torch.manual_seed(4)
    d = 4
    energy = TransitionEnergy(d, num_cells=(64, 64))
    loss = EnergyShapingLoss(energy, replay_fraction=0.0)
    opt = torch.optim.Adam(loss.parameters(), lr=2e-3)

    def batch(n=128):
        z = torch.randn(n, d) * 2
        u = torch.nn.functional.normalize(torch.randn(n, d), dim=-1)
        return TensorDict(latent=z, target_latent=z + u, goal_latent=z + (torch.rand(n, 1) * 8 + 2) * u,
                          batch_size=[n])

    for _ in range(300):
        out = loss(batch())
        opt.zero_grad()
        out["loss_refine"].backward()
        opt.step()
    out = loss(batch(512))
    assert out["ebm/direction_cosine"].item() > 0.8
    assert out["ebm/final_distance_fresh"].item() < 0.7 * out["ebm/target_step"].item()


def test_transition_energy_is_lipschitz():
    torch.manual_seed(5)
    energy = TransitionEnergy(8, num_cells=(64, 64)).eval()
    z = torch.randn(256, 8) * 5
    x = (torch.randn(256, 8) * 5).requires_grad_(True)
    (g,) = torch.autograd.grad(energy(z, x).sum(), x)
    # input map x -> [z, x, x - z] has norm sqrt(2); spectrally normalised layers; SiLU slope <= 1.1
    assert g.norm(dim=-1).max() <= math.sqrt(2) * 1.1**2 + 1e-4


def test_basin_statistics_on_a_convex_energy():
    from torchrl_ebm.evaluation import basin_statistics

    torch.manual_seed(6)
    z_t, z_g = torch.randn(10, 3), torch.randn(10, 3) + 5
    # the composed quadratic has one minimiser (the midpoint): all candidates meet there
    stats = basin_statistics(QuadraticEnergy(), z_t, z_g, num_candidates=16, init_noise=0.5, steps=60, step_size=0.2)
    assert stats["converged_fraction"] == 1.0 and stats["mean_spread"] < 1e-4
    torch.testing.assert_close(torch.tensor(stats["mean_step"]), ((z_g - z_t) / 2).norm(dim=-1).mean(), rtol=1e-3,
                               atol=1e-3)
    # a flat energy moves nothing: the spread stays the initial one
    flat = basin_statistics(lambda a, b: 0.0 * (a * b).sum(-1), z_t, z_g, steps=5, step_size=0.2)
    assert flat["converged_fraction"] < 0.5
    assert abs(flat["mean_spread"] - flat["mean_initial_spread"]) < 1e-6


def test_out_keys_and_the_keyword_argument_call():
    from torchrl_ebm.modules import TransitionEnergy
    from torchrl_ebm.objectives import EnergyShapingLoss

    loss = EnergyShapingLoss(TransitionEnergy(4, num_cells=(8,)), contrastive_coef=0.1)
    assert loss.out_keys[:2] == ["loss_refine", "loss_contrastive"] and "ebm/energy_gap" in loss.out_keys
    z = torch.zeros(6, 4)
    torch.manual_seed(0)
    values = loss(latent=z, target_latent=z + 1, goal_latent=z + 2)
    assert isinstance(values, tuple) and len(values) == len(loss.out_keys)
    torch.manual_seed(0)
    td = loss(TensorDict(latent=z, target_latent=z + 1, goal_latent=z + 2, batch_size=[6]))
    assert set(td.keys()) == set(loss.out_keys)
