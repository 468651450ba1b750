"""Many OGBench evaluation episodes as one TorchRL env, stepped in one loop without per-env wrappers."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Composite, Unbounded, UnboundedDiscrete
from torchrl.envs import EnvBase

import ogbench  # noqa: F401  (registers the locomaze envs)

from torchrl_ebm.envs.ogbench_env import NUM_EVAL_TASKS, TaskResetWrapper
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.tasks import OGBenchTask, get_task

__all__ = ["OGBenchVectorEnv"]


class OGBenchVectorEnv(EnvBase):
    """``N`` OGBench maze envs, each bound to an evaluation task, as one env with ``batch_size=[N]``.

    Same episodes as :func:`~torchrl_ebm.envs.make_task_batch_env` with the same ``seed`` (row
    ``w`` seeded ``seed + w``; tested equal), but stepped by calling each MuJoCo env's own
    ``step`` in one Python loop and writing one batched tensordict, instead of one TorchRL
    wrapper, spec check and tensordict per env. Supports partial steps (``"_step"``) and partial
    resets (``"_reset"``).

    Keys: ``observation`` (float32), ``goal`` (the task's goal observation), ``task_id``,
    ``step_count``; after a step ``("next", "success")`` (OGBench's ``info["success"]``),
    ``reward``, ``terminated`` (at the goal), ``truncated`` (time limit) and ``done``.

    Args:
        task: task name or :class:`~torchrl_ebm.tasks.OGBenchTask`.
        task_ids: the evaluation task (1..5) of each row (repeat ids for more episodes; default: 1..5).

    Keyword Args:
        cells: instead of ``task_ids``, the custom ``(init_ij, goal_ij)`` maze cells of each row (e.g.
            the validation pairs, repeated for more episodes); ``task_id`` is then 0, as for
            :func:`~torchrl_ebm.envs.make_ogbench_env` with ``init_ij`` / ``goal_ij`` (same episodes
            with the same ``seed``).
        seed: row ``w`` is seeded ``seed + w``.
        max_episode_steps: time limit (default: the task's 1000).
        device: device of the output tensordicts (actions are brought back to the CPU to step).

    Examples:
        >>> env = OGBenchVectorEnv("pointmaze-medium-navigate", [1, 2, 3], seed=0)
        >>> td = env.rollout(3)
        >>> td["next", "success"].shape
        torch.Size([3, 3, 1])
    """

    def __init__(
        self,
        task: OGBenchTask | str,
        task_ids: Sequence[int] | None = None,
        *,
        cells: Sequence[tuple[Sequence[int], Sequence[int]]] | None = None,
        seed: int | None = None,
        max_episode_steps: int | None = None,
        device: str | torch.device = "cpu",
    ):
        task = get_task(task)
        if cells is not None:
            if task_ids is not None:
                raise OGBenchInputError("give either task_ids or cells, not both")
            cells = list(cells)
            for row in cells:  # the wrapper checks each cell (a free cell of this maze)
                if len(row) != 2 or row[0] is None or row[1] is None:
                    raise OGBenchInputError(f"each row of cells needs an init_ij and a goal_ij cell [i, j], got "
                                            f"{row!r} (a custom task needs both init_ij and goal_ij)")
            if not cells:
                raise OGBenchInputError("cells must not be empty")
            task_ids = [0] * len(cells)
        else:
            task_ids = list(range(1, NUM_EVAL_TASKS + 1)) if task_ids is None else [int(k) for k in task_ids]
            if not task_ids:
                raise OGBenchInputError("task_ids must not be empty")
        steps = task.eval_episode_length if max_episode_steps is None else int(max_episode_steps)
        if steps < 1:
            raise OGBenchInputError(f"max_episode_steps must be >= 1, got {steps}")
        n = len(task_ids)
        super().__init__(batch_size=torch.Size([n]), device=device)
        self.task, self.task_ids, self.max_episode_steps = task, task_ids, steps
        if cells is None:
            self._envs = [TaskResetWrapper(task.make_gym_env(), task_id=k) for k in task_ids]
        else:  # each cell checked by the wrapper (free cells of this maze); the envs built so far closed on error
            self._envs = []
            for init_ij, goal_ij in cells:
                raw = task.make_gym_env()
                try:
                    self._envs.append(TaskResetWrapper(raw, init_ij=init_ij, goal_ij=goal_ij))
                except Exception:
                    for env in [raw, *self._envs]:
                        env.close()
                    raise
        self._raw = [e.unwrapped for e in self._envs]
        obs_dim = task.observation_dim
        act_dim = int(self._raw[0].action_space.shape[0])
        self.observation_spec = Composite(
            observation=Unbounded((n, obs_dim), dtype=torch.float32),
            goal=Unbounded((n, obs_dim), dtype=torch.float32),
            task_id=UnboundedDiscrete((n, 1), dtype=torch.int64),
            step_count=UnboundedDiscrete((n, 1), dtype=torch.int64),
            success=Binary(n=1, shape=(n, 1), dtype=torch.bool),
            shape=(n,),
        )
        low, high = self._raw[0].action_space.low, self._raw[0].action_space.high
        self.action_spec = Bounded(torch.as_tensor(low, dtype=torch.float32).expand(n, act_dim),
                                   torch.as_tensor(high, dtype=torch.float32).expand(n, act_dim), (n, act_dim))
        self.reward_spec = Unbounded((n, 1), dtype=torch.float32)
        self.done_spec = Composite(
            done=Binary(1, (n, 1), dtype=torch.bool), terminated=Binary(1, (n, 1), dtype=torch.bool),
            truncated=Binary(1, (n, 1), dtype=torch.bool), shape=(n,),
        )
        self._obs = np.zeros((n, obs_dim), dtype=np.float32)
        self._goal = np.zeros((n, obs_dim), dtype=np.float32)
        self._count = np.zeros(n, dtype=np.int64)
        self._task_id = torch.tensor(task_ids, dtype=torch.int64).unsqueeze(-1)
        self._pending_seeds: list[int | None] = [None] * n
        if seed is not None:
            self.set_seed(int(seed))

    def _set_seed(self, seed: int | None):
        # as GymWrapper.set_seed: one seeded reset now, the following resets unseeded
        for w, env in enumerate(self._envs):
            env.reset(seed=None if seed is None else seed + w)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        rows = range(self.batch_size[0])
        if tensordict is not None and "_reset" in tensordict.keys():
            rows = tensordict.get("_reset").reshape(-1).nonzero().squeeze(-1).tolist()
        for w in rows:
            ob, info = self._envs[w].reset()
            self._obs[w] = ob
            self._goal[w] = info["goal"]
            self._count[w] = 0
        n = self.batch_size[0]
        return TensorDict({
            "observation": torch.from_numpy(self._obs.copy()), "goal": torch.from_numpy(self._goal.copy()),
            "task_id": self._task_id.clone(), "step_count": torch.from_numpy(self._count.copy()).unsqueeze(-1),
            "success": torch.zeros(n, 1, dtype=torch.bool),
            "done": torch.zeros(n, 1, dtype=torch.bool), "terminated": torch.zeros(n, 1, dtype=torch.bool),
            "truncated": torch.zeros(n, 1, dtype=torch.bool),
        }, self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        n = self.batch_size[0]
        actions = tensordict.get("action").detach().cpu().numpy()  # float32, as GymWrapper passes it
        active = tensordict.get("_step", None)
        rows = range(n) if active is None else active.reshape(-1).nonzero().squeeze(-1).tolist()
        reward = np.zeros(n, dtype=np.float32)
        success = np.zeros(n, dtype=bool)
        terminated = np.zeros(n, dtype=bool)
        for w in rows:
            ob, r, term, _, info = self._raw[w].step(actions[w])
            self._obs[w] = ob
            reward[w], terminated[w], success[w] = r, term, bool(info["success"])
            self._count[w] += 1
        truncated = self._count >= self.max_episode_steps  # as gymnasium's TimeLimit
        if active is not None:
            truncated &= active.reshape(-1).cpu().numpy()
        return TensorDict({
            "observation": torch.from_numpy(self._obs.copy()), "goal": torch.from_numpy(self._goal.copy()),
            "task_id": self._task_id.clone(), "step_count": torch.from_numpy(self._count.copy()).unsqueeze(-1),
            "success": torch.from_numpy(success).unsqueeze(-1),
            "reward": torch.from_numpy(reward).unsqueeze(-1),
            "terminated": torch.from_numpy(terminated).unsqueeze(-1),
            "truncated": torch.from_numpy(truncated).unsqueeze(-1),
            "done": torch.from_numpy(terminated | truncated).unsqueeze(-1),
        }, self.batch_size, device=self.device)

    def close(self, *, raise_if_closed: bool = True):
        for env in getattr(self, "_envs", []):
            env.close()
        self._envs, self._raw = [], []
        super().close(raise_if_closed=raise_if_closed)
