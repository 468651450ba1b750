"""Energy shaping in an agent that is not ours: a point mass, a random-feature encoder, a custom energy.

``EnergyShapingLoss`` only needs a module ``(z [B, d], z' [B, d]) -> [B]`` and a TensorDict with a
current latent, a target latent k steps ahead and a goal latent. This script builds all of that
without OGBench, the Hilbert encoder or ``TransitionEnergy``:

1. a point mass on the plane walks towards a random goal (unit speed, noisy heading); each
   trajectory gives rows ``(s_t, s_{t+k}, s_g)`` with ``s_g`` a later state of the same trajectory;
2. the rows go into a torchrl ``ReplayBuffer`` with a ``LazyTensorStorage``;
3. a fixed random-feature encoder (a frozen random linear map ``R^2 -> R^16`` with orthonormal
   columns, as a ``TensorDictModule``) writes the latents under our own key names
   (``z``, ``z_ahead``, ``z_goal``), which ``set_keys`` maps onto the loss's keys;
4. a custom energy (an MLP on ``[z, z']`` with Softplus activations, no spectral norm) is trained
   with ``torch.optim.Adam`` together with the loss's learnable step size alpha;
5. planning: ``torchrl_ebm.modules.refine`` on the composed energy ``E(z_t, x) + E(x, z_g)``,
   started at ``z_t``, on held-out rows; the refined latent should land near ``z_{t+k}``.

It prints the mean distance from the refined latent to the k-step target before and after
training (and the distance of not moving at all, ``||z_t - z_{t+k}||``).

    python examples/energy_shaping_in_another_agent.py
"""
from __future__ import annotations

import argparse

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import LazyTensorStorage, ReplayBuffer

from torchrl_ebm.modules import composed_energy, refine
from torchrl_ebm.objectives import EnergyShapingLoss


def collect_point_mass(num_traj: int, length: int, k: int, generator: torch.Generator) -> TensorDict:
    """Rows ``(observation, target_observation, goal)`` from goal-directed point-mass trajectories."""
    start = torch.rand(num_traj, 2, generator=generator) * 20 - 10
    angle = torch.rand(num_traj, generator=generator) * 2 * torch.pi
    radius = 15 + 10 * torch.rand(num_traj, 1, generator=generator)  # goals 15-25 units away
    goal = start + radius * torch.stack([angle.cos(), angle.sin()], -1)
    states = [start]
    for _ in range(length):
        s = states[-1]
        heading = (goal - s) / (goal - s).norm(dim=-1, keepdim=True).clamp_min(1e-6)
        move = heading + 0.3 * torch.randn(num_traj, 2, generator=generator)
        step = torch.minimum((goal - s).norm(dim=-1, keepdim=True), torch.ones(num_traj, 1))  # stop at the goal
        states.append(s + step * move / move.norm(dim=-1, keepdim=True).clamp_min(1e-6))
    states = torch.stack(states, 1)  # [N, T + 1, 2]
    t = torch.arange(length - k + 1).expand(num_traj, -1)  # sources with a k-step target inside the trajectory
    g = t + k + (torch.rand(t.shape, generator=generator) * (length - t - k + 1)).long()  # later state, >= t + k
    rows = torch.arange(num_traj)[:, None].expand_as(t)
    return TensorDict(observation=states[rows, t], target_observation=states[rows, t + k], goal=states[rows, g],
                      batch_size=t.shape).reshape(-1)


class PairEnergy(nn.Module):
    """Any energy will do: here an MLP on ``[z, z']`` with Softplus activations, ``-> [B]``."""

    def __init__(self, latent_dim: int, hidden: int = 128):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(2 * latent_dim, hidden), nn.Softplus(), nn.Linear(hidden, hidden),
                                 nn.Softplus(), nn.Linear(hidden, 1))

    def forward(self, z: torch.Tensor, z_next: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([z, z_next], -1)).squeeze(-1)


def random_feature_encoder(latent_dim: int, generator: torch.Generator) -> TensorDictSequential:
    """A frozen random linear map with orthonormal columns (distances preserved), one module per key."""
    linear = nn.Linear(2, latent_dim)
    with torch.no_grad():
        linear.weight.copy_(torch.linalg.qr(torch.randn(latent_dim, 2, generator=generator)).Q)
        linear.bias.copy_(torch.randn(latent_dim, generator=generator))
    linear.requires_grad_(False)
    return TensorDictSequential(*(TensorDictModule(linear, in_keys=[src], out_keys=[dst]) for src, dst in
                                  (("observation", "z"), ("target_observation", "z_ahead"), ("goal", "z_goal"))))


@torch.no_grad()
def planning_distance(energy: nn.Module, batch: TensorDict, *, steps: int, step_size: float) -> float:
    """Mean ``||x - z_{t+k}||`` after ``steps`` refinement steps from ``z_t`` on the composed energy."""
    z_t, z_g = batch["z"], batch["z_goal"]
    result = refine(lambda x: composed_energy(energy, z_t, x, z_g), z_t, steps=steps, step_size=step_size)
    return (result.final - batch["z_ahead"]).norm(dim=-1).mean().item()


def main(steps: int = 1000, *, seed: int = 0, k: int = 5, latent_dim: int = 16, batch_size: int = 256,
         planner_steps: int = 3, verbose: bool = True) -> dict[str, float]:
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    encoder = random_feature_encoder(latent_dim, gen)
    train_rows, test_rows = collect_point_mass(500, 20, k, gen), collect_point_mass(100, 20, k, gen)
    buffer = ReplayBuffer(storage=LazyTensorStorage(len(train_rows)), batch_size=batch_size)
    buffer.extend(train_rows)
    test = encoder(test_rows[torch.randperm(len(test_rows), generator=gen)[:1024]])

    energy = PairEnergy(latent_dim)
    loss = EnergyShapingLoss(energy, alpha_init=0.5, min_steps=2, max_steps=3)
    loss.set_keys(latent="z", target_latent="z_ahead", goal_latent="z_goal")  # our names, not the defaults
    optimizer = torch.optim.Adam([{"params": energy.parameters(), "lr": 1e-3},
                                  {"params": [loss.log_alpha], "lr": 1e-2}])

    stay = (test["z"] - test["z_ahead"]).norm(dim=-1).mean().item()
    before = planning_distance(energy, test, steps=planner_steps, step_size=float(loss.alpha.detach()))
    for i in range(steps):
        out = loss(encoder(buffer.sample()))
        optimizer.zero_grad()
        sum(v for key, v in out.items() if key.startswith("loss_")).backward()
        optimizer.step()
        if verbose and (i + 1) % max(1, steps // 5) == 0:
            print(f"step {i + 1:5d}  loss_refine {out['loss_refine'].item():7.3f}  "
                  f"cosine {out['ebm/direction_cosine'].item():.2f}  alpha {out['ebm/alpha'].item():.3f}")
    after = planning_distance(energy, test, steps=planner_steps, step_size=float(loss.alpha.detach()))
    if verbose:
        print(f"distance of z_t to the {k}-step target (not moving): {stay:.3f}")
        print(f"distance of the refined latent to the target: before training {before:.3f}, after {after:.3f}")
    return {"stay": stay, "before": before, "after": after, "alpha": float(loss.alpha.detach())}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    main(args.steps, seed=args.seed)
