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

__all__ = ["DirectionPolicy", "PointDirectionPolicy", "make_direction_policy"]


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


def make_direction_policy(agent: str, expert: DirectionPolicy | None = None) -> DirectionPolicy:
    """The collection policy for ``agent``; non-point agents need an ``expert``."""
    from torchrl_ebm.errors import OGBenchInputError

    if expert is not None:
        return expert
    if agent == "point":
        return PointDirectionPolicy()
    raise OGBenchInputError(
        f"collecting {agent}maze data needs a direction-following expert policy "
        f"(a DirectionPolicy mapping (observation, direction) -> action); none was given"
    )
