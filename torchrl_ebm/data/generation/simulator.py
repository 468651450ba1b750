"""A locomaze simulator for data collection: OGBench's env, stepped without wrapper overhead.

The physics is OGBench's own (the same MuJoCo model, built by ``ogbench.locomaze``); what is
skipped is the gymnasium wrapper stack, the info dicts and the per-step BFS. For the point
agent the kinematic step of ``PointEnv.step`` is inlined (``qpos += 0.2 a``, ``qvel = 0``,
``mj_step`` x frame_skip); other agents use their locomotion class's ``step`` unchanged, and
gymnasium-robotics mazes (:class:`~torchrl_ebm.envs.gymnasium_robotics.GymRoboticsMazeEnv`) their
own physics step.
"""
from __future__ import annotations

import mujoco
import numpy as np
from gymnasium.envs.mujoco import MujocoEnv

import ogbench  # noqa: F401  (registers the locomaze envs)

from torchrl_ebm.tasks import OGBenchTask, get_task

__all__ = ["LocomazeSimulator"]


class LocomazeSimulator:
    """OGBench's collection env (``terminate_at_goal=False``) with a fast reset/step API.

    Args:
        task: an :class:`~torchrl_ebm.tasks.OGBenchTask` or its name.

    Attributes:
        model, data: the MuJoCo model and data (``data.qpos[:2]`` is the agent's xy).
    """

    def __init__(self, task: OGBenchTask | str):
        self.task = get_task(task)
        self._env = self.task.make_gym_env(terminate_at_goal=False)
        self.base = self._env.unwrapped
        self.model = self.base.model
        self.data = self.base.data
        self.frame_skip = int(self.base.frame_skip)
        self._gym_robotics = self.task.source == "gymnasium-robotics"
        # The locomotion class (PointEnv / AntEnv) sits right under MazeEnv in the MRO.
        self._loco_step = type(self.base).physics_step if self._gym_robotics else type(self.base).__mro__[1].step
        self._is_point = self.task.agent == "point" and not self._gym_robotics

    def reset(self, init_xy, goal_xy, seed: int) -> np.ndarray:
        """Reset as OGBench's ``MazeEnv.reset`` leaves the state, at given (noisy) xy's.

        ``MujocoEnv.reset(seed)`` re-seeds the env RNG and applies the locomotion class's
        reset noise (``reset_model``); then the goal marker and the agent's xy are set.
        """
        if self._gym_robotics:
            self.base.reset_physics(seed=int(seed))
        else:
            MujocoEnv.reset(self.base, seed=int(seed))
        self.base.set_goal(goal_xy=np.asarray(goal_xy, dtype=np.float64))
        self.base.set_xy(np.asarray(init_xy, dtype=np.float64))
        return self.observation()

    def observation(self) -> np.ndarray:
        return self.base.get_ob()

    @property
    def xy(self) -> np.ndarray:
        return self.data.qpos[:2]

    def step(self, action: np.ndarray) -> None:
        """Advance one env step (``frame_skip`` MuJoCo steps) with ``action`` in [-1, 1]."""
        if self._is_point:
            qpos = self.data.qpos
            qpos[0] += 0.2 * action[0]
            qpos[1] += 0.2 * action[1]
            self.data.qvel[:] = 0.0
            mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        else:
            self._loco_step(self.base, action)

    def close(self) -> None:
        self._env.close()
