"""OGBench navigation tasks as TorchRL environments.

``make_ogbench_env`` returns a ``TransformedEnv(GymWrapper(...))`` whose tensordicts carry,
besides the float32 ``observation``:

- ``goal``: the evaluation task's goal observation (OGBench's ``info["goal"]`` at reset),
  repeated at every step so a goal-conditioned policy can read it;
- ``("next", "success")``: OGBench's ``info["success"]`` after the step (``[1]`` bool);
- ``task_id``: the evaluation task (1..5, 0 for a custom start/goal);
- ``step_count`` from :class:`~torchrl.envs.StepCounter`.

Each env is bound to one evaluation task (or a custom start/goal), also across the automatic
resets of a rollout; ``env.reset(options={"task_id": k})`` still overrides it for one episode.
"""
from __future__ import annotations

from collections.abc import Sequence
from functools import partial

import gymnasium
import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Composite, Unbounded, UnboundedDiscrete
from torchrl.envs import DoubleToFloat, EnvCreator, ParallelEnv, SerialEnv, StepCounter, TransformedEnv
from torchrl.envs.gym_like import BaseInfoDictReader
from torchrl.envs.libs.gym import GymWrapper, set_gym_backend

import ogbench  # noqa: F401  (registers the locomaze envs)

from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.tasks import OGBenchTask, get_task

__all__ = ["make_ogbench_env", "make_task_batch_env", "OGBenchInfoReader", "TaskResetWrapper", "NUM_EVAL_TASKS"]

NUM_EVAL_TASKS = 5


class TaskResetWrapper(gymnasium.Wrapper):
    """Resets an OGBench maze env into a fixed evaluation task (or custom start/goal cells).

    OGBench draws the start/goal position noise from NumPy's *global* RNG; this wrapper
    draws it from a generator seeded by ``reset(seed=...)`` (the global state is saved and
    restored around the call), so seeded envs are reproducible, also in worker processes.
    """

    def __init__(self, env: gymnasium.Env, task_id: int | None = None, init_ij=None, goal_ij=None):
        super().__init__(env)
        num_tasks = env.unwrapped.num_tasks
        if (init_ij is None) != (goal_ij is None):
            raise OGBenchInputError("a custom task needs both init_ij and goal_ij")
        if init_ij is not None:
            maze_map = env.unwrapped.maze_map
            for name, ij in (("init_ij", init_ij), ("goal_ij", goal_ij)):
                i, j = ij
                if not (0 <= i < maze_map.shape[0] and 0 <= j < maze_map.shape[1]) or maze_map[i, j] != 0:
                    raise OGBenchInputError(f"{name}={tuple(ij)} is not a free cell of this maze")
            self._options = {"task_info": {"init_ij": tuple(init_ij), "goal_ij": tuple(goal_ij)}}
            self.task_id = 0
        else:
            task_id = 1 if task_id is None else int(task_id)
            if not 1 <= task_id <= num_tasks:
                raise OGBenchInputError(f"task_id must be in 1..{num_tasks}, got {task_id}")
            self._options = {"task_id": task_id}
            self.task_id = task_id
        self._noise_rng = np.random.default_rng()

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._noise_rng = np.random.default_rng(seed)
            self.env.action_space.seed(int(seed))
        options = dict(self._options if not options else options)
        options.setdefault("render_goal", False)
        state = np.random.get_state()
        np.random.seed(int(self._noise_rng.integers(2**32 - 1)))
        try:
            ob, info = self.env.reset(seed=seed, options=options)
        finally:
            np.random.set_state(state)
        info["task_id"] = options.get("task_id", 0)
        return ob, info


class OGBenchInfoReader(BaseInfoDictReader):
    """Reads ``goal`` (kept from the reset info), ``success`` and ``task_id`` into the tensordict."""

    def __init__(self, observation_dim: int):
        self._goal = torch.zeros(observation_dim)
        self._task_id = torch.zeros(1, dtype=torch.int64)
        self._spec = Composite(
            goal=Unbounded(shape=(observation_dim,), dtype=torch.float32),
            success=Binary(n=1, shape=(1,), dtype=torch.bool),
            task_id=UnboundedDiscrete(shape=(1,), dtype=torch.int64),
        )

    def __call__(self, info_dict: dict, tensordict: TensorDictBase) -> TensorDictBase:
        if "goal" in info_dict:  # reset
            self._goal = torch.as_tensor(np.asarray(info_dict["goal"]), dtype=torch.float32)
            self._task_id = torch.tensor([int(info_dict.get("task_id", 0))], dtype=torch.int64)
        tensordict.set("goal", self._goal.clone())
        tensordict.set("task_id", self._task_id.clone())
        tensordict.set("success", torch.tensor([bool(info_dict.get("success", 0.0))]))
        return tensordict

    @property
    def info_spec(self) -> Composite:
        return self._spec


def make_ogbench_env(
    task: OGBenchTask | str,
    *,
    task_id: int | None = 1,
    init_ij: Sequence[int] | None = None,
    goal_ij: Sequence[int] | None = None,
    max_episode_steps: int | None = None,
    seed: int | None = None,
    device: str | torch.device = "cpu",
) -> TransformedEnv:
    """A TorchRL env for one OGBench evaluation task.

    Args:
        task: task name (``"pointmaze-medium-navigate"``) or :class:`OGBenchTask`; the
            dataset type is irrelevant to the env.

    Keyword Args:
        task_id: evaluation task 1..5 (ignored when ``init_ij``/``goal_ij`` are given).
        init_ij: a custom start cell instead.
        goal_ij: a custom goal cell instead.
        max_episode_steps: episode length (default: the task's 1000).
        seed: seeds the env (start/goal noise included).
        device: device of the output tensordicts.

    Examples:
        >>> env = make_ogbench_env("pointmaze-medium-navigate", task_id=2, seed=0)
        >>> td = env.reset()
        >>> td["goal"].shape, td["observation"].dtype
        (torch.Size([2]), torch.float32)
    """
    task = get_task(task)
    steps = task.eval_episode_length if max_episode_steps is None else int(max_episode_steps)
    if steps < 1:
        raise OGBenchInputError(f"max_episode_steps must be >= 1, got {steps}")
    gym_env = task.make_gym_env(max_episode_steps=steps)
    gym_env = TaskResetWrapper(gym_env, task_id=task_id, init_ij=init_ij, goal_ij=goal_ij)
    with set_gym_backend("gymnasium"):
        base = GymWrapper(gym_env, device=device)
    base.set_info_dict_reader(OGBenchInfoReader(task.observation_dim))
    env = TransformedEnv(base, DoubleToFloat(in_keys=["observation"]))
    env.append_transform(StepCounter())
    if seed is not None:
        env.set_seed(int(seed))
    return env


def make_task_batch_env(
    task: OGBenchTask | str,
    task_ids: Sequence[int] = tuple(range(1, NUM_EVAL_TASKS + 1)),
    *,
    parallel: bool = False,
    seed: int | None = None,
    **env_kwargs,
) -> SerialEnv | ParallelEnv:
    """A batched env with one worker per entry of ``task_ids`` (repeat ids for more episodes).

    Worker ``w`` is bound to task ``task_ids[w]`` and seeded ``seed + w``.
    """
    task = get_task(task)
    if len(task_ids) == 0:
        raise OGBenchInputError("task_ids must not be empty")
    fns = [
        EnvCreator(partial(make_ogbench_env, task, task_id=int(k), seed=None if seed is None else seed + w,
                           **env_kwargs))
        for w, k in enumerate(task_ids)
    ]
    cls = ParallelEnv if parallel else SerialEnv
    return cls(len(fns), fns)
