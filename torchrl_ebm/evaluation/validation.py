"""Validation start/goal cell pairs: where settings are chosen, never on the five evaluation tasks.

Each maze gets two pairs of free cells per evaluation task, drawn with a fixed seed at that task's
BFS distance, none of them an evaluation task or its reverse. The pairs are kept in ``validation_pairs.json`` beside this file (a test checks that
:func:`draw_validation_pairs` reproduces it), so every session tunes on the same pairs; evaluate a
model on them with ``recipes/evaluate.py pairs=validation``
(:func:`~torchrl_ebm.evaluation.evaluate_goal_policy` with ``pairs=``).
"""
from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from torchrl_ebm.errors import OGBenchInputError

__all__ = ["evaluation_cell_pairs", "draw_validation_pairs", "validation_pairs", "VALIDATION_FILE"]

VALIDATION_FILE = Path(__file__).with_name("validation_pairs.json")


@lru_cache(maxsize=None)
def evaluation_cell_pairs(maze: str) -> tuple[tuple[tuple[int, int], tuple[int, int]], ...]:
    """The five evaluation tasks' ``(init_ij, goal_ij)`` of OGBench's ``maze`` (read from its env)."""
    import gymnasium

    import ogbench  # noqa: F401  (registers the locomaze envs)

    from torchrl_ebm.tasks import MAZES

    if maze not in MAZES:
        raise OGBenchInputError(f"unknown maze {maze!r}: expected one of {MAZES}")
    from torchrl_ebm.tasks import _maze_xml_files_removed

    with _maze_xml_files_removed():  # (OGBench leaks a descriptor and a file per env)
        env = gymnasium.make(f"pointmaze-{maze}-v0")
    try:
        return tuple((tuple(map(int, t["init_ij"])), tuple(map(int, t["goal_ij"]))) for t in env.unwrapped.task_infos)
    finally:
        env.close()


def draw_validation_pairs(maze: str, *, pairs_per_task: int = 2, seed: int = 0) -> list[dict]:
    """``pairs_per_task`` pairs per evaluation task, ``{"init_ij", "goal_ij", "cells", "like"}``: free
    cells of ``maze`` at that task's BFS distance (``cells``; the nearest distance that has pairs
    when none has it exactly), drawn with ``seed``, distinct, none an evaluation task or an evaluation
    task reversed (``like``
    names the task whose distance it copies). So the validation pairs are as hard, in maze distance,
    as the evaluation tasks.

    Examples:
        >>> pairs = draw_validation_pairs("medium", pairs_per_task=1, seed=0)
        >>> len(pairs), sorted(pairs[0])
        (5, ['cells', 'goal_ij', 'init_ij', 'like'])
    """
    from torchrl_ebm.maze import maze_layout

    layout = maze_layout(maze)
    evals = evaluation_cell_pairs(maze)
    excluded = set(evals) | {(b, a) for a, b in evals}  # point-mass dynamics are symmetric: no reversed task
    cells = layout.free_cells
    by_distance: dict[int, list] = {}
    for a in cells:
        for b in cells:
            if a != b and (a, b) not in excluded:
                by_distance.setdefault(layout.cell_distance(a, b), []).append((a, b))
    rng = np.random.default_rng(seed)
    out, taken = [], set()
    for k, (a0, b0) in enumerate(evals, start=1):
        target = layout.cell_distance(a0, b0)
        for d in sorted(by_distance, key=lambda d: (abs(d - target), d)):
            free = [p for p in by_distance[d] if p not in taken]
            if len(free) >= pairs_per_task:
                break
        else:
            raise OGBenchInputError(f"maze {maze!r}: too few cell pairs near distance {target}")
        for i in rng.choice(len(free), size=pairs_per_task, replace=False):
            a, b = free[int(i)]
            taken.add((a, b))
            out.append({"init_ij": list(a), "goal_ij": list(b), "cells": int(d), "like": f"task{k}"})
    return out


def validation_pairs(maze: str) -> list[dict]:
    """The committed validation pairs of ``maze`` (``validation_pairs.json``)."""
    table = json.loads(VALIDATION_FILE.read_text())
    if maze not in table["mazes"]:
        raise OGBenchInputError(f"no validation pairs for maze {maze!r} in {VALIDATION_FILE} "
                                f"(have {sorted(table['mazes'])})")
    return table["mazes"][maze]


def _write_file(pairs_per_task: int = 2, seed: int = 0) -> None:
    """Regenerates ``validation_pairs.json`` (``python -m torchrl_ebm.evaluation.validation``)."""
    from torchrl_ebm.tasks import MAZES

    mazes = {maze: draw_validation_pairs(maze, pairs_per_task=pairs_per_task, seed=seed) for maze in MAZES}
    lines = ["{", f' "pairs_per_task": {pairs_per_task}, "seed": {seed},',
             ' "rule": "free cells at each evaluation task\'s BFS distance, distinct, no evaluation task or its reverse",',
             ' "mazes": {']
    for m, (maze, pairs) in enumerate(mazes.items()):
        lines.append(f'  "{maze}": [')
        lines += [f"   {json.dumps(p)}" + ("," if i + 1 < len(pairs) else "") for i, p in enumerate(pairs)]
        lines.append("  ]" + ("," if m + 1 < len(mazes) else ""))
    lines += [" }", "}", ""]
    VALIDATION_FILE.write_text("\n".join(lines))


if __name__ == "__main__":
    _write_file()
