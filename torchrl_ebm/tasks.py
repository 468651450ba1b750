"""OGBench navigation tasks: names and the facts every layer needs about them.

A task name is ``<agent>maze-<maze>-<dataset_type>`` (optionally with OGBench's ``-v0``
suffix), e.g. ``pointmaze-medium-navigate``. The numbers below are OGBench's dataset
collection settings (``data_gen_scripts/commands.sh``) and environment constants
(``ogbench/locomaze``).
"""
from __future__ import annotations

from dataclasses import dataclass

from torchrl_ebm.errors import OGBenchInputError

__all__ = ["OGBenchTask", "get_task", "list_tasks", "AGENTS", "MAZES", "DATASET_TYPES"]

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
    """Parse a task name (``pointmaze-medium-navigate``, with or without ``-v0``).

    Raises:
        OGBenchInputError: if the name is not a known OGBench navigation task.
    """
    if isinstance(name, OGBenchTask):
        return name
    if not isinstance(name, str):
        raise OGBenchInputError(f"task name must be a string, got {type(name).__name__}: {name!r}")
    parts = name.strip().split("-")
    if parts and parts[-1] == "v0":
        parts = parts[:-1]
    if len(parts) == 3 and parts[0].endswith("maze"):
        agent, maze, dataset_type = parts[0][: -len("maze")], parts[1], parts[2]
        if agent in AGENTS and maze in MAZES and dataset_type in DATASET_TYPES:
            return OGBenchTask(agent, maze, dataset_type)
    raise OGBenchInputError(
        f"unknown task {name!r}: expected '<agent>maze-<maze>-<type>' with agent in {AGENTS}, "
        f"maze in {MAZES}, type in {DATASET_TYPES} (e.g. 'pointmaze-medium-navigate')"
    )
