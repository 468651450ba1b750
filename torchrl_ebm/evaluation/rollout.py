"""The OGBench evaluation protocol, batched: all tasks' episodes step together."""
from __future__ import annotations

import time
from collections.abc import Sequence
from functools import partial

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvCreator, SerialEnv, step_mdp
from torchrl.envs.utils import ExplorationType, set_exploration_type
from tqdm.auto import tqdm

from torchrl_ebm.devices import module_device
from torchrl_ebm.envs.ogbench_env import make_ogbench_env, make_task_batch_env, NUM_EVAL_TASKS
from torchrl_ebm.envs.vector_env import OGBenchVectorEnv
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.tasks import get_task, OGBenchTask, turned_over

__all__ = ["evaluate_goal_policy"]


def evaluate_goal_policy(
    policy: TensorDictModuleBase,
    task: OGBenchTask | str,
    *,
    episodes_per_task: int = 50,
    task_ids: Sequence[int] = tuple(range(1, NUM_EVAL_TASKS + 1)),
    seed: int = 0,
    max_episode_steps: int | None = None,
    progress: bool = True,
    vectorized: bool = True,
    init_ij: Sequence[int] | None = None,
    goal_ij: Sequence[int] | None = None,
    pairs: Sequence | None = None,
    skip_finished: bool = True,
    record_paths: int = 0,
) -> dict:
    """Success rates of a goal-conditioned policy on a task's evaluation tasks (OGBench protocol).

    ``episodes_per_task`` episodes of each task run as one batched env (one policy call per step
    for all episodes), with deterministic actions. An episode ends at the goal (OGBench's
    ``terminate_at_goal``) or at the time limit; its success is ``success`` at its final step.
    Finished episodes are not stepped again (torchrl partial steps), and the policy is called on the
    running episodes' rows only (a planner's cost shrinks as episodes reach their goals; the policies
    here treat rows independently, so this changes nothing but float rounding in batched matmuls).

    Args:
        policy: reads ``observation``, ``goal``; writes ``action``.
        task: task name or :class:`~torchrl_ebm.tasks.OGBenchTask`.

    Keyword Args:
        episodes_per_task: N (OGBench: 50).
        task_ids: evaluation tasks (default 1..5).
        seed: worker ``w`` is seeded ``seed + w``.
        max_episode_steps: override the task's episode length (1000).
        progress: tqdm bar over env steps.
        vectorized: step all episodes in one :class:`~torchrl_ebm.envs.OGBenchVectorEnv` (default)
            or as a torchrl ``SerialEnv`` of wrapped envs (same episodes, slower).
        init_ij: with ``goal_ij``, one custom task instead of ``task_ids``: ``episodes_per_task``
            episodes from maze cell ``init_ij`` to cell ``goal_ij`` (reported as ``"custom"``).
        goal_ij: the custom task's goal cell.
        pairs: several custom tasks instead: ``(init_ij, goal_ij)`` pairs or ``{"init_ij", "goal_ij"}``
            dicts (e.g. :func:`~torchrl_ebm.evaluation.validation_pairs`), ``episodes_per_task``
            episodes each, reported as ``"pair1"``, ``"pair2"``, ... (also in the vectorised env: its
            ``cells``).
        skip_finished: call the policy only on the episodes still running (default); ``False``
            calls it on every row at every step (a constant batch, e.g. to time the policy).
        record_paths: record the xy path (the observation's first two entries: the point's or the ant's
            position) of the first ``record_paths`` episodes of each task, for
            :func:`~torchrl_ebm.viz.plot_rollouts` (0: none). Recording reads the env's outputs only: the
            episodes are the same.

    Returns:
        ``{"per_task": {"task1": rate, ...}, "overall": mean over tasks, "episodes_per_task",
        "episode_lengths": {"task1": mean length, ...}, "env_steps", "seconds"}``; for the ant also
        ``"turned_over": {"task1": fraction, ...}``, the episodes in which the ant ended up on its back
        (:func:`~torchrl_ebm.tasks.turned_over` at some step before the episode ended). With
        ``record_paths``, also ``"paths": {"task1": {"xy": [m, T + 1, 2] array (NaN after the episode's
        end), "goal": [m, 2], "success": [m] bool}, ...}`` (numpy arrays: not JSON; pop it before writing
        the result).
    """
    task = get_task(task)
    if episodes_per_task < 1:
        raise OGBenchInputError(f"episodes_per_task must be >= 1, got {episodes_per_task}")
    if isinstance(record_paths, bool) or not isinstance(record_paths, int) or record_paths < 0:
        raise OGBenchInputError(f"record_paths must be an integer >= 0, got {record_paths!r}")
    steps = task.eval_episode_length if max_episode_steps is None else int(max_episode_steps)
    custom = init_ij is not None or goal_ij is not None
    if custom and pairs is not None:
        raise OGBenchInputError("give either init_ij / goal_ij or pairs, not both")
    if custom:  # the env checks both cells (both given, free cells of this maze)
        pairs = [(init_ij, goal_ij)]
    if pairs is not None:
        pairs = [(p["init_ij"], p["goal_ij"]) if isinstance(p, dict) else tuple(p) for p in pairs]
        if not pairs:
            raise OGBenchInputError("pairs must not be empty")
        task_ids = tuple(range(1, len(pairs) + 1))
    worker_tasks = [int(k) for k in task_ids for _ in range(episodes_per_task)]
    device = module_device(policy)  # the env's tensordicts are created where the policy lives
    if vectorized and pairs is None:
        env = OGBenchVectorEnv(task, worker_tasks, seed=seed, max_episode_steps=steps, device=device)
    elif vectorized:
        env = OGBenchVectorEnv(task, cells=[pairs[k - 1] for k in worker_tasks], seed=seed, max_episode_steps=steps,
                               device=device)
    elif pairs is None:
        env = make_task_batch_env(task, worker_tasks, seed=seed, max_episode_steps=steps, device=device)
    else:
        env = SerialEnv(len(worker_tasks), [
            EnvCreator(partial(make_ogbench_env, task, init_ij=pairs[k - 1][0], goal_ij=pairs[k - 1][1],
                               seed=seed + w, max_episode_steps=steps, device=device))
            for w, k in enumerate(worker_tasks)])
    start = time.perf_counter()
    n = len(worker_tasks)
    finished = torch.zeros(n, dtype=torch.bool, device=device)
    success = torch.zeros(n, dtype=torch.bool, device=device)
    length = torch.full((n,), steps, dtype=torch.long, device=device)
    # ant: whether an episode turned the ant onto its back (it cannot right itself): the usual failure
    turned = torch.zeros(n, dtype=torch.bool, device=device) if task.agent == "ant" else None
    env_steps = 0
    # rows whose paths are recorded: the first record_paths episodes of each task
    recorded = [w for k in task_ids for w in [i for i, t in enumerate(worker_tasks) if t == int(k)][:record_paths]]
    rec_rows = torch.tensor(recorded, dtype=torch.long, device=device)
    xy_steps, goal_xy = [], None
    try:
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td: TensorDictBase = env.reset()
            if recorded:
                xy_steps.append(td.get("observation")[rec_rows, :2].cpu())
                goal_xy = td.get("goal")[rec_rows, :2].cpu()
            for t in tqdm(range(steps), desc=f"eval {task.name}", disable=not progress, leave=False):
                running = ~finished
                if not skip_finished or bool(running.all()):
                    td = policy(td)
                    action = td.get("action")
                else:  # the finished rows' actions are ignored by the env (partial step)
                    sub = policy(td[running])
                    action = torch.zeros(n, *sub.get("action").shape[1:], dtype=sub.get("action").dtype,
                                         device=device)
                    action[running] = sub.get("action")
                td.set("action", action.clamp(-1.0, 1.0))
                td.set("_step", (~finished).unsqueeze(-1))
                td = env.step(td)
                env_steps += int((~finished).sum())
                done = td.get(("next", "done")).reshape(n) & ~finished
                success |= done & td.get(("next", "success")).reshape(n)
                if recorded:  # NaN once an episode has ended (its final position is the last real point)
                    xy = td.get(("next", "observation"))[rec_rows, :2].cpu().clone()
                    xy[finished[rec_rows].cpu()] = float("nan")
                    xy_steps.append(xy)
                if turned is not None:
                    turned |= ~finished & turned_over(td.get(("next", "observation"))).reshape(n)
                length[done] = t + 1
                finished |= done
                if finished.all():
                    break
                td = step_mdp(td, keep_other=True)
                td.pop("_step", None)
    finally:
        env.close()
    ids, success, length = torch.tensor(worker_tasks), success.cpu(), length.cpu()
    turned = None if turned is None else turned.cpu()
    names = {int(k): "custom" if custom else (f"pair{int(k)}" if pairs is not None else f"task{int(k)}")
             for k in task_ids}
    per_task, lengths, turned_per_task = {}, {}, {}
    for k in task_ids:
        mask, name = ids == int(k), names[int(k)]
        per_task[name] = success[mask].float().mean().item()
        lengths[name] = length[mask].float().mean().item()
        if turned is not None:
            turned_per_task[name] = turned[mask].float().mean().item()
    out = {
        "per_task": per_task,
        "overall": sum(per_task.values()) / len(per_task),
        "episodes_per_task": episodes_per_task,
        "episode_lengths": lengths,
        "env_steps": env_steps,
        "seconds": time.perf_counter() - start,
    }
    if turned is not None:
        out["turned_over"] = turned_per_task
    if recorded:
        xy_all, goals = torch.stack(xy_steps, 1).numpy(), goal_xy.numpy()  # [rows, T + 1, 2], [rows, 2]
        rec_ids, rec_success = ids[recorded].numpy(), success[recorded].numpy()
        out["paths"] = {names[int(k)]: {"xy": xy_all[rec_ids == int(k)], "goal": goals[rec_ids == int(k)],
                                        "success": rec_success[rec_ids == int(k)]} for k in task_ids}
    return out
