"""Pure index functions for goal-conditioned sampling (OGBench ``GCDataset.sample_goals``).

All functions work on flat transition indices of a TED storage in which each trajectory
occupies a contiguous block of rows. ``final_index[i]`` is the last row of row ``i``'s
trajectory: future goals are capped there, so a goal never crosses a trajectory end.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from torchrl_ebm.errors import OGBenchInputError

__all__ = [
    "GoalSampling",
    "trajectory_final_index",
    "geometric_offsets",
    "future_indices",
    "sample_goal_indices",
]


@dataclass(frozen=True)
class GoalSampling:
    """How one kind of goal (value goal or actor goal) is drawn.

    With probability ``p_current`` the goal is the current state; otherwise it is a future
    state of the same trajectory with relative probability ``p_trajectory`` and a uniformly
    random dataset state with relative probability ``p_random``. Future offsets are
    Geometric(1 - ``discount``) on {1, 2, ...} when ``geometric`` (capped at the trajectory's
    last row), else uniform over ``[t + 1, final]``.

    OGBench defaults: value goals ``(0.2, 0.5, 0.3, geometric)``, actor goals
    ``(0, 1, 0, uniform)``; HILP: ``(0, 0.625, 0.375, geometric)``.
    """

    p_current: float = 0.0
    p_trajectory: float = 1.0
    p_random: float = 0.0
    geometric: bool = True
    discount: float = 0.99

    def __post_init__(self):
        ps = {"p_current": self.p_current, "p_trajectory": self.p_trajectory, "p_random": self.p_random}
        for name, p in ps.items():
            if not (isinstance(p, (int, float)) and 0.0 <= p <= 1.0):
                raise OGBenchInputError(f"goal sampling {name} must be in [0, 1], got {p!r}")
        if not math.isclose(sum(ps.values()), 1.0, abs_tol=1e-6):
            raise OGBenchInputError(f"goal sampling probabilities must sum to 1, got {ps} (sum {sum(ps.values())})")
        if self.geometric and not (0.0 < self.discount < 1.0):
            raise OGBenchInputError(f"goal sampling discount must be in (0, 1), got {self.discount!r}")


def trajectory_final_index(end_of_trajectory: torch.Tensor) -> torch.Tensor:
    """``[N]`` bool (True on each trajectory's last row) -> ``[N]`` long, the last row of each row's trajectory.

    Rows after the final ``True`` (an unfinished trajectory) map to ``N - 1``.
    """
    end = end_of_trajectory.reshape(-1).bool()
    n = end.shape[0]
    ends = torch.nonzero(end).squeeze(-1)
    if ends.numel() == 0 or ends[-1] != n - 1:
        ends = torch.cat([ends, torch.tensor([n - 1], dtype=ends.dtype)])
    position = torch.searchsorted(ends, torch.arange(n), right=False)
    return ends[position]


def geometric_offsets(n: int, discount: float, *, generator: torch.Generator | None = None, device=None) -> torch.Tensor:
    """``n`` draws of Geometric(1 - discount) on {1, 2, ...} (mean ``1 / (1 - discount)``)."""
    u = torch.rand(n, generator=generator, device=device, dtype=torch.float64)
    # Inverse CDF: P(K <= k) = 1 - discount**k  =>  K = ceil(log(1 - u) / log(discount)).
    k = torch.ceil(torch.log1p(-u) / math.log(discount))
    return k.clamp_min(1).long()


def future_indices(
    index: torch.Tensor,
    final_index: torch.Tensor,
    *,
    geometric: bool,
    discount: float = 0.99,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """A future row of the same trajectory for each ``index`` (OGBench's trajectory goal).

    Geometric: ``min(index + K, final)``, K ~ Geometric(1 - discount). Uniform:
    ``round(min(index + 1, final) * d + final * (1 - d))``, d ~ U[0, 1).
    ``index`` and ``final_index`` are ``[B]`` long with ``final_index >= index``.
    """
    if geometric:
        offsets = geometric_offsets(index.shape[0], discount, generator=generator, device=index.device)
        return torch.minimum(index + offsets, final_index)
    d = torch.rand(index.shape[0], generator=generator, device=index.device, dtype=torch.float64)
    low = torch.minimum(index + 1, final_index).double()
    return torch.round(low * d + final_index.double() * (1 - d)).long()


def sample_goal_indices(
    index: torch.Tensor,
    final_index: torch.Tensor,
    num_rows: int,
    spec: GoalSampling,
    *,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Goal rows for source rows ``index`` ([B] long) following ``spec`` (OGBench semantics).

    A trajectory goal is chosen with probability ``p_trajectory / (1 - p_current)``, else a
    random goal; then the current state overrides with probability ``p_current``.
    """
    b, device = index.shape[0], index.device
    random_goal = torch.randint(num_rows, (b,), generator=generator, device=device)
    if spec.p_trajectory > 0:
        traj_goal = future_indices(index, final_index, geometric=spec.geometric, discount=spec.discount,
                                   generator=generator)
    else:
        traj_goal = random_goal
    p_not_current = 1.0 - spec.p_current
    p_traj = spec.p_trajectory / p_not_current if p_not_current > 1e-6 else 1.0
    pick_traj = torch.rand(b, generator=generator, device=device) < p_traj
    goal = torch.where(pick_traj, traj_goal, random_goal)
    if spec.p_current > 0:
        pick_current = torch.rand(b, generator=generator, device=device) < spec.p_current
        goal = torch.where(pick_current, index, goal)
    return goal
