"""QRL: the IQE distance is a quasimetric (zero on the diagonal, triangle inequality, asymmetric) and matches
hand values; the value / multiplier / dynamics losses by hand, the dual step's direction, gradients reaching
exactly their parameters, and the agent through the trainer."""
import math

import pytest
import torch
from tensordict import TensorDict
from torch import nn

from torchrl_ebm.agents import get_agent, load_agent
from torchrl_ebm.modules import iqe_distance, LatentDynamicsCritic, QuasimetricValue
from torchrl_ebm.objectives import LatentDynamicsLoss, QuasimetricValueLoss
from torchrl_ebm.trainers import train


def test_iqe_by_hand():
    d = lambda x, y, a=0.5: iqe_distance(torch.tensor([x]), torch.tensor([y]), dim_per_component=2, alpha=a).item()  # noqa: E731
    assert d([0.0, 0.5], [1.0, 2.0]) == pytest.approx(2.0)        # [0, 1] u [0.5, 2] = [0, 2]
    assert d([0.0, 2.0], [1.0, 3.0]) == pytest.approx(2.0)        # disjoint [0, 1] u [2, 3]
    assert d([0.0, 5.0], [1.0, 3.0]) == pytest.approx(1.0)        # the second interval is empty
    # two components (lengths 1 and 3): alpha mixes the mean (2) and the max (3)
    assert d([0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 3.0, 0.0], a=0.25) == pytest.approx(0.25 * 2 + 0.75 * 3)


def _iqe_by_sorting_all_ends(x, y, d, alpha):
    """OGBench's ``GCIQEValue`` algorithm (sort the 2d ends, count the intervals covering each gap), as the reference."""
    x, y = x.reshape(*x.shape[:-1], -1, d), y.reshape(*y.shape[:-1], -1, d)
    valid = (x < y).to(x.dtype)
    ends, order = torch.sort(torch.cat([x, y], -1), dim=-1)
    step = torch.gather(torch.cat([-valid, valid], -1), -1, order)  # an x end opens a valid interval
    covered = -(torch.cumsum(step, -1) < 0).to(x.dtype)
    increments = torch.cat([covered[..., :1], covered[..., 1:] - covered[..., :-1]], -1)
    components = (ends * increments).sum(-1)
    return alpha * components.mean(-1) + (1 - alpha) * components.amax(-1)


def test_iqe_matches_ogbench_algorithm_in_value_and_gradient():
    torch.manual_seed(0)
    for shape, d in [((64, 16), 8), ((4, 5, 64), 8), ((9, 12), 3), ((6, 4), 4)]:
        x = torch.randn(*shape, dtype=torch.float64, requires_grad=True)
        y = torch.randn(*shape, dtype=torch.float64, requires_grad=True)
        ours, ref = iqe_distance(x, y, dim_per_component=d, alpha=0.3), _iqe_by_sorting_all_ends(x, y, d, 0.3)
        torch.testing.assert_close(ours, ref, rtol=0, atol=1e-12)
        w = torch.rand_like(ours)
        for g_ours, g_ref in zip(torch.autograd.grad((w * ours).sum(), (x, y)), torch.autograd.grad((w * ref).sum(), (x, y))):
            torch.testing.assert_close(g_ours, g_ref, rtol=0, atol=1e-12)
    # by hand: [0, 1] u [0.5, 2] = [0, 2]: d/dx = (-1, 0) (the merged run's start), d/dy = (0, 1) (its end)
    x, y = torch.tensor([[0.0, 0.5]], requires_grad=True), torch.tensor([[1.0, 2.0]], requires_grad=True)
    gx, gy = torch.autograd.grad(iqe_distance(x, y, dim_per_component=2, alpha=1.0).sum(), (x, y))
    assert gx.tolist() == [[-1.0, 0.0]] and gy.tolist() == [[0.0, 1.0]]


def test_iqe_is_a_quasimetric():
    torch.manual_seed(0)
    x, y, z = torch.randn(3, 200, 32).unbind(0)
    for alpha in (0.0, 0.3, 1.0):
        dist = lambda a, b: iqe_distance(a, b, dim_per_component=8, alpha=alpha)  # noqa: E731
        assert bool((dist(x, x) == 0).all()) and bool((dist(x, y) >= 0).all())
        assert bool((dist(x, z) <= dist(x, y) + dist(y, z) + 1e-5).all())
    assert not torch.allclose(iqe_distance(x, y, dim_per_component=8, alpha=0.5),
                              iqe_distance(y, x, dim_per_component=8, alpha=0.5))


def _identity_value():
    value = QuasimetricValue(2, num_cells=(4,), latent_dim=2, dim_per_component=2)
    value.encoder = nn.Identity()  # phi(s) = s; alpha = sigmoid(0) = 0.5
    return value


def test_value_and_multiplier_losses_by_hand_and_the_dual_step_raises_lambda_when_violated():
    loss = QuasimetricValueLoss(_identity_value(), eps=0.05)
    td = TensorDict({"observation": torch.tensor([[0.0, 0.0]]), "goal": torch.tensor([[1.0, 1.0]]),
                     "next": {"observation": torch.tensor([[0.5, 3.0]])}}, [1])
    out = loss(td)
    # d(s, g) = 1; d(s, s') = 3 -> relu(3 - 1)^2 = 4; lambda = 1
    assert out["loss_value"].item() == pytest.approx(100 * math.log1p(math.exp(5 - 0.01)) + 4.0, rel=1e-6)
    assert out["loss_lambda"].item() == pytest.approx(0.05 - 4.0, rel=1e-6)
    out["loss_lambda"].backward()
    assert loss.log_lambda.grad.item() < 0  # descent on log lambda raises lambda: the constraint is violated


def test_dynamics_loss_by_hand():
    value = _identity_value()
    critic = LatentDynamicsCritic(value, 2, num_cells=(4,))
    last = [m for m in critic.dynamics.modules() if isinstance(m, nn.Linear)][-1]
    with torch.no_grad():
        last.weight.zero_(), last.bias.zero_()  # f = 0: the prediction is phi(s)
    td = TensorDict({"observation": torch.tensor([[0.0, 0.0]]), "action": torch.zeros(1, 2),
                     "next": {"observation": torch.tensor([[1.0, -2.0]])}}, [1])
    # d(s', s) = [-2, 0] = 2, d(s, s') = [0, 1] = 1: (2 + 1) / 2
    assert LatentDynamicsLoss(critic)(td)["loss_dynamics"].item() == pytest.approx(1.5)


def test_each_loss_trains_only_its_parameters():
    cls = get_agent("qrl")
    agent = cls(cls.make_config({"model": {"hidden": [16], "latent_dim": 16}}), "pointmaze-medium-navigate")
    g = torch.Generator().manual_seed(0)
    b = 16
    td = TensorDict({"observation": torch.randn(b, 2, generator=g), "goal": torch.randn(b, 2, generator=g),
                     "actor_goal": torch.randn(b, 2, generator=g), "action": torch.rand(b, 2, generator=g) * 2 - 1,
                     "next": {"observation": torch.randn(b, 2, generator=g)}}, [b])
    value = {id(p) for p in agent.value.parameters()}
    owners = {"loss_value": value, "loss_lambda": {id(agent.value_loss.log_lambda)},
              "loss_dynamics": value | {id(p) for p in agent.critic.dynamics.parameters()},
              "loss_actor": {id(p) for p in agent.actor.parameters()}}
    for term, owned in owners.items():
        agent.zero_grad(set_to_none=True)
        agent.loss(td)[term].backward()
        for name, p in agent.named_parameters():
            touched = p.grad is not None and bool(p.grad.abs().sum() > 0)
            assert touched == (id(p) in owned), (term, name)


def test_the_agent_trains(small_navigate, compose_cfg, data_dir, tmp_path):
    common = ["agent=qrl", "size=tiny", "agent.model.latent_dim=16", "train.steps=8", "train.val_interval=4",
              "train.val_batches=1", "eval.episodes_per_task=1", "eval.max_episode_steps=5", "logger.backend=",
              f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}", "data.generate_if_missing=false"]
    res = train(compose_cfg("train", [*common, "seed=1"]), tmp_path / "one", progress=False)
    assert set(res["final"]) == {"qrl"} and res["task_settings"] == {"loss.alpha": 0.0003}
    assert load_agent(tmp_path / "one" / "qrl_model.pt").step == 8
