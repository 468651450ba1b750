import numpy as np
import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_ebm.evaluation import evaluate_goal_policy, latent_maze_distance_correlation, task_start_xys
from torchrl_ebm.maze import maze_layout
from torchrl_ebm.modules import HilbertEncoder, make_skill_actor
from torchrl_ebm.planning import make_hilp_policy, MidpointPlanner, unit_direction


class _Oracle(nn.Module):
    """The data-collection oracle without noise: a near-perfect goal-reaching policy."""

    def forward(self, observation, goal):
        layout = maze_layout("medium")
        out = []
        for xy, g in zip(observation.numpy(), goal.numpy()):
            if layout.xy_to_ij(xy) == layout.xy_to_ij(g):
                d = (g - xy) / (np.linalg.norm(g - xy) + 1e-6)
            else:
                d = np.array(layout.oracle_direction(xy, g))
            out.append(d)
        return torch.as_tensor(np.stack(out), dtype=torch.float32)


class _Still(nn.Module):
    def forward(self, observation, goal):
        return torch.zeros_like(observation)


def test_oracle_succeeds_and_standing_still_fails():
    oracle = TensorDictModule(_Oracle(), in_keys=["observation", "goal"], out_keys=["action"])
    res = evaluate_goal_policy(oracle, "pointmaze-medium-navigate", episodes_per_task=2, seed=0,
                               max_episode_steps=400, progress=False)
    assert res["overall"] == 1.0 and set(res["per_task"]) == {f"task{k}" for k in range(1, 6)}
    assert all(0 < v < 400 for v in res["episode_lengths"].values())
    # finished episodes are not stepped again
    assert res["env_steps"] == sum(res["episode_lengths"].values()) * 2
    still = TensorDictModule(_Still(), in_keys=["observation", "goal"], out_keys=["action"])
    res = evaluate_goal_policy(still, "pointmaze-medium-navigate", episodes_per_task=1, task_ids=[1, 3],
                               max_episode_steps=30, progress=False)
    assert res["overall"] == 0.0 and res["episode_lengths"] == {"task1": 30.0, "task3": 30.0}


class _CountingOracle(_Oracle):
    def __init__(self):
        super().__init__()
        self.rows = []

    def forward(self, observation, goal):
        self.rows.append(observation.shape[0])
        return super().forward(observation, goal)


def test_the_policy_sees_only_running_episodes_with_the_same_results():
    """skip_finished (default) calls the policy on the running rows only; the episodes are the same as
    with every row at every step (this policy is exact per row)."""
    runs = {}
    for skip in (True, False):
        oracle = _CountingOracle()
        policy = TensorDictModule(oracle, in_keys=["observation", "goal"], out_keys=["action"])
        res = evaluate_goal_policy(policy, "pointmaze-medium-navigate", episodes_per_task=2, task_ids=[1, 2, 5],
                                   seed=3, max_episode_steps=400, progress=False, skip_finished=skip)
        runs[skip] = (res, oracle.rows)
    (fast, rows_fast), (full, rows_full) = runs[True], runs[False]
    assert fast["per_task"] == full["per_task"] and fast["episode_lengths"] == full["episode_lengths"]
    assert fast["env_steps"] == full["env_steps"]
    assert set(rows_full) == {6} and rows_fast[0] == 6 and min(rows_fast) < 6  # rows dropped as episodes end
    assert sum(rows_fast) == fast["env_steps"]  # one policy row per env step taken


def test_unit_direction():
    a, b = torch.zeros(3, 4), torch.randn(3, 4)
    torch.testing.assert_close(unit_direction(a, b).norm(dim=-1), torch.ones(3))
    assert torch.equal(unit_direction(a, a), torch.zeros(3, 4))


def test_midpoint_planner_on_a_line():
    candidates = torch.stack([torch.arange(11.0), torch.zeros(11)], -1)
    one = MidpointPlanner(candidates, num_recursions=1, num_knns=1)
    z = one(torch.tensor([[0.0, 0.0]]), torch.tensor([[10.0, 0.0]]))
    torch.testing.assert_close(z, torch.tensor([[5.0, 0.0]]))  # minimax midpoint
    two = MidpointPlanner(candidates, num_recursions=2, num_knns=3)
    # 1st: the 3 best of max(|w|, |w - 10|) are 4, 5, 6 -> mean 5; 2nd: around 2.5 -> {2, 3} and a tie-break
    z = two(torch.tensor([[0.0, 0.0]]), torch.tensor([[10.0, 0.0]]))
    assert 2.0 <= z[0, 0].item() <= 3.0


def test_hilp_policy_skill_is_normalised_latent_direction():
    torch.manual_seed(0)
    enc = HilbertEncoder(2, latent_dim=8, num_cells=(16,))
    actor = make_skill_actor(2, 8, 2, num_cells=(16,))
    policy = make_hilp_policy(enc, actor)
    td = TensorDict(observation=torch.randn(6, 2), goal=torch.randn(6, 2), batch_size=[6])
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        out = policy(td.clone())
        expected = enc.encode(td["goal"]) - enc.encode(td["observation"])
        torch.testing.assert_close(out["skill"], expected / expected.norm(dim=-1, keepdim=True))
        torch.testing.assert_close(out["action"], out["loc"])  # deterministic = mean
        torch.testing.assert_close(out["latent"], enc.encode(td["observation"]))
        # one goal for every observation (shapes differ: the two are encoded apart)
        from torchrl_ebm.planning import GoalDirectedSkill

        z_s, z_g, skill = GoalDirectedSkill(enc)(td["observation"], td["goal"][:1])
        torch.testing.assert_close(z_g, enc.encode(td["goal"][:1]))
        torch.testing.assert_close(skill, unit_direction(z_s, z_g.expand_as(z_s)))


def test_latent_maze_correlation_of_an_ideal_encoder():
    """An encoder whose latent is the xy position correlates well (but not perfectly) with BFS distance."""
    enc = HilbertEncoder(2, latent_dim=2, num_cells=(), ensemble_size=1)
    with torch.no_grad():
        enc.ensemble.params[0]["0", "weight"].copy_(torch.eye(2))
        enc.ensemble.params[0]["0", "bias"].zero_()
    layout = maze_layout("medium")
    cells = torch.tensor([layout.ij_to_xy(c) for c in layout.free_cells])
    obs = (cells.repeat(20, 1) + torch.rand(20 * len(cells), 2) * 2 - 1).float()
    res = latent_maze_distance_correlation(enc, obs, "pointmaze-medium-navigate")
    assert len(res["per_reference"]) == 5 and 0.3 < res["spearman"] < 0.99
    starts = task_start_xys("pointmaze-medium-navigate")
    assert starts[0] == (0.0, 0.0) and starts[1] == (0.0, 20.0)


def test_ant_episodes_report_how_many_turned_the_ant_over(monkeypatch):
    import torchrl_ebm.evaluation.rollout as rollout

    still = TensorDictModule(_Still(), in_keys=["observation", "goal"], out_keys=["action"])
    ant = nn.Module()  # zero actions of the ant's size
    ant.forward = lambda observation, goal: torch.zeros(*observation.shape[:-1], 8)
    ant = TensorDictModule(ant, in_keys=["observation", "goal"], out_keys=["action"])
    res = evaluate_goal_policy(ant, "antmaze-medium-navigate", episodes_per_task=2, task_ids=[1, 2],
                               max_episode_steps=20, progress=False)
    assert res["turned_over"] == {"task1": 0.0, "task2": 0.0}  # standing still, the ant stays upright
    # the bookkeeping: an episode counts once it is on its back at any step before it ends
    calls = []

    def second_env_flips_at_step_5(obs):
        calls.append(None)
        out = torch.zeros(obs.shape[:-1], dtype=torch.bool)
        out[1] = len(calls) == 5
        return out

    monkeypatch.setattr(rollout, "turned_over", second_env_flips_at_step_5)
    res = evaluate_goal_policy(ant, "antmaze-medium-navigate", episodes_per_task=2, task_ids=[1, 2],
                               max_episode_steps=20, progress=False)
    assert res["turned_over"] == {"task1": 0.5, "task2": 0.0}
    assert "turned_over" not in evaluate_goal_policy(still, "pointmaze-medium-navigate", episodes_per_task=1,
                                                     task_ids=[1], max_episode_steps=5, progress=False)


def test_midpoint_planner_equals_the_recursion_written_out():
    """HILP-Plan's recursion, z_g <- mean of the k candidates minimising max(|w - z_s|, |w - z_g|), three times."""
    g = torch.Generator().manual_seed(0)
    candidates, z_s, z_g = torch.randn(500, 8, generator=g), torch.randn(7, 8, generator=g), torch.randn(7, 8, generator=g)
    planner = MidpointPlanner(candidates, num_recursions=3, num_knns=10)
    expected = z_g
    for _ in range(3):
        score = torch.maximum((candidates[None] - z_s[:, None]).norm(dim=-1), (candidates[None] - expected[:, None]).norm(dim=-1))
        expected = candidates[score.topk(10, dim=-1, largest=False).indices].mean(-2)
    torch.testing.assert_close(planner(z_s, z_g), expected)


def test_recorded_paths_are_the_episodes_walked():
    """record_paths keeps the xy path of the first m episodes of each task: it starts at the reset state, ends
    (then NaN) when the episode does, a reached goal lies within the success radius of its last point, and
    recording changes no episode."""
    from torchrl_ebm.errors import OGBenchInputError
    from torchrl_ebm.tasks import get_task

    oracle = TensorDictModule(_Oracle(), in_keys=["observation", "goal"], out_keys=["action"])
    kwargs = dict(episodes_per_task=3, task_ids=[1, 4], seed=2, max_episode_steps=400, progress=False)
    plain = evaluate_goal_policy(oracle, "pointmaze-medium-navigate", **kwargs)
    res = evaluate_goal_policy(oracle, "pointmaze-medium-navigate", record_paths=3, **kwargs)
    two = evaluate_goal_policy(oracle, "pointmaze-medium-navigate", record_paths=2, **kwargs)["paths"]
    assert "paths" not in plain and set(res["paths"]) == {"task1", "task4"}
    assert {k: v for k, v in res.items() if k not in ("paths", "seconds")} == \
        {k: v for k, v in plain.items() if k != "seconds"}
    radius = get_task("pointmaze-medium-navigate").goal_tolerance
    for name, rec in res["paths"].items():
        xy, goal, success = rec["xy"], rec["goal"], rec["success"]
        assert xy.shape[0] == goal.shape[0] == success.shape[0] == 3 and xy.shape[2] == 2
        assert success.all()  # the oracle reaches every goal
        np.testing.assert_array_equal(two[name]["xy"], xy[:2, :two[name]["xy"].shape[1]])  # the first episodes
        steps = []
        for path, g in zip(xy, goal):
            real = ~np.isnan(path).any(-1)
            length = int(real.sum())
            assert real[:length].all() and not real[length:].any()  # NaN only after the episode's end
            steps.append(length - 1)
            assert np.linalg.norm(path[length - 1] - g) <= radius + 1e-5
            assert np.linalg.norm(path[0] - g) > radius  # it started away from the goal
            assert np.abs(np.diff(path[:length], axis=0)).max() < 1.0  # one step moves the point a little
        assert np.mean(steps) == pytest.approx(res["episode_lengths"][name])  # each episode: as long as it lasted
    with pytest.raises(OGBenchInputError, match="record_paths"):
        evaluate_goal_policy(oracle, "pointmaze-medium-navigate", record_paths=-1, **kwargs)


def test_goal_pose_replaces_only_the_goals_body_the_policy_sees():
    from types import SimpleNamespace

    from torchrl_ebm import OGBenchInputError
    from torchrl_ebm.evaluation.goal_pose import GoalPose, with_goal_pose

    seen = []

    class Recorder(nn.Module):
        def forward(self, observation, goal):
            seen.append((observation.clone(), goal.clone()))
            return torch.zeros(*observation.shape[:-1], 8)

    plain = TensorDictModule(Recorder(), in_keys=["observation", "goal"], out_keys=["action"])
    kw = dict(episodes_per_task=2, task_ids=[1, 2], max_episode_steps=6, progress=False)
    base = evaluate_goal_policy(plain, "antmaze-medium-navigate", **kw)
    env_goals = [g for _, g in seen]
    seen.clear()
    res = evaluate_goal_policy(with_goal_pose(plain, "current", "antmaze-medium-navigate"), "antmaze-medium-navigate",
                               **kw)
    # the env is untouched (same episodes, same success test); the policy saw the goal's xy and its own body
    assert res["per_task"] == base["per_task"] and res["episode_lengths"] == base["episode_lengths"]
    assert len(seen) == len(env_goals)
    for (obs, goal), env_goal in zip(seen, env_goals):
        assert torch.equal(goal[:, :2], env_goal[:, :2]) and torch.equal(goal[:, 2:], obs[:, 2:])
        assert not torch.equal(goal, env_goal)
    # a fixed pose: the dataset's first state's body, every row and step alike
    first = torch.arange(29, dtype=torch.float32)
    data = SimpleNamespace(dataset=[{"observation": first}])
    seen.clear()
    evaluate_goal_policy(with_goal_pose(plain, "dataset", "antmaze-medium-navigate", data), "antmaze-medium-navigate",
                         **kw)
    for (_, goal), env_goal in zip(seen, env_goals):
        assert torch.equal(goal[:, :2], env_goal[:, :2]) and torch.equal(goal[:, 2:], first[2:].expand(len(goal), 27))
    # the module alone: a new tensor, the input goal untouched
    td = TensorDict({"goal": torch.zeros(3, 5), "observation": torch.ones(3, 5)}, [3])
    goal_in = td["goal"]
    assert torch.equal(GoalPose(torch.full((3,), 7.0))(td)["goal"][:, 2:], torch.full((3, 3), 7.0))
    assert torch.equal(goal_in, torch.zeros(3, 5))
    # "env" / None: the policy itself; bad modes, a pointmaze (its observation is its position), no dataset
    assert with_goal_pose(plain, "env", "antmaze-medium-navigate") is plain
    assert with_goal_pose(plain, None, "pointmaze-medium-navigate") is plain
    with pytest.raises(OGBenchInputError, match="goal_pose must be one of"):
        with_goal_pose(plain, "standing", "antmaze-medium-navigate")
    with pytest.raises(OGBenchInputError, match="position only"):
        with_goal_pose(plain, "current", "pointmaze-medium-navigate")
    with pytest.raises(OGBenchInputError, match="needs the task's dataset"):
        with_goal_pose(plain, "dataset", "antmaze-medium-navigate")
    with pytest.raises(OGBenchInputError, match="3 pose entries for a 4-D goal"):
        GoalPose(torch.zeros(3))(TensorDict({"goal": torch.zeros(1, 4)}, [1]))


def test_latent_shortcuts_find_the_pairs_an_xy_encoder_puts_across_walls():
    from torchrl_ebm import OGBenchInputError
    from torchrl_ebm.evaluation import latent_shortcuts

    def xy_encoder(scale):
        enc = HilbertEncoder(2, latent_dim=2, num_cells=(), ensemble_size=1)
        with torch.no_grad():
            enc.ensemble.params[0]["0", "weight"].copy_(scale * torch.eye(2))
            enc.ensemble.params[0]["0", "bias"].zero_()
        return enc

    layout = maze_layout("medium")
    centres = torch.tensor([layout.ij_to_xy(c) for c in layout.free_cells], dtype=torch.float32)
    obs = torch.cat([centres, centres + 0.7])  # each cell's centre is its nearest observation
    res = latent_shortcuts(xy_encoder(1.0), obs, "pointmaze-medium-navigate", top=5)
    # by hand: the Euclidean distance of two cell centres over the median of the pairs at the same BFS distance
    # (pooled over d +- 1, 2, ... until there are 5)
    cells = layout.free_cells
    dist, hops = {}, {}
    for a in range(len(cells)):
        for b in range(a + 1, len(cells)):
            hops[(cells[a], cells[b])] = layout.cell_distance(cells[a], cells[b])
            dist[(cells[a], cells[b])] = float((centres[a] - centres[b]).norm())

    def reference(d):
        w = 0
        while sum(abs(h - d) <= w for h in hops.values()) < 5:
            w += 1
        return float(np.median([dist[k] for k, h in hops.items() if abs(h - d) <= w]))

    refs = {d: reference(d) for d in set(hops.values())}
    ratio = {k: dist[k] / refs[hops[k]] for k in dist}
    median = float(np.median([dist[k] / hops[k] for k in dist]))  # the latent scale per hop, reported
    assert res["reference"] == "same_maze_distance"
    assert res["num_cells"] == len(cells) and res["median_latent_per_cell"] == pytest.approx(median)
    expected = sorted(ratio.items(), key=lambda kv: kv[1])[:5]
    assert [tuple(map(tuple, p["cells"])) for p in res["pairs"]] == [k for k, _ in expected]
    for p, (k, r) in zip(res["pairs"], expected):
        assert p["relative"] == pytest.approx(r)
        assert p["latent_distance"] == pytest.approx(dist[k], rel=1e-6) and p["maze_distance"] == hops[k]
    # the top pair is a wall shortcut: straight-line distance far below the maze's
    top = res["pairs"][0]
    assert top["relative"] < 0.5 and top["maze_distance"] >= 4
    assert len(res["cells"]) == 5 and res["cells"][0]["median_relative"] <= res["cells"][-1]["median_relative"]
    # a latent scale changes the median, not the ranking or the relative values
    scaled = latent_shortcuts(xy_encoder(3.0), obs, "pointmaze-medium-navigate", top=5)
    assert scaled["median_latent_per_cell"] == pytest.approx(3 * median)
    assert [p["cells"] for p in scaled["pairs"]] == [p["cells"] for p in res["pairs"]]
    assert [p["relative"] for p in scaled["pairs"]] == pytest.approx([p["relative"] for p in res["pairs"]])
    with pytest.raises(OGBenchInputError, match="at least 2 free cells"):
        latent_shortcuts(xy_encoder(1.0), centres[:1], "pointmaze-medium-navigate")


def test_latent_profile_gives_the_quartiles_of_the_cell_pairs_latent_distance_per_maze_distance():
    from torchrl_ebm import OGBenchInputError
    from torchrl_ebm.evaluation import latent_profile
    from torchrl_ebm.viz import plot_latent_profile

    enc = HilbertEncoder(2, latent_dim=2, num_cells=(), ensemble_size=1)  # phi(s) = 2 * xy
    with torch.no_grad():
        enc.ensemble.params[0]["0", "weight"].copy_(2 * torch.eye(2))
        enc.ensemble.params[0]["0", "bias"].zero_()
    layout = maze_layout("medium")
    cells = layout.free_cells
    centres = torch.tensor([layout.ij_to_xy(c) for c in cells], dtype=torch.float32)
    obs = torch.cat([centres + 0.7, centres])  # each cell's centre is its nearest observation
    prof = latent_profile(enc, obs, "pointmaze-medium-navigate")
    by_hops = {}
    for a in range(len(cells)):  # by hand: twice the centres' Euclidean distance, grouped by BFS distance
        for b in range(a + 1, len(cells)):
            by_hops.setdefault(layout.cell_distance(cells[a], cells[b]), []).append(
                2 * float((centres[a] - centres[b]).norm()))
    assert prof["maze_distance"] == sorted(by_hops)
    assert prof["pairs"] == [len(by_hops[d]) for d in sorted(by_hops)]
    assert sum(prof["pairs"]) == len(cells) * (len(cells) - 1) // 2
    for key, q in (("q25", 0.25), ("median", 0.5), ("q75", 0.75)):
        assert prof[key] == pytest.approx([float(np.quantile(by_hops[d], q)) for d in sorted(by_hops)], rel=1e-6)
    # neighbouring cells are one cell size apart, so every 1-hop pair lies at exactly twice that
    assert prof["q25"][0] == pytest.approx(prof["q75"][0]) == pytest.approx(2 * layout.maze_unit)
    assert all(lo <= mid <= hi for lo, mid, hi in zip(prof["q25"], prof["median"], prof["q75"]))
    fig = plot_latent_profile({"xy": prof}, discount=0.99)
    assert len(fig.axes[0].lines) == 2  # the profile and the 1 / (1 - gamma) bound
    with pytest.raises(OGBenchInputError, match="latent_profile needs observations in at least 2 free cells"):
        latent_profile(enc, centres[:1], "pointmaze-medium-navigate")


def _walk(latent, maze, start, goal, radius):  # greedy descent one step at a time, for the tests
    c = start
    while c != goal:
        near = [n for n in range(len(latent)) if 1 <= maze[c, n] <= radius]
        n = min(near, key=lambda k: (latent[k, goal], k))
        if latent[n, goal] >= latent[c, goal]:
            return c
        c = n
    return c


def test_descent_ends_follow_greedy_descent_and_reach_every_goal_when_latent_is_the_maze_distance():
    from torchrl_ebm.evaluation import descent_ends

    layout = maze_layout("medium")
    cells = layout.free_cells
    ij = np.asarray(cells)
    maze = layout.distance_table[ij[:, None, 0], ij[:, None, 1], ij[None, :, 0], ij[None, :, 1]]
    # latent = maze distance: every cell has a neighbour one hop closer, so every descent reaches its goal
    assert (descent_ends(maze.astype(float), maze) == np.arange(len(cells))[:, None]).all()
    # a random latent: the same ends as walking cell by cell (radius 1 and 2)
    gen = np.random.default_rng(0)
    noisy = maze + gen.uniform(-1.5, 1.5, maze.shape)
    noisy = (noisy + noisy.T) / 2
    np.fill_diagonal(noisy, 0)
    for radius in (1, 2):
        ends = descent_ends(noisy, maze, radius)
        for g in range(0, len(cells), 7):
            for s in range(len(cells)):
                assert ends[g, s] == _walk(noisy, maze, s, g, radius)
    stuck = (descent_ends(noisy, maze, 1) != np.arange(len(cells))[:, None]).mean()
    assert 0 < stuck and (descent_ends(noisy, maze, 2) != np.arange(len(cells))[:, None]).mean() < stuck


def test_latent_descent_finds_where_an_xy_encoder_stalls_behind_walls():
    from torchrl_ebm import OGBenchInputError
    from torchrl_ebm.evaluation import latent_descent, task_cells

    enc = HilbertEncoder(2, latent_dim=2, num_cells=(), ensemble_size=1)  # phi(s) = xy: straight-line distances
    with torch.no_grad():
        enc.ensemble.params[0]["0", "weight"].copy_(torch.eye(2))
        enc.ensemble.params[0]["0", "bias"].zero_()
    layout = maze_layout("medium")
    cells = layout.free_cells
    centres = torch.tensor([layout.ij_to_xy(c) for c in cells], dtype=torch.float32)
    obs = torch.cat([centres + 0.7, centres])
    res = latent_descent(enc, obs, "pointmaze-medium-navigate", top=3)
    latent = torch.cdist(centres.double(), centres.double()).numpy()
    ij = np.asarray(cells)
    maze = layout.distance_table[ij[:, None, 0], ij[:, None, 1], ij[None, :, 0], ij[None, :, 1]]
    ends = {(s, g): _walk(latent, maze, s, g, 1) for s in range(len(cells)) for g in range(len(cells)) if s != g}
    assert res["reach"] == pytest.approx(np.mean([ends[k] == k[1] for k in ends]))
    assert 0 < res["reach"] < 1  # straight lines lead into the walls of a maze
    for d, r in zip(res["maze_distance"], res["reach_by_distance"]):
        assert r == pytest.approx(np.mean([ends[k] == k[1] for k in ends if maze[k] == d]))
    assert res["reach_by_distance"][0] == 1.0  # a neighbouring goal is always one step away
    dead = {g: {ends[(s, g)] for s in range(len(cells)) if s != g and ends[(s, g)] != g} for g in range(len(cells))}
    assert res["dead_ends_per_goal"] == pytest.approx(np.mean([len(v) for v in dead.values()]))
    worst = res["worst_goals"][0]
    assert {tuple(c) for c in worst["dead_ends"]} == {cells[c] for c in dead[cells.index(tuple(worst["cell"]))]}
    for got, (start, goal) in zip(res["tasks"], task_cells("pointmaze-medium-navigate")):
        end = ends[(cells.index(start), cells.index(goal))]
        assert got["reached"] == (end == cells.index(goal)) and tuple(got["stops_at"]) == cells[end]
        assert got["stops_hops_from_goal"] == maze[end, cells.index(goal)]
    assert latent_descent(enc, obs, "pointmaze-medium-navigate", radius=3)["reach"] > res["reach"]
    # toward one goal (for the figure): each cell's end, as walked
    goal = task_cells("pointmaze-medium-navigate")[0][1]
    toward = latent_descent(enc, obs, "pointmaze-medium-navigate", goal=goal)["toward"]
    assert toward["goal"] == list(goal) and [tuple(c) for c in toward["cells"]] == cells
    assert [tuple(e) for e in toward["ends"]] == [
        cells[ends[(k, cells.index(goal))]] if k != cells.index(goal) else goal for k in range(len(cells))]
    from torchrl_ebm.viz import plot_latent_descent

    fig = plot_latent_descent({**res, "toward": toward}, layout)
    red = sum(tuple(e) != goal for e in toward["ends"])
    patches = [p for p in fig.axes[0].patches if p.get_alpha() == 0.35]
    assert len(patches) == len(cells) and sum(p.get_facecolor()[0] > 0.5 for p in patches) == red  # red cells
    with pytest.raises(OGBenchInputError, match=r"goal cell \(0, 0\) is not a free cell"):
        latent_descent(enc, obs, "pointmaze-medium-navigate", goal=(0, 0))
    with pytest.raises(OGBenchInputError, match="latent_descent needs observations in at least 2 free cells"):
        latent_descent(enc, centres[:1], "pointmaze-medium-navigate")
