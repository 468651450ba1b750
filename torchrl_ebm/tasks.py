"""OGBench navigation tasks: names and the facts every layer needs about them.

A task name is ``<agent>maze-<maze>-<dataset_type>`` (optionally with OGBench's ``-v0``
suffix), e.g. ``pointmaze-medium-navigate``. The numbers below are OGBench's dataset
collection settings (``data_gen_scripts/commands.sh``) and environment constants
(``ogbench/locomaze``).
"""
from __future__ import annotations

import contextlib
import os
import tempfile
import threading
from dataclasses import dataclass
from functools import lru_cache

from torchrl_ebm.errors import OGBenchInputError

__all__ = ["OGBenchTask", "GymRoboticsTask", "get_task", "list_tasks", "turned_over", "AGENTS", "MAZES", "DATASET_TYPES"]

AGENTS = ("point", "ant")
MAZES = ("medium", "large", "giant")
DATASET_TYPES = ("navigate", "stitch", "explore")

_OBSERVATION_DIM = {"point": 2, "ant": 29}
_ACTION_DIM = {"point": 2, "ant": 8}
_GOAL_TOLERANCE = {"point": 1.0, "ant": 0.5}
_DEFAULT_NOISE = {"point": 0.5, "ant": 0.2}
# OGBench ships explore datasets for antmaze-{medium,large} only; the others are
# generated with the same settings but are not official OGBench datasets.
_OFFICIAL_EXPLORE = {("ant", "medium"), ("ant", "large")}


@dataclass(frozen=True)
class OGBenchTask:
    """One OGBench navigation dataset + its evaluation environment.

    Attributes:
        agent: ``"point"`` or ``"ant"``.
        maze: ``"medium"``, ``"large"`` or ``"giant"``.
        dataset_type: ``"navigate"``, ``"stitch"`` or ``"explore"``.
    """

    agent: str
    maze: str
    dataset_type: str

    @property
    def name(self) -> str:
        """Our name, e.g. ``pointmaze-medium-navigate``."""
        return f"{self.agent}maze-{self.maze}-{self.dataset_type}"

    @property
    def dataset_id(self) -> str:
        """OGBench's dataset name (file stem), e.g. ``pointmaze-medium-navigate-v0``."""
        return f"{self.name}-v0"

    @property
    def env_id(self) -> str:
        """The gymnasium id of the evaluation env, e.g. ``pointmaze-medium-v0``."""
        return f"{self.agent}maze-{self.maze}-v0"

    @property
    def observation_dim(self) -> int:
        return _OBSERVATION_DIM[self.agent]

    @property
    def action_dim(self) -> int:
        return _ACTION_DIM[self.agent]

    @property
    def goal_tolerance(self) -> float:
        """Success radius (xy distance) of the env."""
        return _GOAL_TOLERANCE[self.agent]

    @property
    def eval_episode_length(self) -> int:
        """``max_episode_steps`` of the evaluation env (1000 for all locomaze tasks)."""
        return 1000

    @property
    def num_episodes(self) -> int:
        """Training episodes in the dataset (the ``-val`` split has a tenth of this)."""
        if self.dataset_type == "stitch":
            return 5000
        if self.dataset_type == "explore":
            return 10000
        return 500 if self.maze == "giant" else 1000

    @property
    def episode_length(self) -> int:
        """Transitions per episode (each episode stores ``episode_length + 1`` observations)."""
        if self.dataset_type == "stitch":
            return 200
        if self.dataset_type == "explore":
            return 500
        return 2000 if self.maze == "giant" else 1000

    @property
    def action_noise(self) -> float:
        """Std of the Gaussian noise added to the collecting policy's actions."""
        return 1.0 if self.dataset_type == "explore" else _DEFAULT_NOISE[self.agent]

    @property
    def official(self) -> bool:
        """Whether OGBench publishes this dataset (else: same procedure, our extension)."""
        if self.dataset_type == "explore":
            return (self.agent, self.maze) in _OFFICIAL_EXPLORE
        return True

    @property
    def source(self) -> str:
        """Where the evaluation env comes from: ``"ogbench"`` or ``"gymnasium-robotics"``."""
        return "ogbench"

    @property
    def settings_name(self) -> str:
        """The OGBench task whose per-task settings apply (itself; for a gymnasium-robotics maze the
        OGBench task with the same map and dataset type)."""
        return f"{self.agent}maze-{self.maze}-{self.dataset_type}"

    def make_gym_env(self, **kwargs):
        """``gymnasium.make`` of the evaluation env (``kwargs``: e.g. ``max_episode_steps``,
        ``terminate_at_goal``); ``env.unwrapped`` has OGBench's ``MazeEnv`` interface."""
        import gymnasium

        import ogbench  # noqa: F401  (registers the locomaze envs)

        with _maze_xml_files_removed():
            return gymnasium.make(self.env_id, **kwargs)

    def layout(self):
        """The :class:`~torchrl_ebm.maze.MazeLayout` of the task's maze."""
        from torchrl_ebm.maze import maze_layout

        return maze_layout(self.maze)


@dataclass(frozen=True)
class GymRoboticsTask(OGBenchTask):
    """A gymnasium-robotics maze (``PointMaze_Medium-v3``, ``AntMaze_Large-v5``, ...) as a task.

    Its evaluation env is :class:`~torchrl_ebm.envs.gymnasium_robotics.GymRoboticsMazeEnv` (OGBench's
    five evaluation tasks of the same maze map, gymnasium-robotics' physics, success radius and time
    limit); its dataset is collected by our generator with OGBench's ``navigate`` procedure
    (``<env_name>-navigate.npz``). ``maze`` is the OGBench maze with the same map, so per-task
    settings and validation pairs carry over. Numbers on these tasks are not OGBench numbers.
    """

    env_name: str = ""

    @property
    def name(self) -> str:
        return self.env_name

    @property
    def dataset_id(self) -> str:
        return f"{self.env_name}-{self.dataset_type}"

    @property
    def env_id(self) -> str:
        from torchrl_ebm.envs.gymnasium_robotics import registered_id

        return registered_id(self.env_name)

    @property
    def observation_dim(self) -> int:
        return 4 if self.agent == "point" else 29  # concat(qpos, qvel)

    @property
    def goal_tolerance(self) -> float:
        return 0.45

    @property
    def eval_episode_length(self) -> int:
        """gymnasium-robotics' own time limit (600 / 800 steps for the medium / large point mazes)."""
        import gymnasium

        from torchrl_ebm.envs.gymnasium_robotics import register_gym_robotics_mazes

        register_gym_robotics_mazes(self.env_name)
        return int(gymnasium.spec(self.env_name).max_episode_steps)

    @property
    def official(self) -> bool:
        return False

    @property
    def source(self) -> str:
        return "gymnasium-robotics"

    def make_gym_env(self, **kwargs):
        import gymnasium

        from torchrl_ebm.envs.gymnasium_robotics import register_gym_robotics_mazes

        return gymnasium.make(register_gym_robotics_mazes(self.env_name), **kwargs)

    def layout(self):
        return _gym_robotics_layout(self.env_name)


_MKSTEMP_LOCK = threading.RLock()
_MKSTEMP_ACTIVE = threading.local()


@contextlib.contextmanager
def _maze_xml_files_removed():
    """OGBench's ``MazeEnv.__init__`` writes its maze model to ``tempfile.mkstemp(suffix=".xml")`` and
    neither closes the descriptor nor removes the file: one of each per env, so a 250-episode
    evaluation leaves 250 open descriptors and 250 files in the temp folder, and a long process (a
    sweep, ``recipes/table_cost.py``) runs out of descriptors. While an env is built here, the
    ``.xml`` files that this thread's ``mkstemp`` calls make are recorded (other threads' calls and other
    suffixes pass through untouched); when the env exists (MuJoCo has read the model), their
    descriptors are closed and the files removed. Env construction is serialised by a lock; a nested
    use does nothing more than the outer one."""
    if getattr(_MKSTEMP_ACTIVE, "on", False):  # nested: the outer context records and removes
        yield
        return
    owner, made = threading.get_ident(), []
    with _MKSTEMP_LOCK:
        real = tempfile.mkstemp

        def mkstemp(*args, **kwargs):
            fd, path = real(*args, **kwargs)
            if threading.get_ident() == owner and str(path).endswith(".xml"):
                made.append((fd, path))
            return fd, path

        tempfile.mkstemp, _MKSTEMP_ACTIVE.on = mkstemp, True
        try:
            yield
        finally:
            tempfile.mkstemp, _MKSTEMP_ACTIVE.on = real, False
            for fd, path in made:
                with contextlib.suppress(OSError):
                    os.close(fd)
                with contextlib.suppress(OSError):
                    os.remove(path)


@lru_cache(maxsize=None)
def _gym_robotics_layout(env_name: str):
    """One :class:`~torchrl_ebm.maze.MazeLayout` per gymnasium-robotics maze (as ``maze_layout`` per OGBench
    maze): building the env and the BFS tables once, not at every call."""
    env = get_task(env_name).make_gym_env()
    try:
        return env.unwrapped.layout()
    finally:
        env.close()


def list_tasks(agent: str | None = None, official_only: bool = False) -> list[str]:
    """All task names we know, optionally restricted to one agent / official datasets."""
    names = []
    for a in AGENTS:
        if agent is not None and a != agent:
            continue
        for m in MAZES:
            for d in DATASET_TYPES:
                task = OGBenchTask(a, m, d)
                if official_only and not task.official:
                    continue
                names.append(task.name)
    return names


def get_task(name: str | OGBenchTask) -> OGBenchTask:
    """Parse a task name (``pointmaze-medium-navigate``, with or without ``-v0``), or a
    gymnasium-robotics maze id (``PointMaze_Medium-v3``: a :class:`GymRoboticsTask`).

    Raises:
        OGBenchInputError: if the name is not a known OGBench navigation task or supported
            gymnasium-robotics maze.
    """
    if isinstance(name, OGBenchTask):
        return name
    if not isinstance(name, str):
        raise OGBenchInputError(f"task name must be a string, got {type(name).__name__}: {name!r}")
    from torchrl_ebm.envs.gymnasium_robotics import parse_gym_robotics_name

    gym_robotics = parse_gym_robotics_name(name)
    if gym_robotics is not None:
        agent, maze, _ = gym_robotics
        return GymRoboticsTask(agent, maze, "navigate", env_name=name.strip())
    parts = name.strip().split("-")
    if parts and parts[-1] == "v0":
        parts = parts[:-1]
    if len(parts) == 3 and parts[0].endswith("maze"):
        agent, maze, dataset_type = parts[0][: -len("maze")], parts[1], parts[2]
        if agent in AGENTS and maze in MAZES and dataset_type in DATASET_TYPES:
            return OGBenchTask(agent, maze, dataset_type)
    raise OGBenchInputError(
        f"unknown task {name!r}: expected '<agent>maze-<maze>-<type>' with agent in {AGENTS}, "
        f"maze in {MAZES}, type in {DATASET_TYPES} (e.g. 'pointmaze-medium-navigate'), or a gymnasium-robotics "
        f"maze id ('PointMaze_Medium-v3', 'AntMaze_Large-v5', ...)"
    )


def turned_over(state):
    """Whether the ant is on its back: its torso's up axis points below the horizon.

    ``state [..., >= 7]``: the ant's qpos or observation (both start with xyz and the torso
    quaternion ``(w, x, y, z)`` at ``[..., 3:7]``); the up axis' vertical component is
    ``1 - 2 (x^2 + y^2)``. NumPy arrays and torch tensors alike. The ant cannot right itself, so
    an episode that turns it over is spent on its back from then on.

    Examples:
        >>> import numpy as np
        >>> turned_over(np.array([[0, 0, 0.5, 1, 0, 0, 0], [0, 0, 0.5, 0, 1, 0, 0]]))
        array([False,  True])
    """
    q = state[..., 3:7]
    return 1.0 - 2.0 * (q[..., 1] ** 2 + q[..., 2] ** 2) < 0.0
