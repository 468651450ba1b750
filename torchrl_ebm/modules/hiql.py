"""HIQL's networks: the goal representation, the value on it, and the two-level policy (OGBench ``hiql.py``)."""
from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import nn
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import ProbabilisticActor

from torchrl_ebm.modules.ensemble import StackedEnsemble
from torchrl_ebm.modules.mlp import ConcatInputs, make_mlp

__all__ = ["LengthNormalize", "GoalRepresentation", "HIQLValue", "HIQLPolicy"]


class LengthNormalize(nn.Module):
    """``x / ||x|| * sqrt(dim)`` on the last dim (OGBench's ``LengthNormalize``).

    Examples:
        >>> LengthNormalize()(torch.tensor([[3.0, 4.0]]))
        tensor([[0.8485, 1.1314]])
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x / torch.linalg.vector_norm(x, dim=-1, keepdim=True) * math.sqrt(x.shape[-1])


class GoalRepresentation(nn.Module):
    """HIQL's ``phi([s, g])``: an LN-MLP to ``rep_dim``, length-normalised to ``sqrt(rep_dim)``.

    Examples:
        >>> rep = GoalRepresentation(2, 2, rep_dim=10, num_cells=(8,))
        >>> rep(torch.zeros(3, 2), torch.ones(3, 2)).norm(dim=-1)
        tensor([3.1623, 3.1623, 3.1623], grad_fn=<LinalgVectorNormBackward0>)
    """

    def __init__(self, observation_dim: int, goal_dim: int, *, rep_dim: int = 10,
                 num_cells: Sequence[int] = (512, 512, 512)):
        super().__init__()
        self.rep_dim = int(rep_dim)
        self.net = ConcatInputs(make_mlp(observation_dim + goal_dim, rep_dim, tuple(num_cells)))
        self.normalize = LengthNormalize()

    def forward(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return self.normalize(self.net(observation, goal))


class HIQLValue(TensorDictModuleBase):
    """HIQL's value ``V_k(s, g) = MLP_k([s, phi(s, g)])``, an ensemble on the leading dim.

    The goal representation ``phi`` is shared, not owned: it is held outside this module's
    parameters (the agent owns it), so a loss's target copy of this value (``V̄_k``) copies the MLPs
    only and reads the *online* ``phi``, as in OGBench (its target value shares the ``goal_rep``
    parameters). Gradients of ``V`` reach ``phi``: the representation is trained by the value loss.

    Returns a ``[E, *B]`` tensordict with ``state_value`` ``[E, *B, 1]``.

    Examples:
        >>> rep = GoalRepresentation(2, 2, rep_dim=4, num_cells=(8,))
        >>> value = HIQLValue(2, rep, num_cells=(8,))
        >>> value(TensorDict(observation=torch.zeros(5, 2), goal=torch.ones(5, 2), batch_size=[5]))["state_value"].shape
        torch.Size([2, 5, 1])
        >>> sum(p.numel() for p in value.parameters()) < sum(p.numel() for p in rep.parameters()) + 200
        True
    """

    def __init__(self, observation_dim: int, goal_rep: GoalRepresentation, *, num_cells: Sequence[int] = (512, 512, 512),
                 ensemble_size: int = 2, in_keys: Sequence[NestedKey] = ("observation", "goal"),
                 out_key: NestedKey = "state_value"):
        super().__init__()
        self.in_keys, self.out_keys = list(in_keys), [out_key]
        self._goal_rep = [goal_rep]  # a plain list: not a submodule, not in this module's parameters
        self.net = StackedEnsemble(lambda: ConcatInputs(make_mlp(observation_dim + goal_rep.rep_dim, 1,
                                                                 tuple(num_cells))), ensemble_size)

    @property
    def goal_rep(self) -> GoalRepresentation:
        return self._goal_rep[0]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs, goal = (tensordict[k] for k in self.in_keys)
        v = self.net(obs, self.goal_rep(obs, goal))
        return TensorDict({self.out_keys[0]: v}, batch_size=v.shape[:-1], device=tensordict.device)


class HIQLPolicy(TensorDictModuleBase):
    """HIQL's test-time policy: the high-level actor proposes a subgoal representation for
    ``(s, g)``, re-normalised to ``sqrt(rep_dim)`` (OGBench's ``sample_actions``), and the low-level
    actor acts towards it. Deterministic (both means, OGBench's evaluation at temperature 0) unless
    torchrl's exploration type is ``RANDOM``, which samples both.

    Reads ``observation``, ``goal``; writes ``action`` and ``subgoal_rep``.
    """

    def __init__(self, high_actor: ProbabilisticActor, low_actor: ProbabilisticActor, *,
                 observation_key: NestedKey = "observation", goal_key: NestedKey = "goal",
                 action_key: NestedKey = "action"):
        super().__init__()
        self.high_actor, self.low_actor = high_actor, low_actor
        self.observation_key, self.goal_key, self.action_key = observation_key, goal_key, action_key
        self.in_keys, self.out_keys = [observation_key, goal_key], [action_key, "subgoal_rep"]

    def _act(self, actor: ProbabilisticActor, td: TensorDict) -> torch.Tensor:
        dist = actor.get_dist(td)
        return dist.sample() if exploration_type() == ExplorationType.RANDOM else dist.mean

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs = tensordict.get(self.observation_key)
        td = TensorDict({"observation": obs, "goal": tensordict.get(self.goal_key)}, batch_size=obs.shape[:-1])
        rep = LengthNormalize()(self._act(self.high_actor, td))
        action = self._act(self.low_actor, TensorDict({"observation": obs, "goal": rep}, batch_size=obs.shape[:-1]))
        tensordict.set(self.action_key, action.clamp(-1.0, 1.0))
        tensordict.set("subgoal_rep", rep)
        return tensordict
