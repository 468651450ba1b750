"""A replay buffer that relabels goals at sample time, the way OGBench and HILP do."""
from __future__ import annotations

import contextlib
import inspect

import torch
from tensordict.utils import NestedKey
from tensordict import TensorDictBase
from torchrl.data.replay_buffers import Storage, TensorDictReplayBuffer
from torchrl.envs import Transform

from torchrl_ebm.data.goal_sampling import GoalSampling, sample_goal_indices, trajectory_final_index
from torchrl_ebm.errors import OGBenchInputError

__all__ = ["GoalConditionedReplayBuffer", "GoalRelabel", "OGBENCH_VALUE_GOALS", "OGBENCH_ACTOR_GOALS", "HILP_VALUE_GOALS"]

OGBENCH_VALUE_GOALS = GoalSampling(p_current=0.2, p_trajectory=0.5, p_random=0.3, geometric=True)
OGBENCH_ACTOR_GOALS = GoalSampling(p_current=0.0, p_trajectory=1.0, p_random=0.0, geometric=False)
HILP_VALUE_GOALS = GoalSampling(p_current=0.0, p_trajectory=0.625, p_random=0.375, geometric=True)


class GoalRelabel(Transform):
    """Attaches goals to sampled TED rows that carry their storage ``index`` (what
    :meth:`torchrl.data.TensorDictReplayBuffer.sample` returns); :class:`GoalConditionedReplayBuffer`
    builds and applies it, with the same keyword arguments.

    Args:
        storage: the buffer's storage (trajectories in contiguous rows); goal, actor-goal and target
            observations are read from it by row, and the end-of-trajectory column once, in chunks
            of ``chunk_rows`` rows (memory stays bounded on multi-million-row datasets).
    """

    def __init__(
        self,
        storage: Storage,
        *,
        value_goals: GoalSampling = OGBENCH_VALUE_GOALS,
        actor_goals: GoalSampling | None = OGBENCH_ACTOR_GOALS,
        reward_at_goal: float = 0.0,
        reward_elsewhere: float = -1.0,
        observation_key: NestedKey = "observation",
        goal_key: NestedKey = "goal",
        actor_goal_key: NestedKey = "actor_goal",
        end_key: NestedKey = ("next", "done"),
        target_offset: int | None = None,
        cap_target_at_goal: bool = True,
        target_key: NestedKey = "target_observation",
        subgoal_offset: int | None = None,
        subgoal_key: NestedKey = "low_actor_goal",
        subgoal_target_key: NestedKey = "high_actor_target",
        generator: torch.Generator | None = None,
        index_key: NestedKey = "index",
        chunk_rows: int = 1 << 18,
    ):
        super().__init__(in_keys=[index_key], out_keys=[goal_key])
        if value_goals is None:
            raise OGBenchInputError("value_goals must be a GoalSampling (the value goal is always drawn)")
        if target_offset is not None and int(target_offset) < 1:
            raise OGBenchInputError(f"target_offset must be >= 1, got {target_offset}")
        self.storage = storage
        self.target_offset = None if target_offset is None else int(target_offset)
        if subgoal_offset is not None and (int(subgoal_offset) < 1 or actor_goals is None):
            raise OGBenchInputError(f"subgoal_offset must be >= 1 and needs actor_goals, got {subgoal_offset}")
        self.cap_target_at_goal = bool(cap_target_at_goal)
        self.subgoal_offset = None if subgoal_offset is None else int(subgoal_offset)
        self.subgoal_key, self.subgoal_target_key = subgoal_key, subgoal_target_key
        self.value_goals, self.actor_goals = value_goals, actor_goals
        self.reward_at_goal, self.reward_elsewhere = float(reward_at_goal), float(reward_elsewhere)
        self.observation_key, self.goal_key, self.actor_goal_key = observation_key, goal_key, actor_goal_key
        self.end_key, self.target_key, self.index_key = end_key, target_key, index_key
        self.generator = generator
        self.chunk_rows = int(chunk_rows)
        self._final_index_cache: tuple[int, torch.Tensor] | None = None

    def final_index(self) -> torch.Tensor:
        """``[N]`` long: the last row of each row's trajectory (cached per storage length)."""
        n = len(self.storage)
        if self._final_index_cache is None or self._final_index_cache[0] != n:
            ends = [self.storage[a:min(a + self.chunk_rows, n)].get(self.end_key) for a in range(0, n, self.chunk_rows)]
            end = torch.cat([e.reshape(e.shape[0], -1)[:, 0] for e in ends]) if ends else torch.zeros(0, dtype=torch.bool)
            self._final_index_cache = (n, trajectory_final_index(end.cpu()))
        return self._final_index_cache[1]

    def target_rows(self, index: torch.Tensor, final: torch.Tensor, goal_index: torch.Tensor) -> torch.Tensor:
        """Rows whose *next* observation is ``s_{t + k}``, capped at the trajectory end and (when
        ``cap_target_at_goal``) at a future goal of the same trajectory, so the target never lies
        beyond the goal."""
        row = torch.minimum(index + self.target_offset - 1, final)
        if self.cap_target_at_goal:
            ahead = (goal_index > index) & (goal_index <= final)
            row = torch.where(ahead, torch.minimum(row, goal_index - 1), row)
        return row

    def subgoal_rows(self, index: torch.Tensor, final: torch.Tensor,
                     actor_index: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """HIQL's (OGBench ``HGCDataset``) rows whose *observation* is the low-level goal
        ``s_{min(t+k, f)}`` and the high-level target ``s_{min(t+k, g)}`` (``g`` the actor goal when it
        lies at or after ``t`` in the same trajectory, else ``f``), ``f`` the trajectory's last source
        row: a trajectory's final state ``s_T`` is never a goal, as in OGBench."""
        low = torch.minimum(index + self.subgoal_offset, final)
        same = (actor_index >= index) & (actor_index <= final)
        return low, torch.where(same, torch.minimum(low, actor_index), low)

    def forward(self, data: TensorDictBase) -> TensorDictBase:
        index = data.get(self.index_key).reshape(-1).cpu()
        final = self.final_index()[index]
        n = len(self.storage)
        goal_index = sample_goal_indices(index, final, n, self.value_goals, generator=self.generator)
        actor_index = None
        if self.actor_goals is not None:
            actor_index = sample_goal_indices(index, final, n, self.actor_goals, generator=self.generator)
        target_row = self.target_rows(index, final, goal_index) if self.target_offset is not None else None
        low_row = high_row = None
        if self.subgoal_offset is not None:
            low_row, high_row = self.subgoal_rows(index, final, actor_index)
        # one read of every row needed (value goals, actor goals, targets, subgoals)
        parts = [goal_index] + [r for r in (actor_index, target_row, low_row, high_row) if r is not None]
        rows = self.storage[torch.cat(parts)]
        b = index.shape[0]
        device = data.device
        goal = rows[:b].get(self.observation_key)
        with data.unlock_() if data.is_locked else contextlib.nullcontext():
            self._relabel(data, index, goal_index, goal, device)
            offset = b
            if actor_index is not None:
                data.set(self.actor_goal_key, _to(rows[offset:offset + b].get(self.observation_key), device))
                data.set("actor_goal_index", _to(actor_index, device))
                offset += b
            if target_row is not None:
                data.set(self.target_key, _to(rows[offset:offset + b].get(_next(self.observation_key)), device))
                data.set("target_index", _to(target_row, device))
                offset += b
            if low_row is not None:
                data.set(self.subgoal_key, _to(rows[offset:offset + b].get(self.observation_key), device))
                data.set(self.subgoal_target_key, _to(rows[offset + b:offset + 2 * b].get(self.observation_key), device))
        return data

    def _relabel(self, data, index, goal_index, goal, device) -> None:
        device = device if device is not None else goal.device
        success = (goal_index == index).to(device).unsqueeze(-1)
        reward = torch.where(
            success,
            torch.tensor(self.reward_at_goal, device=device),
            torch.tensor(self.reward_elsewhere, device=device),
        ).float()
        truncated = data.get(("next", "truncated"), None)
        done = success if truncated is None else success | truncated.bool()
        goal = goal.to(device)
        data.set(self.goal_key, goal)
        data.set(_next(self.goal_key), goal)
        data.set("goal_index", goal_index.to(device))
        data.set(("next", "reward"), reward)
        data.set(("next", "terminated"), success)
        data.set(("next", "done"), done)


def _next(key: NestedKey) -> tuple:
    return ("next", *key) if isinstance(key, tuple) else ("next", key)


def _to(tensor: torch.Tensor, device) -> torch.Tensor:
    return tensor if device is None else tensor.to(device)


class GoalConditionedReplayBuffer(TensorDictReplayBuffer):
    """Samples TED transitions and attaches independently drawn value and actor goals.

    For each sampled row ``i`` (source index from the buffer's sampler), a value-goal row
    ``g`` and an actor-goal row are drawn with :func:`sample_goal_indices` (never crossing
    the end of ``i``'s trajectory). The batch gains:

    - ``goal`` and ``("next", "goal")``: the value goal's observation ``[B, ob_dim]``
      (the ``next`` copy lets TorchRL value estimators bootstrap ``V(s', g)``);
    - ``actor_goal``: the actor goal's observation (if ``actor_goals`` is given);
    - ``goal_index``, ``actor_goal_index``: the goal rows ``[B]``;
    - ``("next", "reward")`` ``[B, 1]``: ``reward_at_goal`` if ``g == i`` else ``reward_elsewhere``
      (OGBench's ``gc_negative``: 0 / -1);
    - ``("next", "terminated") = (g == i)`` and ``("next", "done") = terminated | truncated``,
      so bootstrapping stops exactly at the goal.

    The relabelling is a transform, :class:`GoalRelabel`, applied in :meth:`sample` to what
    :class:`~torchrl.data.TensorDictReplayBuffer` returns (its public ``index`` key says where each
    row came from) and followed by the ``transform`` given here, which therefore sees the goals. It
    cannot be one of the buffer's own transforms, nor a sampler: torchrl runs a buffer's
    transforms before it attaches the sampled indices (they see rows, not where they came from),
    and samplers choose indices without seeing data. Goal, actor-goal and target rows are read
    through the storage's public indexing.

    Keyword Args:
        value_goals (GoalSampling): :class:`GoalSampling` for ``goal`` (default: OGBench's value goals).
        actor_goals (GoalSampling | None): :class:`GoalSampling` for ``actor_goal``, or ``None`` to skip it
            (default: OGBench's actor goals).
        reward_at_goal (float): reward when the value goal is the sampled row (default 0).
        reward_elsewhere (float): reward otherwise (default -1).
        observation_key (NestedKey): tensordict key of the observation.
        goal_key (NestedKey): tensordict key of the value goal.
        actor_goal_key (NestedKey): tensordict key of the actor goal.
        end_key (NestedKey): the storage key that is True on each trajectory's last transition.
        target_offset (int | None): if set (k >= 1), also write ``target_observation`` = ``s_{t+k}`` of the
            same trajectory (the energy model's target) and ``target_index``.
        cap_target_at_goal (bool): cap the target at the value goal when that goal lies ahead in the
            same trajectory.
        target_key (NestedKey): key of the target observation.
        subgoal_offset (int | None): HIQL's subgoal steps k: also write ``subgoal_key`` =
            ``s_{min(t+k, f)}`` (the low-level goal) and ``subgoal_target_key`` = ``s_{min(t+k, g)}``
            (the high-level target for the actor goal ``g``), as OGBench's ``HGCDataset``
            (:meth:`subgoal_rows`).
        subgoal_key (NestedKey): key of the low-level goal.
        subgoal_target_key (NestedKey): key of the high-level target.
        generator (torch.Generator | None): a :class:`torch.Generator` for the goal draws (default: the global RNG).
        transform: applied to each batch after the goals are attached.
        **kwargs (Any): forwarded to :class:`~torchrl.data.TensorDictReplayBuffer`: ``storage``
            (a storage holding TED transitions, trajectories in contiguous rows, e.g.
            ``OGBenchExperienceReplay(...).storage``), ``sampler``, ``batch_size``,
            ``prefetch``, ...

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage
        >>> td = TensorDict({"observation": torch.arange(6.).unsqueeze(-1),
        ...     "next": {"observation": torch.arange(1., 7.).unsqueeze(-1),
        ...              "done": torch.tensor([0, 0, 1, 0, 0, 1]).bool().unsqueeze(-1)}}, [6])
        >>> rb = GoalConditionedReplayBuffer(storage=LazyTensorStorage(6), batch_size=4)
        >>> _ = rb.extend(td)
        >>> batch = rb.sample()
        >>> sorted(k for k in batch.keys() if "goal" in k)
        ['actor_goal', 'actor_goal_index', 'goal', 'goal_index']
        >>> batch["next", "reward"].shape
        torch.Size([4, 1])
    """

    def __init__(self, *, transform: Transform | None = None, **kwargs):
        storage = kwargs.get("storage")
        if storage is None:
            raise OGBenchInputError("GoalConditionedReplayBuffer needs storage=... (the TED transitions)")
        goal_args = {k: kwargs.pop(k) for k in list(kwargs) if k in _GOAL_ARGS}  # GoalRelabel's keywords
        self.relabel = GoalRelabel(storage, **goal_args)
        self.goal_transform = transform  # runs after the relabelling: it sees the goals
        super().__init__(**kwargs)

    def sample(self, batch_size: int | None = None, return_info: bool = False, **kwargs):
        """A batch of sampled rows with their goals (see the class docstring), then ``transform``."""
        data, info = super().sample(batch_size, return_info=True, **kwargs)
        data = self.relabel(data)
        if self.goal_transform is not None:
            data = self.goal_transform(data)
        return (data, info) if return_info else data

    def final_index(self) -> torch.Tensor:
        """``[N]`` long: the last row of each row's trajectory."""
        return self.relabel.final_index()

    def target_rows(self, index, final, goal_index) -> torch.Tensor:
        """See :meth:`GoalRelabel.target_rows`."""
        return self.relabel.target_rows(index, final, goal_index)


_GOAL_ARGS = frozenset(p for p, v in inspect.signature(GoalRelabel.__init__).parameters.items()
                       if v.kind is inspect.Parameter.KEYWORD_ONLY and p not in ("index_key", "chunk_rows"))
