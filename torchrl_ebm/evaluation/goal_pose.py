"""What a policy sees of an antmaze goal's body: the goal's proprioceptive entries replaced before the policy reads them.

An antmaze goal observation is 29-D: the goal's xy, then 27 proprioceptive entries (torso height and orientation,
joint angles, velocities). OGBench's env builds them by placing the ant at the goal in a randomly perturbed pose
(``info["goal"]``), and every OGBench agent is evaluated on that goal. HILP's own evaluation
(``hilp_gcrl/jaxrl_m/evaluation.py``) instead copies them from the dataset's first state, a standing ant
(``concat(target_goal, base_observation[-27:])``). For a policy that encodes the whole goal (HILP's skill
``z = (phi(g) - phi(s)) / ||phi(g) - phi(s)||``, and every planner built on ``phi``), these entries change the
latent goal, so the choice is part of the policy; it is compared on the validation pairs, never chosen on the
evaluation tasks. The env's own goal (its success test) is untouched: only the policy's input changes.
"""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential

from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.tasks import OGBenchTask, get_task

__all__ = ["GoalPose", "GOAL_POSES", "with_goal_pose"]

#: ``env``: the env's goal as given (OGBench's protocol); ``dataset``: the goal's proprioceptive entries from the
#: dataset's first state (HILP's evaluation); ``current``: from the agent's current observation.
GOAL_POSES = ("env", "dataset", "current")


class GoalPose(TensorDictModuleBase):
    """Replaces ``goal[..., xy_dims:]`` by ``observation[..., xy_dims:]`` (``pose=None``) or by a fixed ``pose``.

    A TensorDict module placed before a policy (:func:`with_goal_pose`); it writes a new tensor under
    ``goal_key`` (the input tensor is not modified in place). torchrl's transforms act on an env's outputs, where
    the env's success test would also see the change; this acts on the policy's input only.

    Args:
        pose: the ``[observation_dim - xy_dims]`` entries every goal gets, or None for the current observation's.

    Keyword Args:
        xy_dims: how many leading entries are the goal's position (kept).
        goal_key: the goal's tensordict key.
        observation_key: the observation's (read when ``pose`` is None).

    Examples:
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"goal": torch.zeros(1, 4), "observation": torch.ones(1, 4)}, [1])
        >>> GoalPose()(td)["goal"].tolist()
        [[0.0, 0.0, 1.0, 1.0]]
    """

    def __init__(self, pose: torch.Tensor | None = None, *, xy_dims: int = 2, goal_key: str = "goal",
                 observation_key: str = "observation"):
        super().__init__()
        self.xy_dims, self.goal_key, self.observation_key = int(xy_dims), goal_key, observation_key
        self.in_keys = [goal_key] + ([observation_key] if pose is None else [])
        self.out_keys = [goal_key]
        self.register_buffer("pose", None if pose is None else torch.as_tensor(pose, dtype=torch.float32).clone())

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        goal = tensordict.get(self.goal_key)
        if self.pose is None:
            rest = tensordict.get(self.observation_key)[..., self.xy_dims:]
        else:
            rest = self.pose.to(goal).expand(*goal.shape[:-1], self.pose.shape[-1])
        if rest.shape[-1] != goal.shape[-1] - self.xy_dims:
            raise OGBenchInputError(f"GoalPose: {rest.shape[-1]} pose entries for a {goal.shape[-1]}-D goal with "
                                    f"{self.xy_dims} position entries")
        tensordict.set(self.goal_key, torch.cat([goal[..., : self.xy_dims], rest.to(goal)], -1))
        return tensordict


def with_goal_pose(policy, mode: str | None, task: OGBenchTask | str, data=None):
    """``policy`` with the goal's proprioceptive entries set by ``mode`` (one of :data:`GOAL_POSES`; None or
    ``"env"``: ``policy`` itself). ``"dataset"`` reads the first state of ``data.dataset`` (an
    :class:`~torchrl_ebm.agents.OfflineData`). Only for tasks whose observations hold more than the position
    (antmaze): a pointmaze observation is its xy, and the mode is refused there."""
    if mode is None or mode == "env":
        return policy
    if mode not in GOAL_POSES:
        raise OGBenchInputError(f"goal_pose must be one of {GOAL_POSES} or null, got {mode!r}")
    task = get_task(task)
    if task.observation_dim <= 2:
        raise OGBenchInputError(f"goal_pose={mode!r} replaces a goal's proprioceptive entries, but {task.name}'s "
                                f"observation is its {task.observation_dim}-D position only")
    pose = None
    if mode == "dataset":
        if data is None:
            raise OGBenchInputError("goal_pose='dataset' needs the task's dataset (its first state's pose)")
        pose = data.dataset[0]["observation"][2:]
    return TensorDictSequential(GoalPose(pose), policy)
