"""TransitionEnergy's written-out input gradient: equal to autograd's, and the loss/planner paths that use it."""
import pytest
import torch
from tensordict import TensorDict
from torch import nn

from torchrl_ebm.modules import composed_energy, composed_energy_and_grad, composed_value_and_grad, HilbertEncoder, \
    refine, TransitionEnergy
from torchrl_ebm.objectives import EnergyShapingLoss
from torchrl_ebm.planning import EnergyPlanner


def _autograd_input_grads(energy, z, z_next):
    z, z_next = z.clone().requires_grad_(True), z_next.clone().requires_grad_(True)
    e = energy(z, z_next)
    g_z, g_next = torch.autograd.grad(e.sum(), (z, z_next))
    return e.detach(), g_z, g_next


@pytest.mark.parametrize("activation,cells", [(nn.SiLU, (16, 8, 12)), (nn.Tanh, (16,)), (nn.SiLU, (32, 32))])
def test_input_grads_equal_autograd(activation, cells):
    torch.manual_seed(0)
    energy = TransitionEnergy(4, num_cells=cells, activation=activation).eval()
    z, z_next = torch.randn(7, 4), torch.randn(7, 4)
    ours = energy.energy_and_input_grads(z, z_next)
    for a, b in zip(ours, _autograd_input_grads(energy, z, z_next)):
        torch.testing.assert_close(a, b, atol=1e-6, rtol=1e-5)
    x, z_g = torch.randn(7, 4, requires_grad=True), torch.randn(7, 4)
    e = composed_energy(energy, z, x, z_g)
    (g,) = torch.autograd.grad(e.sum(), x)
    e2, g2 = composed_energy_and_grad(energy, z, x, z_g)
    torch.testing.assert_close(e2, e.detach(), atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(g2, g, atol=1e-6, rtol=1e-5)


def test_a_linear_energy_has_the_hand_computed_gradient():
    # one hidden Tanh unit: E = w2 tanh(w1 . [z, z', z' - z] + b1) + b2, so dE/dz' = w2 (1 - tanh^2) (w1_b + w1_c)
    energy = TransitionEnergy(1, num_cells=(1,), activation=nn.Tanh).eval()
    w1, w2 = energy.net[0].weight.detach(), energy.net[2].weight.detach()
    b1 = energy.net[0].bias.detach()
    z, z_next = torch.tensor([[0.3]]), torch.tensor([[-0.2]])
    h = (w1 @ torch.tensor([0.3, -0.2, -0.5]) + b1).squeeze()
    e, g_z, g_next = energy.energy_and_input_grads(z, z_next)
    slope = w2.squeeze() * (1 - torch.tanh(h) ** 2)
    torch.testing.assert_close(g_next.squeeze(), slope * (w1[0, 1] + w1[0, 2]))
    torch.testing.assert_close(g_z.squeeze(), slope * (w1[0, 0] - w1[0, 2]))


def test_unknown_activation_falls_back_to_autograd():
    energy = TransitionEnergy(3, num_cells=(8,), activation=nn.ReLU)
    assert not energy.has_input_grads and composed_value_and_grad(energy, torch.zeros(2, 3), torch.ones(2, 3)) is None
    assert not TransitionEnergy(3, num_cells=()).has_input_grads  # a single linear layer: no hidden activation
    with pytest.raises(ValueError, match="no analytic input gradient for activations \\['ReLU'\\]"):
        energy.energy_and_input_grads(torch.zeros(2, 3), torch.ones(2, 3))


def _loss_pair(**kw):
    torch.manual_seed(3)
    energy = TransitionEnergy(4, num_cells=(16, 16)).eval()  # eval: no power-iteration step between the two runs
    td = TensorDict(latent=torch.randn(10, 4), target_latent=torch.randn(10, 4), goal_latent=torch.randn(10, 4),
                    batch_size=[10])
    out = {}
    for analytic in (False, True):
        loss = EnergyShapingLoss(energy, min_steps=3, max_steps=3, replay_fraction=0.0, analytic_gradient=analytic,
                                 **kw)
        assert (loss.value_and_grad_fn(td["latent"], td["goal_latent"]) is not None) == analytic  # the path taken
        energy.zero_grad()
        torch.manual_seed(4)  # same initial noise and step sizes
        res = loss(td)
        res["loss_refine"].backward()
        grads = {n: torch.zeros_like(p) if p.grad is None else p.grad.clone() for n, p in energy.named_parameters()}
        out[analytic] = res, grads, loss.log_alpha.grad
    return out


@pytest.mark.parametrize("composed", [True, False])
def test_loss_values_and_parameter_gradients_equal_the_double_backward(composed):
    (a, ga, alpha_a), (b, gb, alpha_b) = _loss_pair(composed_in_training=composed).values()
    for key in ("loss_refine", "ebm/final_distance", "ebm/energy_gap", "ebm/grad_norm_last"):
        torch.testing.assert_close(a[key], b[key], atol=1e-5, rtol=1e-5)
    for name in ga:
        torch.testing.assert_close(ga[name], gb[name], atol=1e-5, rtol=1e-4, msg=name)
    torch.testing.assert_close(alpha_a, alpha_b, atol=1e-5, rtol=1e-4)


def test_compiled_gradient_equals_eager():
    torch.manual_seed(5)
    energy = TransitionEnergy(4, num_cells=(16, 16)).eval()
    z_t, x, z_g = torch.randn(6, 4), torch.randn(6, 4), torch.randn(6, 4)
    eager = composed_energy_and_grad(energy, z_t, x, z_g)
    compiled = composed_energy_and_grad(energy, z_t, x, z_g, compiled=True)
    for a, b in zip(eager, compiled):
        torch.testing.assert_close(a, b, atol=1e-6, rtol=1e-5)


def test_a_failing_compiler_names_the_switch(monkeypatch):
    import torch._inductor.exc

    import torchrl_ebm.modules.energy as energy_module

    def broken_compile(fn, **kwargs):
        def run(*args):
            raise torch._inductor.exc.InvalidCxxCompiler()
        return run
    monkeypatch.setattr(energy_module, "_COMPILED", None)
    monkeypatch.setattr(torch, "compile", broken_compile)
    energy = TransitionEnergy(4, num_cells=(8,))
    with pytest.raises(RuntimeError, match="train.compile=false"):
        composed_energy_and_grad(energy, torch.zeros(2, 4), torch.ones(2, 4), torch.ones(2, 4), compiled=True)


def test_planning_builds_no_graph_and_matches_autograd():
    torch.manual_seed(6)
    energy = TransitionEnergy(4, num_cells=(16,)).eval()
    planner = EnergyPlanner(HilbertEncoder(2, latent_dim=4, num_cells=(8,)), energy, steps=3, step_size=0.5)
    td = TensorDict(observation=torch.randn(5, 2), goal=torch.randn(5, 2), batch_size=[5])
    with torch.no_grad():
        out = planner(td)
    assert not out["subgoal_latent"].requires_grad
    z_t, z_g = out["latent"], planner.planner.encoder.encode(td["goal"]).detach()
    ref = refine(lambda x: composed_energy(energy, z_t, x, z_g), z_t, steps=3, step_size=0.5)
    torch.testing.assert_close(out["subgoal_latent"], ref.final, atol=1e-6, rtol=1e-5)


def test_mixed_precision_keeps_float32_energies_and_gradients():
    energy = TransitionEnergy(4, num_cells=(32, 32)).eval()
    z_t, x, z_g = torch.randn(6, 4), torch.randn(6, 4), torch.randn(6, 4)
    e32, g32 = composed_energy_and_grad(energy, z_t, x, z_g)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        e16, g16 = composed_energy_and_grad(energy, z_t, x, z_g)
    assert e16.dtype == g16.dtype == torch.float32
    assert (g16 - g32).abs().max() <= 0.02 * g32.abs().max()  # bfloat16 hidden layers: ~3 significant digits


def test_planning_caches_the_normalised_weights_and_notices_every_change():
    from torchrl_ebm.modules import TransitionEnergy

    torch.manual_seed(0)
    energy = TransitionEnergy(4, num_cells=(8, 8)).eval()
    z, z2 = torch.randn(5, 4), torch.randn(5, 4)

    with torch.no_grad():
        first = energy.energy_and_input_grads(z, z2)
        assert energy._weight_cache is not None
        cached = energy._weight_cache[1]
        energy.energy_and_input_grads(z, z2)
        assert energy._weight_cache[1] is cached  # reused between decisions
        energy.net[0].parametrizations.weight.original.add_(torch.randn(8, 12))  # any change of the parameters ...
        second = energy.energy_and_input_grads(z, z2)
    assert energy._weight_cache[1] is not cached  # ... rebuilds them
    want = [m.weight.detach() for m in energy._linears]
    for got, w in zip(energy._weight_cache[1], want):
        torch.testing.assert_close(got, w)
    assert not torch.allclose(first[0], second[0])
    with torch.enable_grad():  # with gradients (training), the weights are always the live ones
        assert energy.train()._effective_weights()[0].requires_grad
