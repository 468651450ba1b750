"""OGBench's locomaze collection procedure, one episode at a time.

Mirrors ``data_gen_scripts/generate_locomaze.py``: a uniform free start cell, a goal cell
(uniform vertex cell for ``navigate``/``explore``, a cell exactly 4 BFS hops away for
``stitch``), both with ±maze_unit/4 uniform position noise; at every step the direction to the
oracle's next cell (``explore``: a random unit direction redrawn every 10 steps), the expert
action plus N(0, noise²), clipped to [-1, 1]; ``navigate`` draws a new noisy vertex goal each
time the current one is reached. Each row stores the observation and the simulator state
*before* the action; ``terminals`` is 1 on the episode's last row only.

Every episode has its own RNG, seeded from ``(seed, episode_index)``, so the data do not
depend on how episodes are split across worker processes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from torchrl_ebm.data.generation.policies import DirectionPolicy
from torchrl_ebm.data.generation.simulator import LocomazeSimulator
from torchrl_ebm.maze import MazeLayout

__all__ = ["EpisodeArrays", "collect_episode", "STITCH_GOAL_HOPS", "EXPLORE_DIRECTION_PERIOD"]

STITCH_GOAL_HOPS = 4
EXPLORE_DIRECTION_PERIOD = 10


@dataclass
class EpisodeArrays:
    """One episode in OGBench's row layout (``episode_length + 1`` rows), and how many of its
    commanded goals (navigate: every new vertex goal; stitch: its one goal) the agent reached."""

    observations: np.ndarray
    actions: np.ndarray
    terminals: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    goals_reached: int = 0


def _episode_rng(seed: int, episode_index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(episode_index)]))


def _noisy_xy(layout: MazeLayout, ij, rng: np.random.Generator) -> tuple[float, float]:
    x, y = layout.ij_to_xy(ij)
    half_width = layout.maze_unit / 4  # OGBench: uniform(-1, 1) * maze_unit / 4
    return x + rng.uniform(-1.0, 1.0) * half_width, y + rng.uniform(-1.0, 1.0) * half_width


def _draw_goal_cell(layout: MazeLayout, dataset_type: str, init_ij, rng: np.random.Generator):
    if dataset_type == "stitch":
        dist = layout.distance_table[init_ij[0], init_ij[1]]
        ring = [tuple(c) for c in np.argwhere(dist == STITCH_GOAL_HOPS)]
        return ring[rng.integers(len(ring))] if ring else init_ij
    cells = layout.vertex_cells
    return cells[rng.integers(len(cells))]


def collect_episode(
    sim: LocomazeSimulator,
    layout: MazeLayout,
    policy: DirectionPolicy,
    *,
    dataset_type: str,
    episode_length: int,
    noise: float,
    goal_tolerance: float,
    seed: int,
    episode_index: int,
) -> EpisodeArrays:
    """Collect one episode of ``episode_length`` transitions (``episode_length + 1`` rows)."""
    rng = _episode_rng(seed, episode_index)
    free = layout.free_cells
    init_ij = free[rng.integers(len(free))]
    goal_ij = _draw_goal_cell(layout, dataset_type, init_ij, rng)
    init_xy = _noisy_xy(layout, init_ij, rng)
    goal_x, goal_y = _noisy_xy(layout, goal_ij, rng)
    sim.reset(init_xy, (goal_x, goal_y), seed=rng.integers(2**31))

    n_rows = episode_length + 1
    data = sim.data
    ob_dim = sim.observation().shape[0]
    act_dim = sim.model.nu if sim.task.agent != "point" else 2
    observations = np.empty((n_rows, ob_dim), dtype=np.float32)
    actions = np.empty((n_rows, act_dim), dtype=np.float32)
    qpos = np.empty((n_rows, sim.model.nq), dtype=np.float32)
    qvel = np.empty((n_rows, sim.model.nv), dtype=np.float32)
    action_noise = rng.normal(0.0, noise, size=(n_rows, act_dim))
    explore = dataset_type == "explore"
    navigate = dataset_type == "navigate"
    if explore:
        random_dirs = rng.standard_normal((n_rows // EXPLORE_DIRECTION_PERIOD + 1, 2))
    direction = np.empty(2, dtype=np.float64)
    sim_qpos, sim_qvel = data.qpos, data.qvel
    vertex_cells = layout.vertex_cells
    tol_sq = goal_tolerance * goal_tolerance
    reached, at_goal = 0, False

    for t in range(n_rows):
        x, y = float(sim_qpos[0]), float(sim_qpos[1])
        if explore:
            if t % EXPLORE_DIRECTION_PERIOD == 0:
                d = random_dirs[t // EXPLORE_DIRECTION_PERIOD]
                norm = math.hypot(d[0], d[1]) + 1e-6
                direction[0], direction[1] = d[0] / norm, d[1] / norm
        else:
            direction[0], direction[1] = layout.oracle_direction((x, y), (goal_x, goal_y))
        ob = sim.observation()
        action = policy(ob, direction) + action_noise[t]
        np.clip(action, -1.0, 1.0, out=action)

        observations[t] = ob
        actions[t] = action
        qpos[t] = sim_qpos
        qvel[t] = sim_qvel

        sim.step(action)
        dx, dy = float(sim_qpos[0]) - goal_x, float(sim_qpos[1]) - goal_y
        if dx * dx + dy * dy <= tol_sq:
            if navigate:
                reached += 1
                goal_x, goal_y = _noisy_xy(layout, vertex_cells[rng.integers(len(vertex_cells))], rng)
                sim.base.set_goal(goal_xy=np.array((goal_x, goal_y)))
            elif not at_goal and not explore:
                reached, at_goal = 1, True

    terminals = np.zeros(n_rows, dtype=bool)
    terminals[-1] = True
    return EpisodeArrays(observations, actions, terminals, qpos, qvel, goals_reached=reached)
