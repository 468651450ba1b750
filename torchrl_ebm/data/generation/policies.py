"""Direction-following policies for data collection.

OGBench collects every locomaze dataset with one loop: a direction signal (towards the BFS
oracle's next cell, or a random direction for ``explore``) is turned into an action by a
low-level policy, then Gaussian noise is added. Only that low-level policy differs between
agents, so it is the plug-in point: the point agent moves along the direction itself; the ant
needs a trained direction-following expert (OGBench's SAC expert), which plugs in as another
:class:`DirectionPolicy`.
"""
from __future__ import annotations

import abc

import numpy as np

__all__ = ["DirectionPolicy", "PointDirectionPolicy", "PointMassDirectionPolicy", "make_direction_policy"]


class DirectionPolicy(abc.ABC):
    """Maps (observation, unit xy direction) to a deterministic action in [-1, 1].

    Subclasses must be picklable (collection runs in worker processes).
    """

    @abc.abstractmethod
    def __call__(self, observation: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """``observation``: ``[ob_dim]`` (xy first); ``direction``: ``[2]``; returns ``[act_dim]``."""


class PointDirectionPolicy(DirectionPolicy):
    """OGBench's point "oracle": the action is the direction (``actor_fn = ob[-2:]``)."""

    def __call__(self, observation: np.ndarray, direction: np.ndarray) -> np.ndarray:
        return np.asarray(direction, dtype=np.float64)


class PointMassDirectionPolicy(DirectionPolicy):
    """The "oracle" of gymnasium-robotics' force-actuated ball: tracks the velocity ``speed * direction``.

    OGBench's point is kinematic (the action *is* the displacement), so its oracle hands the direction
    through; gymnasium-robotics' ball is pushed by a force and keeps its velocity (observation
    ``[x, y, vx, vy]``, speeds clipped at 5), so the same direction signal becomes the proportional
    velocity controller ``a = clip(gain * (speed * direction - v), -1, 1)``. With the defaults (full
    speed, gain 1) and OGBench's noise 0.5 it reaches ~8.5 navigate goals per 1000 steps on
    ``PointMaze_Medium``, OGBench's kinematic oracle ~11 on its medium maze.
    """

    def __init__(self, speed: float = 5.0, gain: float = 1.0):
        self.speed, self.gain = float(speed), float(gain)

    def __call__(self, observation: np.ndarray, direction: np.ndarray) -> np.ndarray:
        velocity = np.asarray(observation[2:4], dtype=np.float64)
        return np.clip(self.gain * (self.speed * np.asarray(direction, dtype=np.float64) - velocity), -1.0, 1.0)


def make_direction_policy(agent, expert: DirectionPolicy | None = None) -> DirectionPolicy:
    """The collection policy for ``agent`` (a name, or a task: gymnasium-robotics' ball gets
    :class:`PointMassDirectionPolicy`); non-point agents need an ``expert``."""
    from torchrl_ebm.errors import OGBenchInputError

    if expert is not None:
        return expert
    source = getattr(agent, "source", "ogbench")
    agent = getattr(agent, "agent", agent)
    if agent == "point":
        return PointMassDirectionPolicy() if source == "gymnasium-robotics" else PointDirectionPolicy()
    raise OGBenchInputError(
        f"collecting {agent}maze data needs a direction-following expert policy "
        f"(a DirectionPolicy mapping (observation, direction) -> action, or expert=<path of an ant_expert.pt>); "
        f"none was given" + (" and no expert ships with this installation (train one with "
                             "recipes/train_ant_expert.py)" if agent == "ant" else "")
    )
