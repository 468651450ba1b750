"""gymnasium-robotics' ``PointMaze_*`` / ``AntMaze_*`` mazes behind OGBench's maze-env interface.

gymnasium-robotics' ``PointMaze_Medium`` / ``_Large`` and ``AntMaze_Medium`` / ``_Large`` use the same
maze maps as OGBench's ``medium`` and ``large`` mazes (D4RL's), with other physics: a force-actuated
ball with velocity (1 m cells, 0.45 m success radius, observation ``[x, y, vx, vy]``) and Gymnasium's ant
(4 m cells). :class:`GymRoboticsMazeEnv` wraps one of them so that everything built for OGBench's
``MazeEnv`` runs on it unchanged (our TorchRL env and vector env, the evaluation, the generator):

- the goal-dict observation is flattened onto our keys: ``observation`` = ``concat(qpos, qvel)`` (the
  point's ``[x, y, vx, vy]``, the ant's 29-D state with xy first, as OGBench's), ``info["goal"]`` = the
  observation of the agent placed at the goal, ``info["success"]`` = gymnasium-robotics' own
  ``||xy - goal|| <= 0.45``; ``terminate_at_goal`` ends the episode on success, as OGBench's env does;
- the five evaluation tasks are OGBench's tasks of the same maze (``init_ij`` / ``goal_ij``; the
  maps are identical, checked at construction), reset as OGBench's ``MazeEnv.reset`` does: start and
  goal at their cell centres plus uniform noise of a quarter cell drawn from NumPy's global RNG, the
  goal observation taken after five random actions at the goal;
- OGBench's attributes ``maze_map``, ``task_infos``, ``num_tasks``, ``ij_to_xy``, ``set_xy``,
  ``set_goal``, ``get_ob`` and a :meth:`layout` (rows run towards -y here: ``y_sign = -1``).

These are not OGBench tasks, and numbers on them are not OGBench numbers.
"""
from __future__ import annotations

import re

import gymnasium
import mujoco
import numpy as np

from torchrl_ebm.errors import OGBenchInputError

__all__ = ["GymRoboticsMazeEnv", "GYM_ROBOTICS_MAZES", "parse_gym_robotics_name", "register_gym_robotics_mazes",
           "registered_id"]

# gymnasium-robotics env family -> (our agent, OGBench maze with the same map)
GYM_ROBOTICS_MAZES = {("PointMaze", "Medium"): ("point", "medium"), ("PointMaze", "Large"): ("point", "large"),
                      ("AntMaze", "Medium"): ("ant", "medium"), ("AntMaze", "Large"): ("ant", "large")}
_NAME = re.compile(r"^(PointMaze|AntMaze)_([A-Za-z_]+)-v(\d+)$")
_NAMESPACE = "torchrl_ebm"


def parse_gym_robotics_name(name: str) -> tuple[str, str, int] | None:
    """``("point" | "ant", "medium" | "large", version)`` for a supported gymnasium-robotics maze id,
    ``None`` if ``name`` does not look like one; a clear error for the ones we do not support."""
    m = _NAME.match(name.strip())
    if m is None:
        return None
    family, maze, version = m.group(1), m.group(2), int(m.group(3))
    if (family, maze) not in GYM_ROBOTICS_MAZES:
        supported = ", ".join(f"{f}_{z}-v*" for f, z in GYM_ROBOTICS_MAZES)
        raise OGBenchInputError(
            f"gymnasium-robotics maze {name!r} is not supported: only {supported} (their maps are OGBench's "
            f"medium / large mazes, whose five evaluation tasks we reuse; UMaze, Open, Diverse and Dense "
            f"variants have no such tasks)")
    agent, ogbench_maze = GYM_ROBOTICS_MAZES[(family, maze)]
    return agent, ogbench_maze, version


def registered_id(name: str) -> str:
    """The gymnasium id under which :func:`register_gym_robotics_mazes` registers our wrapper of ``name``."""
    return f"{_NAMESPACE}/{name}"


def _import_gym_robotics():
    import contextlib
    import io

    try:
        # its import prints a notice about the Adroit hand envs (not used here) to stderr
        with contextlib.redirect_stderr(io.StringIO()):
            import gymnasium_robotics
    except ImportError as e:  # pragma: no cover - it is a dependency
        raise OGBenchInputError("gymnasium-robotics tasks need the gymnasium-robotics package "
                                "(pip install gymnasium-robotics)") from e
    gymnasium.register_envs(gymnasium_robotics)
    return gymnasium_robotics


def register_gym_robotics_mazes(name: str) -> str:
    """Registers ``torchrl_ebm/<name>`` (our wrapper; idempotent, also in worker processes) and returns it."""
    env_id = registered_id(name)
    if env_id not in gymnasium.registry:
        _import_gym_robotics()
        if name not in gymnasium.registry:
            raise OGBenchInputError(f"gymnasium-robotics has no env {name!r} (installed version too old?)")
        gymnasium.register(env_id, entry_point=f"{__name__}:GymRoboticsMazeEnv", kwargs={"env_name": name},
                           disable_env_checker=True)
    return env_id


def _ogbench_task_infos(maze: str, maze_map: np.ndarray) -> list[dict]:
    import ogbench  # noqa: F401  (registers the locomaze envs)

    from torchrl_ebm.tasks import _maze_xml_files_removed

    with _maze_xml_files_removed():  # (OGBench leaks a descriptor and a file per env)
        env = gymnasium.make(f"pointmaze-{maze}-v0")
    try:
        base = env.unwrapped
        if not np.array_equal(np.asarray(base.maze_map), maze_map):
            raise OGBenchInputError(f"gymnasium-robotics' {maze} maze map differs from OGBench's; its evaluation "
                                    "tasks cannot be reused")
        return [dict(info) for info in base.task_infos]
    finally:
        env.close()


def _remove_maze_file(path: str | None) -> None:
    """gymnasium-robotics' maze envs write their model to ``<temp folder>/ant_maze<time>.xml`` (the
    point maze likewise) and leave it there; MuJoCo has read it once the env exists."""
    import os
    import re
    import tempfile

    if path and os.path.dirname(os.path.abspath(path)) == os.path.abspath(tempfile.gettempdir()) and re.fullmatch(
            r"(ant|point)_maze[0-9.e+-]+\.xml", os.path.basename(path)):
        try:
            os.remove(path)
        except OSError:
            pass


class GymRoboticsMazeEnv(gymnasium.Env):
    """A gymnasium-robotics maze with OGBench's ``MazeEnv`` interface (see the module docstring).

    Args:
        env_name: e.g. ``"PointMaze_Medium-v3"`` or ``"AntMaze_Large-v5"``.

    Keyword Args:
        terminate_at_goal: end the episode when the goal is reached (OGBench's default).
    """

    metadata = {"render_modes": []}
    goal_tolerance = 0.45  # gymnasium-robotics' success radius
    _NUM_RANDOM_GOAL_STEPS = 5  # OGBench: a few random actions at the goal before its observation

    def __init__(self, env_name: str, *, terminate_at_goal: bool = True):
        parsed = parse_gym_robotics_name(env_name)
        if parsed is None:
            raise OGBenchInputError(f"{env_name!r} is not a gymnasium-robotics maze id (e.g. 'PointMaze_Medium-v3')")
        self.agent, self.ogbench_maze, version = parsed
        _import_gym_robotics()
        kwargs = {"continuing_task": True, "reset_target": False}
        if self.agent == "ant" and version >= 5:
            kwargs["include_cfrc_ext_in_observation"] = False  # OGBench's 29-D ant state, no contact forces
        self._inner = gymnasium.make(env_name, **kwargs).unwrapped
        self._loco = self._inner.point_env if self.agent == "point" else self._inner.ant_env
        _remove_maze_file(getattr(self._loco, "fullpath", None))
        maze = self._inner.maze
        self.maze_map = np.asarray(maze.maze_map, dtype=np.int64)
        self._maze_unit = float(maze.maze_size_scaling)
        # gymnasium-robotics: cell (i, j) is centred at ((j + .5) u - x_c, y_c - (i + .5) u)
        self._offset_x = float(maze.x_map_center - 0.5 * self._maze_unit)
        self._offset_y = float(maze.y_map_center - 0.5 * self._maze_unit)
        self.task_infos = _ogbench_task_infos(self.ogbench_maze, self.maze_map)
        self.num_tasks = len(self.task_infos)
        self.terminate_at_goal = bool(terminate_at_goal)
        self.env_name = env_name
        self.frame_skip = int(self._loco.frame_skip)
        self.action_space = self._inner.action_space
        dim = self.model.nq + self.model.nv
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (dim,), np.float64)
        self.cur_goal_xy = np.zeros(2)

    # --- OGBench's MazeEnv interface -------------------------------------------------
    @property
    def model(self):
        return self._loco.model

    @property
    def data(self):
        return self._loco.data

    def layout(self):
        """The :class:`~torchrl_ebm.maze.MazeLayout` of this env (its BFS oracle and cell geometry)."""
        from torchrl_ebm.maze import MazeLayout

        return MazeLayout(self.maze_map, maze_unit=self._maze_unit, offset=self._offset_x, offset_y=self._offset_y,
                          y_sign=-1)

    def ij_to_xy(self, ij) -> tuple[float, float]:
        i, j = ij
        return (j * self._maze_unit - self._offset_x, -(i * self._maze_unit - self._offset_y))

    def get_ob(self) -> np.ndarray:
        """``concat(qpos, qvel)``: gymnasium-robotics' ``achieved_goal`` (xy) followed by its ``observation``
        for the ant, its ``observation`` itself for the point."""
        return np.concatenate([self.data.qpos, self.data.qvel]).astype(np.float64)

    def set_xy(self, xy) -> None:
        qpos, qvel = self.data.qpos.copy(), self.data.qvel.copy()
        qpos[:2] = xy
        self._loco.set_state(qpos, qvel)

    def set_goal(self, goal_xy) -> None:
        self.cur_goal_xy = np.asarray(goal_xy, dtype=np.float64).copy()
        self._inner.goal = self.cur_goal_xy.copy()
        self._inner.update_target_site_pos()
        mujoco.mj_forward(self.model, self.data)

    def compute_success(self) -> bool:
        return bool(np.linalg.norm(self.data.qpos[:2] - self.cur_goal_xy) <= self.goal_tolerance)

    def _add_noise(self, xy) -> tuple[float, float]:
        # OGBench's add_noise: uniform(-1, 1) * maze_unit / 4 from NumPy's global RNG
        return (xy[0] + np.random.uniform(-1, 1) * self._maze_unit / 4,
                xy[1] + np.random.uniform(-1, 1) * self._maze_unit / 4)

    # --- gymnasium API ----------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = dict(options or {})
        if "task_id" in options:
            task_id = int(options["task_id"])
            if not 1 <= task_id <= self.num_tasks:
                raise OGBenchInputError(f"task_id must be in 1..{self.num_tasks}, got {task_id}")
            task_info = self.task_infos[task_id - 1]
        elif "task_info" in options:
            task_info = options["task_info"]
        else:
            task_info = self.task_infos[np.random.randint(self.num_tasks)]
        init_xy = self._add_noise(self.ij_to_xy(task_info["init_ij"]))
        goal_xy = self._add_noise(self.ij_to_xy(task_info["goal_ij"]))
        if seed is not None:
            self.action_space.seed(int(seed))
        # as OGBench: the goal observation is the agent's after a few random actions, placed at the goal
        self._inner.reset(seed=seed)
        for _ in range(self._NUM_RANDOM_GOAL_STEPS):
            self._loco.step(self.action_space.sample())
        self.set_goal(goal_xy)
        self.set_xy(goal_xy)
        goal_ob = self.get_ob()
        self._inner.reset()
        self.set_goal(goal_xy)
        self.set_xy(init_xy)
        return self.get_ob(), {"goal": goal_ob, "success": self.compute_success()}

    def reset_physics(self, seed: int | None = None) -> None:
        """Resets the simulation alone (seeding gymnasium-robotics' RNGs), as ``MujocoEnv.reset`` for OGBench's."""
        self._inner.reset(seed=seed)

    def physics_step(self, action) -> None:
        """One env step of the physics alone (the generator's inner loop)."""
        self._loco.step(np.asarray(action, dtype=np.float64))

    def step(self, action):
        self.physics_step(action)
        success = self.compute_success()
        ob = self.get_ob()
        return ob, float(success), bool(success and self.terminate_at_goal), False, {"success": success}

    def close(self):
        self._inner.close()
