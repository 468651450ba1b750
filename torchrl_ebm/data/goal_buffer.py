"""A replay buffer that relabels goals at sample time, the way OGBench and HILP do."""
from __future__ import annotations

import contextlib

import torch
from tensordict.utils import NestedKey
from torchrl.data.replay_buffers import TensorDictReplayBuffer

from torchrl_ebm.data.goal_sampling import GoalSampling, sample_goal_indices, trajectory_final_index
from torchrl_ebm.errors import OGBenchInputError

__all__ = ["GoalConditionedReplayBuffer", "OGBENCH_VALUE_GOALS", "OGBENCH_ACTOR_GOALS", "HILP_VALUE_GOALS"]

OGBENCH_VALUE_GOALS = GoalSampling(p_current=0.2, p_trajectory=0.5, p_random=0.3, geometric=True)
OGBENCH_ACTOR_GOALS = GoalSampling(p_current=0.0, p_trajectory=1.0, p_random=0.0, geometric=False)
HILP_VALUE_GOALS = GoalSampling(p_current=0.0, p_trajectory=0.625, p_random=0.375, geometric=True)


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

    Goals are written before the buffer's transforms run, so transforms see them.

    Keyword Args:
        value_goals: :class:`GoalSampling` for ``goal`` (default: OGBench's value goals).
        actor_goals: :class:`GoalSampling` for ``actor_goal``, or ``None`` to skip it
            (default: OGBench's actor goals).
        reward_at_goal: reward when the value goal is the sampled row (default 0).
        reward_elsewhere: reward otherwise (default -1).
        observation_key: tensordict key of the observation.
        goal_key: tensordict key of the value goal.
        actor_goal_key: tensordict key of the actor goal.
        end_key: the storage key that is True on each trajectory's last transition.
        target_offset: if set (k >= 1), also write ``target_observation`` = ``s_{t+k}`` of the
            same trajectory (the energy model's target) and ``target_index``.
        cap_target_at_goal: cap the target at the value goal when that goal lies ahead in the
            same trajectory.
        target_key: key of the target observation.
        generator: a :class:`torch.Generator` for the goal draws (default: the global RNG).
        **kwargs (Any): forwarded to :class:`~torchrl.data.TensorDictReplayBuffer`: ``storage``
            (a storage holding TED transitions, trajectories in contiguous rows, e.g.
            ``OGBenchExperienceReplay(...)._storage``), ``sampler``, ``batch_size``,
            ``transform``, ``prefetch``, ...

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

    def __init__(
        self,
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
        generator: torch.Generator | None = None,
        **kwargs,
    ):
        super().__init__(**kwargs)
        if target_offset is not None and int(target_offset) < 1:
            raise OGBenchInputError(f"target_offset must be >= 1, got {target_offset}")
        self.target_offset = None if target_offset is None else int(target_offset)
        self.cap_target_at_goal = bool(cap_target_at_goal)
        self.target_key = target_key
        self.value_goals = value_goals
        self.actor_goals = actor_goals
        self.reward_at_goal = float(reward_at_goal)
        self.reward_elsewhere = float(reward_elsewhere)
        self.observation_key = observation_key
        self.goal_key = goal_key
        self.actor_goal_key = actor_goal_key
        self.end_key = end_key
        self.generator = generator
        self._final_index_cache: tuple[int, torch.Tensor] | None = None

    @staticmethod
    def _next(key: NestedKey) -> tuple:
        return ("next", *key) if isinstance(key, tuple) else ("next", key)

    def final_index(self) -> torch.Tensor:
        """``[N]`` long: the last row of each row's trajectory (cached per storage length)."""
        n = len(self._storage)
        if self._final_index_cache is None or self._final_index_cache[0] != n:
            end = self._column(self.end_key)[:n].reshape(n, -1)[:, 0]
            self._final_index_cache = (n, trajectory_final_index(end.cpu()))
        return self._final_index_cache[1]

    def _column(self, key: NestedKey) -> torch.Tensor:
        content = getattr(self._storage, "_storage", None)
        if content is not None and hasattr(content, "get"):
            return content.get(key)
        return self._storage[: len(self._storage)].get(key)

    def _sample(self, batch_size: int):
        with self._replay_lock, self._write_lock:
            index, info = self._sampler.sample(self._storage, batch_size)
            info["index"] = index
            data = self._storage.get(index)
            index = torch.as_tensor(index).reshape(-1).cpu()
            final = self.final_index()[index]
            n = len(self._storage)
            observations = self._column(self.observation_key)
            goal_index = sample_goal_indices(index, final, n, self.value_goals, generator=self.generator)
            actor_index = None
            if self.actor_goals is not None:
                actor_index = sample_goal_indices(index, final, n, self.actor_goals, generator=self.generator)
            goal = observations[goal_index.to(observations.device)]
            actor_goal = observations[actor_index.to(observations.device)] if actor_index is not None else None
            target = target_row = None
            if self.target_offset is not None:
                target_row = self.target_rows(index, final, goal_index)
                next_observations = self._column(self._next(self.observation_key))
                target = next_observations[target_row.to(next_observations.device)]
        data = self._collate_fn(data)
        with data.unlock_() if data.is_locked else contextlib.nullcontext():
            self._relabel(data, index, goal_index, goal, actor_index, actor_goal)
            if target is not None:
                data.set(self.target_key, target)
                data.set("target_index", target_row.to(target.device))
            if self._transform is not None and len(self._transform):
                data = self._transform(data)
        return data, info

    def target_rows(self, index: torch.Tensor, final: torch.Tensor, goal_index: torch.Tensor) -> torch.Tensor:
        """Rows whose *next* observation is ``s_{t + k}``, capped at the trajectory end and (when
        ``cap_target_at_goal``) at a future goal of the same trajectory, so the target never lies
        beyond the goal."""
        row = torch.minimum(index + self.target_offset - 1, final)
        if self.cap_target_at_goal:
            ahead = (goal_index > index) & (goal_index <= final)
            row = torch.where(ahead, torch.minimum(row, goal_index - 1), row)
        return row

    def _relabel(self, data, index, goal_index, goal, actor_index, actor_goal) -> None:
        device = data.device if data.device is not None else goal.device
        success = (goal_index == index).to(device).unsqueeze(-1)
        reward = torch.where(
            success,
            torch.tensor(self.reward_at_goal, device=device),
            torch.tensor(self.reward_elsewhere, device=device),
        ).float()
        truncated = data.get(("next", "truncated"), None)
        done = success if truncated is None else success | truncated.bool()
        data.set(self.goal_key, goal)
        data.set(self._next(self.goal_key), goal)
        data.set("goal_index", goal_index.to(device))
        data.set(("next", "reward"), reward)
        data.set(("next", "terminated"), success)
        data.set(("next", "done"), done)
        if actor_goal is not None:
            data.set(self.actor_goal_key, actor_goal)
            data.set("actor_goal_index", actor_index.to(device))
