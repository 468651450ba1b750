"""Value-guided goal/target relabelling in latent space, for datasets whose trajectories never join far goals."""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey

__all__ = ["ValueGuidedRelabel", "value_guided_subgoal"]


def value_guided_subgoal(
    z_start: torch.Tensor,
    z_goal: torch.Tensor,
    candidates: torch.Tensor,
    *,
    radius: float,
    num_knns: int = 50,
    max_recursions: int = 6,
    start_distances: torch.Tensor | None = None,
) -> torch.Tensor:
    """The subgoal latent within ``radius`` of ``z_start`` on the way to ``z_goal``.

    HILP-Plan's minimax midpoint (mean of the ``num_knns`` candidates minimising
    ``max(||w - z_start||, ||w - z_goal||)``), applied recursively to the current subgoal until it
    lies within ``radius`` of ``z_start`` (per row; at most ``max_recursions`` times). A goal
    already within ``radius`` is its own subgoal. With the Hilbert latent distance = temporal
    distance, the result is a state about ``radius`` steps along a shortest path that exists in
    the data, possibly through other trajectories.

    Shapes: ``z_start``, ``z_goal`` ``[B, d]``; ``candidates`` ``[N, d]``; returns ``[B, d]``.
    ``start_distances`` (``[B, N]``, optional) is ``cdist(z_start, candidates)`` if already computed.
    """
    if radius <= 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    k = min(int(num_knns), candidates.shape[0])
    subgoal = z_goal.clone()
    active = ((subgoal - z_start).norm(dim=-1) > radius).nonzero().squeeze(-1)  # rows still too far
    d_start = torch.cdist(z_start[active], candidates) if start_distances is None else start_distances[active]
    for _ in range(int(max_recursions)):
        if active.numel() == 0:
            break
        # only the rows not yet within the radius are recomputed (the others keep their subgoal)
        score = torch.maximum(d_start, torch.cdist(subgoal[active], candidates))
        midpoint = candidates[score.topk(k, dim=-1, largest=False, sorted=False).indices].mean(-2)
        subgoal[active] = midpoint
        far = (midpoint - z_start[active]).norm(dim=-1) > radius
        active, d_start = active[far], d_start[far]
    return subgoal


class ValueGuidedRelabel(TensorDictModuleBase):
    """Replaces a fraction of a latent batch's goals by random dataset goals with value-guided targets.

    The energy-shaping loss needs, for each row, a target that is consistent with the goal: the
    latent a short way along a path to it. Same-trajectory goals give that for free, but on
    ``stitch`` datasets (short trajectories) no trajectory joins the far start-goal pairs of the
    evaluation tasks. For a random ``p_random`` fraction of the rows this module sets
    ``goal_latent`` to a random candidate latent (a uniformly drawn dataset state, OGBench's "random
    goal") and ``target_latent`` to :func:`value_guided_subgoal` of ``(latent, goal_latent)``,
    using the frozen Hilbert distance as the temporal distance. The other rows are left as sampled.
    This departs from the paper's same-trajectory targets on purpose (docs/ebm.md).

    Args:
        candidate_latents: ``[N, d]`` latents of uniformly drawn dataset states.

    Keyword Args:
        p_random: fraction of rows relabelled (each row independently).
        radius: latent radius of the targets (e.g. the median latent distance of the k-step pairs).
        num_knns: as for :func:`value_guided_subgoal`.
        max_recursions: as for :func:`value_guided_subgoal`.
        generator: optional ``torch.Generator`` for the row mask and the random goals.

    Reads ``latent``, ``goal_latent``, ``target_latent``; writes ``goal_latent``, ``target_latent``
    and ``relabelled`` (bool ``[B]``).
    """

    def __init__(
        self,
        candidate_latents: torch.Tensor,
        *,
        p_random: float = 0.5,
        radius: float,
        num_knns: int = 50,
        max_recursions: int = 6,
        latent_key: NestedKey = "latent",
        goal_key: NestedKey = "goal_latent",
        target_key: NestedKey = "target_latent",
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        if candidate_latents.ndim != 2 or candidate_latents.shape[0] == 0:
            raise ValueError(f"candidate_latents must be a non-empty [N, d] tensor, got {tuple(candidate_latents.shape)}")
        if not 0.0 <= p_random <= 1.0:
            raise ValueError(f"p_random must be in [0, 1], got {p_random}")
        if radius <= 0:
            raise ValueError(f"radius must be > 0, got {radius}")
        # not persistent: the candidates are training data, drawn anew by whoever builds this module
        self.register_buffer("candidates", candidate_latents.detach(), persistent=False)
        self.p_random, self.radius = float(p_random), float(radius)
        self.num_knns, self.max_recursions = int(num_knns), int(max_recursions)
        self.latent_key, self.goal_key, self.target_key = latent_key, goal_key, target_key
        self.in_keys = [latent_key, goal_key, target_key]
        self.out_keys = [goal_key, target_key, "relabelled"]
        self.generator = generator

    @torch.no_grad()
    def forward(self, td: TensorDictBase) -> TensorDictBase:
        z = td.get(self.latent_key)
        batch = z.shape[0]
        gen_device = self.generator.device if self.generator is not None else z.device
        mask = (torch.rand(batch, generator=self.generator, device=gen_device) < self.p_random).to(z.device)
        td.set("relabelled", mask)
        rows = mask.nonzero().squeeze(-1)
        if rows.numel() == 0:
            return td
        z_start = z[rows]
        goals = self.candidates[torch.randint(self.candidates.shape[0], (rows.numel(),), generator=self.generator,
                                              device=gen_device).to(self.candidates.device)]
        targets = value_guided_subgoal(z_start, goals, self.candidates, radius=self.radius, num_knns=self.num_knns,
                                       max_recursions=self.max_recursions)
        goal_latent, target_latent = td.get(self.goal_key).clone(), td.get(self.target_key).clone()
        goal_latent[rows], target_latent[rows] = goals.to(goal_latent.dtype), targets.to(target_latent.dtype)
        td.set(self.goal_key, goal_latent)
        td.set(self.target_key, target_latent)
        return td
