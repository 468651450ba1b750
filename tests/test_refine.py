import pytest
import torch

from torchrl_ebm.modules import refine, RefinementError


def _quadratic(a, m):
    """E(x) = 0.5 (x - m)^T A (x - m), minimiser m, gradient A (x - m)."""
    return lambda x: 0.5 * (((x - m) @ a) * (x - m)).sum(-1)


def test_converges_to_the_minimiser_of_a_convex_energy():
    torch.manual_seed(0)
    a = torch.tensor([[3.0, 0.5], [0.5, 1.0]])
    m = torch.randn(5, 2)
    res = refine(_quadratic(a, m), torch.randn(5, 2) * 4, steps=200, step_size=0.3)
    torch.testing.assert_close(res.final, m, atol=1e-5, rtol=0)
    assert res.iterates.shape == (201, 5, 2) and res.energies.shape == (200, 5)
    assert (res.energies[1:] <= res.energies[:-1] + 1e-6).all()  # monotone descent for alpha < 2 / lambda_max


def test_one_step_is_the_closed_form_and_per_sample_step_size():
    a, m = torch.eye(2) * 2, torch.zeros(3, 2)
    x0 = torch.tensor([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    alpha = torch.tensor([[0.1], [0.2], [0.25]])
    res = refine(_quadratic(a, m), x0, steps=1, step_size=alpha)
    torch.testing.assert_close(res.final, x0 - alpha * (x0 @ a))
    torch.testing.assert_close(res.grad_norms[0], (x0 @ a).norm(dim=-1))


def test_langevin_noise_is_added_before_the_gradient():
    m = torch.zeros(1, 2)
    g = torch.Generator().manual_seed(1)
    res = refine(_quadratic(torch.eye(2), m), torch.zeros(1, 2), steps=1, step_size=0.5, noise_scale=2.0, generator=g)
    eps = torch.randn(1, 2, generator=torch.Generator().manual_seed(1))
    noisy = 2.0 * eps
    torch.testing.assert_close(res.final, noisy - 0.5 * noisy)


def test_planning_mode_keeps_no_graph():
    w = torch.nn.Parameter(torch.tensor([1.5]))
    with torch.no_grad():  # planning runs in no_grad; refine still needs input gradients
        res = refine(lambda x: w * (x**2).sum(-1), torch.ones(4, 3), steps=3, step_size=0.1)
    assert res.iterates.grad_fn is None and not res.iterates.requires_grad
    assert res.energies.grad_fn is None
    assert w.grad is None
    torch.testing.assert_close(res.final, torch.ones(4, 3) * (1 - 0.1 * 2 * 1.5) ** 3)


def test_training_mode_is_differentiable_in_parameters_and_step_size():
    w = torch.nn.Parameter(torch.tensor([1.0]))
    log_alpha = torch.nn.Parameter(torch.tensor(0.0))
    x0 = torch.ones(2, 1)
    res = refine(lambda x: 0.5 * w * (x**2).sum(-1), x0, steps=2, step_size=0.25 * log_alpha.exp(), create_graph=True)
    res.final.sum().backward()
    # x2 = (1 - 0.25 a w)^2 x0 -> d/dw = 2 (1 - 0.25 a w)(-0.25 a) * sum(x0) with a = 1, w = 1
    torch.testing.assert_close(w.grad, torch.tensor([2 * 0.75 * -0.25 * 2]))
    torch.testing.assert_close(log_alpha.grad, torch.tensor(2 * 0.75 * -0.25 * 2))
    assert not x0.requires_grad  # the caller's tensor is untouched


def test_detach_between_steps_cuts_the_path_through_earlier_iterates():
    w = torch.nn.Parameter(torch.tensor([1.0]))
    res = refine(lambda x: 0.5 * w * (x**2).sum(-1), torch.ones(1, 1), steps=2, step_size=0.25, create_graph=True,
                 detach_between_steps=True)
    res.final.sum().backward()
    # only the last step is differentiated: x2 = x1 - 0.25 w x1 with x1 = 0.75 treated as a constant
    torch.testing.assert_close(w.grad, torch.tensor([-0.25 * 0.75]))


def test_nan_gradient_raises():
    with pytest.raises(RefinementError, match="NaN/inf.*row 1"):
        refine(lambda x: (x.sqrt()).sum(-1), torch.tensor([[1.0], [-1.0]]), steps=1, step_size=0.1)
    # sqrt(|x| + x): row 0 steps from x = 1 to x < 0 where the gradient is inf; row 1 stays finite
    with pytest.raises(RefinementError, match="step 1: .* 1 candidate.*row 0"):
        refine(lambda x: (x.abs() + x).sqrt().sum(-1), torch.tensor([[1.0], [5.0]]), steps=3, step_size=2.0)
    with pytest.raises(ValueError, match="steps"):
        refine(lambda x: x.sum(-1), torch.zeros(1, 1), steps=-1, step_size=0.1)


def test_unrecorded_refinement_keeps_only_the_final_iterate():
    target = torch.tensor([[1.0, -2.0], [0.5, 0.0]])
    fn = lambda x: 0.5 * ((x - target) ** 2).sum(-1)  # noqa: E731
    full = refine(fn, torch.zeros(2, 2), steps=3, step_size=0.5)
    last = refine(fn, torch.zeros(2, 2), steps=3, step_size=0.5, record=False)
    torch.testing.assert_close(last.final, full.final, rtol=0, atol=0)
    assert last.iterates.shape == (1, 2, 2) and last.energies.shape == (0, 2) and last.grad_norms.shape == (0, 2)
    assert refine(fn, torch.zeros(2, 2), steps=0, step_size=0.5, record=False).final.abs().sum() == 0
    with pytest.raises(RefinementError, match="NaN/inf.*1 candidate.*row 1"):
        refine(lambda x: (x.sqrt()).sum(-1), torch.tensor([[1.0], [-1.0]]), steps=2, step_size=0.1, record=False)
