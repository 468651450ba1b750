"""Convert OGBench's row layout into TorchRL's TED transition layout."""
from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

__all__ = ["ogbench_to_ted"]


def ogbench_to_ted(arrays: dict[str, np.ndarray]) -> TensorDict:
    """OGBench rows -> one TED transition per (s_t, a_t, s_{t+1}) inside a trajectory.

    Same semantics as ``ogbench.load_dataset(compact_dataset=False)``: the last row of each
    trajectory is never a source (its action has no successor), ``("next", "observation")`` is
    the next row, and the last *transition* of each trajectory is marked
    ``("next", "truncated") = ("next", "done") = True``. ``("next", "terminated")`` is always
    False: the dataset's ``terminals`` mean "trajectory over", and MDP termination
    (goal reached) is written by the goal-conditioned sampler.

    Args:
        arrays: output of :func:`~torchrl_ebm.data.ogbench_file.read_ogbench_file`.

    Returns:
        A TensorDict of batch size ``[T]`` with ``observation [T, ob]``, ``action [T, act]``,
        ``traj_id [T]``, ``step_index [T]`` (position within the trajectory), optional
        ``qpos``/``qvel`` (state before the action), and under ``"next"``: ``observation``,
        ``done``, ``terminated``, ``truncated`` (``[T, 1]`` bool).
    """
    terminals = np.asarray(arrays["terminals"], dtype=bool)
    rows = terminals.shape[0]
    source = np.flatnonzero(~terminals)
    # Trajectory id of every row = number of episode ends strictly before it.
    traj_of_row = np.concatenate([[0], np.cumsum(terminals)[:-1]]).astype(np.int64)
    traj_start = np.concatenate([[0], np.flatnonzero(terminals)[:-1] + 1])
    step_of_row = np.arange(rows, dtype=np.int64) - traj_start[traj_of_row]
    last_transition = terminals[source + 1]

    def t(x):
        return torch.from_numpy(np.ascontiguousarray(x))

    flags = t(last_transition).unsqueeze(-1)
    td = TensorDict(
        {
            "observation": t(arrays["observations"][source]),
            "action": t(arrays["actions"][source]),
            "traj_id": t(traj_of_row[source]),
            "step_index": t(step_of_row[source]),
            "next": {
                "observation": t(arrays["observations"][source + 1]),
                "done": flags.clone(),
                "truncated": flags.clone(),
                "terminated": torch.zeros_like(flags),
            },
        },
        batch_size=[source.shape[0]],
    )
    for key in ("qpos", "qvel"):
        if key in arrays:
            td.set(key, t(arrays[key][source]))
    return td
