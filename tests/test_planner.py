import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.envs import SerialEnv
from torchrl.envs.utils import check_env_specs, ExplorationType, set_exploration_type

from torchrl_ebm.envs import make_ogbench_env
from torchrl_ebm.modules import HilbertEncoder, make_skill_actor, TransitionEnergy
from torchrl_ebm.planning import EnergyPlanner, EnergyPlannerTransform, RefinementActor


class QuadraticEnergy(nn.Module):
    def forward(self, a, b):
        return 0.5 * ((b - a) ** 2).sum(-1)


def _identity_encoder(d=2):
    enc = HilbertEncoder(2, latent_dim=d, num_cells=(), ensemble_size=1)
    with torch.no_grad():
        enc.ensemble.params[0]["0", "weight"].copy_(torch.eye(d, 2))
        enc.ensemble.params[0]["0", "bias"].zero_()
    return enc


def test_skill_is_unit_and_points_at_the_minimiser():
    planner = EnergyPlanner(_identity_encoder(), QuadraticEnergy(), steps=60, step_size=0.2)
    td = TensorDict(observation=torch.tensor([[0.0, 0.0], [2.0, 1.0]]), goal=torch.tensor([[4.0, 0.0], [2.0, 5.0]]),
                    batch_size=[2])
    with torch.no_grad():
        out = planner(td)
    torch.testing.assert_close(out["subgoal_latent"], torch.tensor([[2.0, 0.0], [2.0, 3.0]]), atol=1e-4, rtol=0)
    torch.testing.assert_close(out["skill"], torch.tensor([[1.0, 0.0], [0.0, 1.0]]), atol=1e-4, rtol=0)
    torch.testing.assert_close(out["latent"], td["observation"])


def test_latent_plan_rollout():
    planner = EnergyPlanner(_identity_encoder(), QuadraticEnergy(), steps=5, step_size=0.2)
    z0, zg = torch.tensor([[0.0, 0.0]]), torch.tensor([[3.0, 4.0]])
    plan = planner.plan(z0, zg, n=4, beta=0.5)
    assert plan.shape == (5, 1, 2)
    steps = plan[1:] - plan[:-1]
    torch.testing.assert_close(steps.norm(dim=-1), torch.full((4, 1), 0.5))
    torch.testing.assert_close(steps / 0.5, torch.tensor([0.6, 0.8]).expand(4, 1, 2))  # straight to the goal


def _trained_like_modules(seed=0):
    torch.manual_seed(seed)
    enc = HilbertEncoder(2, latent_dim=8, num_cells=(16,))
    energy = TransitionEnergy(8, num_cells=(16,))
    actor = make_skill_actor(2, 8, 2, num_cells=(16,))
    return enc, energy, actor


def test_transform_and_refinement_actor_agree_in_a_real_env():
    enc, energy, actor = _trained_like_modules()
    planner = EnergyPlanner(enc, energy, steps=3, step_size=0.5)
    env = make_ogbench_env("pointmaze-medium-navigate", task_id=2, seed=0)
    env.append_transform(EnergyPlannerTransform(planner))
    check_env_specs(env)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(5, policy=actor)  # the unchanged skill actor reads (observation, skill)
        for key in ("latent", "subgoal_latent", "skill"):
            assert rollout[key].shape == (5, 8) and rollout["next", key].shape == (5, 8)
        torch.testing.assert_close(rollout["skill"].norm(dim=-1), torch.ones(5))
        policy = RefinementActor(planner, actor)
        again = policy(rollout.select("observation", "goal").clone())
    torch.testing.assert_close(again["action"], rollout["action"])
    torch.testing.assert_close(again["skill"], rollout["skill"])


def test_batched_transform_and_policy_rollout():
    enc, energy, actor = _trained_like_modules(1)
    planner = EnergyPlanner(enc, energy, steps=2, step_size=0.5)
    env = SerialEnv(3, [lambda k=k: make_ogbench_env("pointmaze-medium-navigate", task_id=k, seed=k) for k in (1, 2, 3)])
    try:
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            r = env.rollout(4, policy=RefinementActor(planner, actor))
        assert r.shape == (3, 4) and r["skill"].shape == (3, 4, 8)
        from torchrl.envs import TransformedEnv

        tenv = TransformedEnv(env, EnergyPlannerTransform(planner))
        check_env_specs(tenv)
        assert tenv.reset()["skill"].shape == (3, 8)
    finally:
        env.close()


def test_goal_radius_makes_a_near_goal_its_own_subgoal():
    from tensordict import TensorDict

    from torchrl_ebm.modules import HilbertEncoder, TransitionEnergy
    from torchrl_ebm.planning import EnergyPlanner, unit_direction

    torch.manual_seed(0)
    enc, energy = HilbertEncoder(2, latent_dim=4, num_cells=(8,)), TransitionEnergy(4, num_cells=(8,)).eval()
    td = TensorDict(observation=torch.randn(6, 2), goal=torch.randn(6, 2), batch_size=[6])
    with torch.no_grad():
        z, zg = enc.encode(td["observation"]), enc.encode(td["goal"])
        dist = (zg - z).norm(dim=-1)
        radius = float(dist.median())
        plain = EnergyPlanner(enc, energy, steps=1)(td.clone())
        near = EnergyPlanner(enc, energy, steps=1, goal_radius=radius)(td.clone())
    inside = dist <= radius
    assert inside.any() and (~inside).any()
    torch.testing.assert_close(near["subgoal_latent"][inside], zg[inside])
    torch.testing.assert_close(near["skill"][inside], unit_direction(z, zg)[inside])
    torch.testing.assert_close(near["subgoal_latent"][~inside], plain["subgoal_latent"][~inside])
    with pytest.raises(ValueError, match="goal_radius"):
        EnergyPlanner(enc, energy, goal_radius=-1.0)


def test_transition_energy_pickles_without_touching_the_original():
    import pickle

    energy = TransitionEnergy(4, num_cells=(8, 8))
    before = {k: v.clone() for k, v in energy.state_dict().items()}
    copy = pickle.loads(pickle.dumps(energy))
    z = torch.randn(5, 4)
    torch.testing.assert_close(copy.eval()(z, z + 1), energy.eval()(z, z + 1))
    assert copy.training == energy.training and copy.has_input_grads
    for k, v in energy.state_dict().items():  # spectral norm's u, v included, unchanged
        torch.testing.assert_close(v, before[k], rtol=0, atol=0)
        torch.testing.assert_close(copy.state_dict()[k], v, rtol=0, atol=0)


def test_the_planner_runs_in_collector_and_parallel_env_workers():
    import gc
    from functools import partial

    from torchrl.collectors import MultiSyncCollector
    from torchrl.envs import EnvCreator, ParallelEnv

    from torchrl_ebm.envs import make_ogbench_env
    from torchrl_ebm.modules import make_skill_actor
    from torchrl_ebm.planning import EnergyPlannerTransform

    torch.manual_seed(0)
    planner = EnergyPlanner(HilbertEncoder(2, latent_dim=4, num_cells=(8,)), TransitionEnergy(4, num_cells=(8,)),
                            steps=1)
    policy = RefinementActor(planner, make_skill_actor(2, 4, 2, num_cells=(8,))).eval()  # (no power iterations)
    weights = {k: v.clone() for k, v in policy.state_dict().items()}
    make = EnvCreator(partial(make_ogbench_env, "pointmaze-medium-navigate", max_episode_steps=10))
    collector = MultiSyncCollector([make, make], policy, frames_per_batch=20, total_frames=20,
                                   auto_register_policy_transforms=False)  # our policies need no env transform
    try:
        (batch,) = list(collector)
    finally:
        collector.shutdown()
        del collector  # torchrl's weight-sync scheme must be finalised now: at interpreter exit it hangs
        gc.collect()
    assert batch["skill"].shape[-1] == 4 and "subgoal_latent" in batch.keys() and batch.numel() == 20
    for k, v in policy.state_dict().items():  # the caller's policy is left as it was (no meta tensors)
        assert v.device.type == "cpu"
        torch.testing.assert_close(v, weights[k], rtol=0, atol=0)
    env = ParallelEnv(2, EnvCreator(lambda: make_ogbench_env("pointmaze-medium-navigate", max_episode_steps=10)
                                    .append_transform(EnergyPlannerTransform(planner))))
    try:
        assert env.reset()["skill"].shape == (2, 4)
    finally:
        env.close()
