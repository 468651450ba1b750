import json
import math

import gymnasium
import numpy as np
import ogbench
import pytest
import torch

from torchrl_ebm import get_task, OGBenchInputError
from torchrl_ebm.data.generation import collect_episode, generate_dataset, LocomazeSimulator, PointDirectionPolicy
from torchrl_ebm.data.generation.collect import _episode_rng, EXPLORE_DIRECTION_PERIOD, STITCH_GOAL_HOPS
from torchrl_ebm.data.ogbench_file import read_ogbench_file
from torchrl_ebm.maze import maze_layout


def test_point_fast_step_matches_env_step():
    """The inlined kinematic step is PointEnv.step's physics, walls included."""
    sim = LocomazeSimulator("pointmaze-medium-navigate")
    env = gymnasium.make("pointmaze-medium-v0", terminate_at_goal=False)
    env.reset(seed=0)
    ref = env.unwrapped
    sim.reset((0.3, -0.2), (20.0, 20.0), seed=1)
    ref.set_state(sim.data.qpos.copy(), sim.data.qvel.copy())
    rng = np.random.default_rng(0)
    for t in range(400):
        # push along a fixed direction for a while so the point hits walls
        action = np.clip(np.array([math.cos(t // 40), math.sin(t // 40)]) + rng.normal(0, 0.3, 2), -1, 1)
        sim.step(action)
        ob, *_ = env.step(action)
        np.testing.assert_array_equal(sim.observation(), ob)
    env.close()


def _reference_episode(task_name, seed, episode_index, episode_length):
    """OGBench's generate_locomaze.py loop on the real gymnasium env (RNG draws in our order)."""
    task = get_task(task_name)
    layout = maze_layout(task.maze)
    env = gymnasium.make(task.env_id, terminate_at_goal=False, max_episode_steps=episode_length + 1)
    base = env.unwrapped
    rng = _episode_rng(seed, episode_index)
    init_ij = layout.free_cells[rng.integers(len(layout.free_cells))]
    if task.dataset_type == "stitch":
        dist = layout.distance_table[init_ij]
        ring = [tuple(c) for c in np.argwhere(dist == STITCH_GOAL_HOPS)]
        goal_ij = ring[rng.integers(len(ring))] if ring else init_ij
    else:
        goal_ij = layout.vertex_cells[rng.integers(len(layout.vertex_cells))]

    def noisy(ij):
        x, y = base.ij_to_xy(ij)
        return x + rng.uniform(-1, 1) * base._maze_unit / 4, y + rng.uniform(-1, 1) * base._maze_unit / 4

    init_xy, goal_xy = noisy(init_ij), noisy(goal_ij)
    reset_seed = rng.integers(2**31)
    ob, _ = env.reset(seed=int(reset_seed), options=dict(task_info=dict(init_ij=init_ij, goal_ij=goal_ij)))
    base.set_goal(goal_xy=np.array(goal_xy))
    base.set_xy(np.array(init_xy))
    ob = base.get_ob()
    n_rows = episode_length + 1
    noise = rng.normal(0.0, task.action_noise, size=(n_rows, 2))
    if task.dataset_type == "explore":
        dirs = rng.standard_normal((n_rows // EXPLORE_DIRECTION_PERIOD + 1, 2))
    rows = {k: [] for k in ("observations", "actions", "terminals", "qpos", "qvel")}
    done, step = False, 0
    while not done:
        if task.dataset_type == "explore":
            if step % EXPLORE_DIRECTION_PERIOD == 0:
                d = dirs[step // EXPLORE_DIRECTION_PERIOD]
                cur_dir = d / (np.linalg.norm(d) + 1e-6)
            subgoal_dir = cur_dir
        else:
            subgoal_xy, _ = base.get_oracle_subgoal(base.get_xy(), base.cur_goal_xy)
            subgoal_dir = subgoal_xy - base.get_xy()
            subgoal_dir = subgoal_dir / (np.linalg.norm(subgoal_dir) + 1e-6)
        action = np.clip(subgoal_dir + noise[step], -1, 1)
        next_ob, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        if info["success"] and task.dataset_type == "navigate":
            new_goal = layout.vertex_cells[rng.integers(len(layout.vertex_cells))]
            base.set_goal(goal_xy=np.array(noisy(new_goal)))
        rows["observations"].append(ob)
        rows["actions"].append(action)
        rows["terminals"].append(done)
        rows["qpos"].append(info["prev_qpos"])
        rows["qvel"].append(info["prev_qvel"])
        ob = next_ob
        step += 1
    env.close()
    return {k: np.array(v, dtype=bool if k == "terminals" else np.float32) for k, v in rows.items()}


@pytest.mark.parametrize("task_name", ["pointmaze-medium-navigate", "pointmaze-large-stitch", "pointmaze-medium-explore"])
def test_collect_episode_matches_ogbench_loop(task_name):
    task = get_task(task_name)
    sim = LocomazeSimulator(task)
    ours = collect_episode(
        sim, maze_layout(task.maze), PointDirectionPolicy(), dataset_type=task.dataset_type, episode_length=300,
        noise=task.action_noise, goal_tolerance=task.goal_tolerance, seed=7, episode_index=5,
    )
    ref = _reference_episode(task_name, 7, 5, 300)
    assert ours.observations.shape == (301, 2) and ref["observations"].shape == (301, 2)
    np.testing.assert_allclose(ours.observations, ref["observations"], atol=1e-5)
    np.testing.assert_allclose(ours.actions, ref["actions"], atol=1e-5)
    np.testing.assert_allclose(ours.qpos, ref["qpos"], atol=1e-5)
    # row 0's qvel is the reset noise, drawn a different number of times by OGBench's double reset
    np.testing.assert_allclose(ours.qvel[1:], ref["qvel"][1:], atol=1e-5)
    np.testing.assert_array_equal(ours.terminals, ref["terminals"])


def test_navigate_episode_reaches_goals():
    """Sanity of the data: the noisy oracle reaches several goals in an episode and moves ~0.2/step."""
    task = get_task("pointmaze-medium-navigate")
    ep = collect_episode(
        LocomazeSimulator(task), maze_layout("medium"), PointDirectionPolicy(), dataset_type="navigate",
        episode_length=1000, noise=0.5, goal_tolerance=1.0, seed=0, episode_index=0,
    )
    step = np.linalg.norm(np.diff(ep.observations, axis=0), axis=-1)
    assert 0.05 < step.mean() < 0.2 + 1e-6
    # the trajectory spans several cells of the maze
    cells = {maze_layout("medium").xy_to_ij(xy) for xy in ep.observations}
    assert len(cells) >= 8
    assert 5 <= ep.goals_reached <= 30  # ~11 per episode on average (the generator's metadata)
    # a stitch goal lies 4 cells away (~80 steps): most 200-step episodes reach it (the oracle can stick at
    # a corner), and an episode counts it once
    stitch = [collect_episode(LocomazeSimulator(task), maze_layout("medium"), PointDirectionPolicy(),
                              dataset_type="stitch", episode_length=200, noise=0.5, goal_tolerance=1.0, seed=0,
                              episode_index=i).goals_reached for i in range(10)]
    assert set(stitch) <= {0, 1} and sum(stitch) >= 8


def test_generated_files_load_with_ogbench(small_navigate):
    train_path, val_path = small_navigate
    with np.load(train_path) as f:
        assert set(f.files) == {"observations", "actions", "terminals", "qpos", "qvel"}
        assert f["observations"].dtype == np.float32 and f["terminals"].dtype == bool
        assert f["observations"].shape == (20 * 201, 2)
        assert int(f["terminals"].sum()) == 20
        assert np.abs(f["actions"]).max() <= 1.0
    regular = ogbench.load_dataset(str(train_path))
    assert regular["observations"].shape == (20 * 200, 2)
    assert regular["next_observations"].shape == (20 * 200, 2)
    compact = ogbench.load_dataset(str(train_path), compact_dataset=True)
    assert compact["valids"].sum() == 20 * 200
    val = ogbench.load_dataset(str(val_path))
    assert val["observations"].shape == (2 * 200, 2)
    # the env+dataset entry point users know works on our files too
    env, tr, va = ogbench.make_env_and_datasets("pointmaze-medium-navigate-v0", dataset_path=str(train_path))
    assert tr["observations"].shape[0] == 4000 and va["observations"].shape[0] == 400
    env.close()
    meta = json.loads(train_path.with_suffix(".json").read_text())
    assert meta["seed"] == 3 and meta["num_episodes"] == 20 and meta["val_episodes"] == 2


def test_workers_and_seeds(tmp_path):
    kw = dict(num_episodes=4, episode_length=40, progress=False)
    one = generate_dataset("pointmaze-medium-stitch", tmp_path / "a", seed=1, workers=1, **kw)
    two = generate_dataset("pointmaze-medium-stitch", tmp_path / "b", seed=1, workers=2, **kw)
    other = generate_dataset("pointmaze-medium-stitch", tmp_path / "c", seed=2, workers=1, **kw)
    with np.load(one[0]) as a, np.load(two[0]) as b, np.load(other[0]) as c:
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k])
        assert not np.array_equal(a["observations"], c["observations"])


def test_existing_files_are_kept_unless_overwrite(tmp_path):
    kw = dict(num_episodes=2, episode_length=10, workers=1, progress=False)
    train, _ = generate_dataset("pointmaze-medium-navigate", tmp_path, seed=0, **kw)
    first = train.read_bytes()
    generate_dataset("pointmaze-medium-navigate", tmp_path, seed=1, **kw)
    assert train.read_bytes() == first
    generate_dataset("pointmaze-medium-navigate", tmp_path, seed=1, overwrite=True, **kw)
    assert train.read_bytes() != first


def test_antmaze_needs_an_expert_and_writes_nothing(tmp_path, monkeypatch):
    import torchrl_ebm.experts.ant as ant

    monkeypatch.setattr(ant, "DEFAULT_ANT_EXPERT", tmp_path / "none.pt")  # as an installation without one
    with pytest.raises(OGBenchInputError, match="expert"):
        generate_dataset("antmaze-medium-navigate", tmp_path, num_episodes=1, episode_length=5, progress=False)
    with pytest.raises(OGBenchInputError, match="no such file"):
        generate_dataset("antmaze-medium-navigate", tmp_path, num_episodes=1, episode_length=5, progress=False,
                         expert=tmp_path / "missing.pt")
    assert list(tmp_path.iterdir()) == []


def test_antmaze_generation_with_an_expert_file(tmp_path, monkeypatch):
    from torchrl_ebm.experts import load_ant_expert, make_sac_actor, save_ant_expert

    torch.manual_seed(0)
    path = save_ant_expert(make_sac_actor(num_cells=(16, 16)), tmp_path / "ant_expert.pt", hidden=(16, 16), env_steps=0)
    train, _ = generate_dataset("antmaze-medium-stitch", tmp_path / "data", num_episodes=2, episode_length=20,
                                workers=2, expert=path, progress=False)
    arrays = read_ogbench_file(train, get_task("antmaze-medium-stitch"))
    assert arrays["observations"].shape == (2 * 21, 29) and arrays["actions"].shape == (2 * 21, 8)
    assert arrays["qpos"].shape == (42, 15) and arrays["qvel"].shape == (42, 14)
    assert np.abs(arrays["actions"]).max() <= 1.0
    np.testing.assert_allclose(arrays["observations"], np.concatenate([arrays["qpos"], arrays["qvel"]], -1), atol=1e-6)
    meta = json.loads(train.with_suffix(".json").read_text())
    from torchrl_ebm.tasks import turned_over

    episodes = arrays["qpos"].reshape(2, 21, 15)
    assert meta["episodes_turned_over"] == np.mean([turned_over(ep).any() for ep in episodes])
    # the count itself, with a detector that flags a known episode (a 20-step random ant rarely turns over)
    import torchrl_ebm.data.generation.generate as generation

    first_start = arrays["qpos"][0, :2]
    monkeypatch.setattr(generation, "turned_over", lambda qpos: np.full(len(qpos), np.allclose(qpos[0, :2], first_start)))
    counted, _ = generate_dataset("antmaze-medium-stitch", tmp_path / "counted", num_episodes=2, episode_length=20,
                                  workers=1, expert=path, progress=False)
    assert json.loads(counted.with_suffix(".json").read_text())["episodes_turned_over"] == 0.5
    monkeypatch.undo()
    # without noise the actions are the expert's own: the same file gives the same data, other weights other data
    kw = dict(num_episodes=1, episode_length=10, workers=1, noise=0.0, progress=False)
    threads = torch.get_num_threads()
    torch.set_num_threads(2)  # in-process collection runs the expert at one thread, then gives the caller its own back
    try:
        a = read_ogbench_file(generate_dataset("antmaze-medium-stitch", tmp_path / "a", expert=path, **kw)[0])
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(threads)
    b = read_ogbench_file(generate_dataset("antmaze-medium-stitch", tmp_path / "b", expert=path, **kw)[0])
    torch.manual_seed(1)
    other = save_ant_expert(make_sac_actor(num_cells=(16, 16)), tmp_path / "other.pt", hidden=(16, 16), env_steps=0)
    c = read_ogbench_file(generate_dataset("antmaze-medium-stitch", tmp_path / "c", expert=other, **kw)[0])
    np.testing.assert_array_equal(a["actions"], b["actions"])
    assert not np.allclose(a["actions"], c["actions"])
    np.testing.assert_array_equal(a["observations"][0], c["observations"][0])  # same start: only the policy differs
    first = next(p for p in load_ant_expert(path).parameters() if p.ndim == 2)
    assert first.shape[-1] == 29  # the expert reads the 27-D ant state without xy + the 2-D direction


@pytest.mark.parametrize("kwargs, match", [({"num_episodes": 0}, "num_episodes"), ({"episode_length": -1}, "episode_length"),
                                           ({"noise": float("nan")}, "noise")])
def test_bad_generation_config(tmp_path, kwargs, match):
    with pytest.raises(OGBenchInputError, match=match):
        generate_dataset("pointmaze-medium-navigate", tmp_path, progress=False, **kwargs)


def test_large_datasets_are_collected_on_disk_with_the_same_files(tmp_path):
    """Above spill_above_bytes the arrays are disk-backed (the 5M-transition explore datasets): the
    files are byte-for-byte the in-memory ones, and the temporary arrays are gone afterwards."""
    kw = dict(num_episodes=3, episode_length=30, workers=1, progress=False, seed=4)
    mem = generate_dataset("pointmaze-medium-explore", tmp_path / "mem", **kw)
    disk = generate_dataset("pointmaze-medium-explore", tmp_path / "disk", spill_above_bytes=0, **kw)
    for a, b in zip(mem, disk):
        with np.load(a) as x, np.load(b) as y:
            assert x.files == y.files
            for k in x.files:
                np.testing.assert_array_equal(x[k], y[k])
    assert json.loads(disk[0].with_suffix(".json").read_text())["disk_backed_arrays"] is True
    assert json.loads(mem[0].with_suffix(".json").read_text())["disk_backed_arrays"] is False
    assert sorted(p.name for p in (tmp_path / "disk").iterdir()) == sorted(p.name for p in (tmp_path / "mem").iterdir())


def test_an_interrupted_disk_backed_collection_leaves_nothing(tmp_path, monkeypatch):
    import torchrl_ebm.data.generation.generate as gen

    calls = []

    def failing(indices):
        calls.append(indices)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return original(indices)

    original = gen._collect_chunk
    monkeypatch.setattr(gen, "_collect_chunk", failing)
    with pytest.raises(KeyboardInterrupt):
        generate_dataset("pointmaze-medium-explore", tmp_path, num_episodes=40, episode_length=10, workers=1,
                         progress=False, spill_above_bytes=0)
    assert list(tmp_path.iterdir()) == []


_KILLED_GENERATION = """
import sys
import torchrl_ebm.data.generation.generate as gen
from pathlib import Path

original = gen._collect_chunk

def slow(indices):  # the second chunk never ends: the test kills the process there
    out = original(indices)
    if indices[0] > 0:
        Path(sys.argv[2]).write_text("collecting")
        import time
        time.sleep(60)
    return out

gen._collect_chunk = slow
gen.generate_dataset("pointmaze-medium-explore", sys.argv[1], num_episodes=40, episode_length=10, workers=1,
                     progress=False, spill_above_bytes=0)
"""


def _sigterm_mid_collection(script, out, ready, while_collecting=None):
    """Run ``script`` (one of the ``_KILLED_*`` programs) in a subprocess, wait until it writes ``ready``
    (its first chunk is done and the second is collecting), call ``while_collecting()`` if given, then send
    SIGTERM and check that the process exits with 128 + SIGTERM, as a shell reports a ``kill``."""
    import signal
    import subprocess
    import sys
    import time

    proc = subprocess.Popen([sys.executable, "-c", script, str(out), str(ready)])
    try:
        deadline = time.monotonic() + 120
        while not ready.exists():
            assert proc.poll() is None and time.monotonic() < deadline, "the generation did not start"
            time.sleep(0.05)
        if while_collecting is not None:
            while_collecting()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 128 + signal.SIGTERM
    finally:
        proc.kill()


def test_a_killed_disk_backed_collection_leaves_nothing(tmp_path):
    """SIGTERM (``kill``, a scheduler's limit) mid-collection: the disk-backed arrays go, the process exits 143."""
    out, ready = tmp_path / "data", tmp_path / "ready"

    def arrays_on_disk():
        assert any(p.name.startswith(".") for p in out.iterdir())  # the disk-backed arrays' folder

    _sigterm_mid_collection(_KILLED_GENERATION, out, ready, while_collecting=arrays_on_disk)
    assert list(out.iterdir()) == []


_POOLED_GENERATION = """
import sys
from torchrl_ebm.data.generation import generate_dataset
generate_dataset("pointmaze-medium-explore", sys.argv[1], num_episodes=400, episode_length=1000, workers=2,
                 progress=False, spill_above_bytes=0)
"""


def test_a_process_group_sigterm_of_a_pooled_collection_removes_its_arrays(tmp_path):
    """A scheduler's kill (SIGTERM to the process group) reaches the workers too: the disk-backed arrays still go."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "data"
    proc = subprocess.Popen([sys.executable, "-c", _POOLED_GENERATION, str(out)], start_new_session=True)
    try:
        deadline = time.monotonic() + 180
        while not (out.exists() and any(p.name.startswith(".") for p in out.iterdir())):
            assert proc.poll() is None and time.monotonic() < deadline, "the generation did not start"
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGTERM)
        deadline = time.monotonic() + 60
        while list(out.iterdir()) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert list(out.iterdir()) == []
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()


def test_in_memory_collection_makes_no_temporary_folder(tmp_path, monkeypatch):
    import torchrl_ebm.data.generation.generate as gen

    made = []
    real = gen.tempfile.TemporaryDirectory
    monkeypatch.setattr(gen.tempfile, "TemporaryDirectory", lambda *a, **k: made.append(k) or real(*a, **k))
    generate_dataset("pointmaze-medium-explore", tmp_path / "mem", num_episodes=2, episode_length=10, workers=1,
                     progress=False)
    assert made == []
    generate_dataset("pointmaze-medium-explore", tmp_path / "disk", num_episodes=2, episode_length=10, workers=1,
                     progress=False, spill_above_bytes=0)
    assert len(made) == 1 and made[0]["dir"] == tmp_path / "disk"
    assert not any(p.name.startswith(".") for p in (tmp_path / "disk").iterdir())


def _same_files(a: tuple, b: tuple) -> None:
    for x_path, y_path in zip(a, b, strict=True):
        with np.load(x_path) as x, np.load(y_path) as y:
            assert x.files == y.files
            for k in x.files:
                np.testing.assert_array_equal(x[k], y[k])


def test_a_resumable_collection_interrupted_continues_to_the_files_of_an_uninterrupted_one(tmp_path, monkeypatch):
    """resume=True: an interrupted disk-backed collection keeps its finished episodes; the next call collects
    only the others and writes the same files as a collection that was never interrupted."""
    import torchrl_ebm.data.generation.generate as gen

    kw = dict(num_episodes=40, episode_length=10, workers=1, progress=False, spill_above_bytes=0, seed=3)
    ref = generate_dataset("pointmaze-medium-explore", tmp_path / "ref", **kw)
    calls, original = [], gen._collect_chunk

    def failing(indices):  # 44 episodes in chunks of 11: the third chunk is interrupted
        calls.append(list(indices))
        if len(calls) == 3:
            raise KeyboardInterrupt
        return original(indices)

    monkeypatch.setattr(gen, "_collect_chunk", failing)
    out = tmp_path / "data"
    with pytest.raises(KeyboardInterrupt):
        generate_dataset("pointmaze-medium-explore", out, resume=True, save_every_seconds=1e9, **kw)
    partial = out / ".pointmaze-medium-explore-v0-partial"
    assert sorted(p.name for p in out.iterdir()) == [partial.name, partial.name + ".lock"]  # no dataset file
    with np.load(partial / "progress.npz") as p:
        assert p["done"].tolist() == [True] * 22 + [False] * 22  # recorded on the interruption itself

    # other settings are refused by name, the folder kept
    with pytest.raises(OGBenchInputError, match="other settings.*seed: 3 there, 4 now"):
        generate_dataset("pointmaze-medium-explore", out, resume=True, **{**kw, "seed": 4})
    assert partial.is_dir()

    calls.clear()
    got = generate_dataset("pointmaze-medium-explore", out, resume=True, **kw)
    assert sorted(i for c in calls for i in c) == list(range(22, 44))  # only the episodes not yet done
    _same_files(ref, got)
    meta = json.loads(got[0].with_suffix(".json").read_text())
    assert meta["resumed_from_episodes"] == 22 and meta["disk_backed_arrays"] is True
    from torchrl_ebm.cpu import machine_info  # where and when: the record's times hold on that machine

    assert meta["machine"] == machine_info() and meta["generated_at"].endswith("Z") and "code" in meta
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in (tmp_path / "ref").iterdir())


def test_a_damaged_or_stale_kept_collection_is_a_clear_error_and_overwrite_starts_again(tmp_path, monkeypatch):
    import torchrl_ebm.data.generation.generate as gen

    kw = dict(num_episodes=40, episode_length=10, workers=1, progress=False, spill_above_bytes=0)
    original = gen._collect_chunk

    def failing(indices):
        if indices[0] > 0:
            raise KeyboardInterrupt
        return original(indices)

    monkeypatch.setattr(gen, "_collect_chunk", failing)
    with pytest.raises(KeyboardInterrupt):
        generate_dataset("pointmaze-medium-explore", tmp_path, resume=True, **kw)
    monkeypatch.setattr(gen, "_collect_chunk", original)
    partial = tmp_path / ".pointmaze-medium-explore-v0-partial"
    with open(partial / "qpos.bin", "r+b") as f:
        f.truncate(8)
    with pytest.raises(OGBenchInputError, match="qpos.bin: missing or not"):
        generate_dataset("pointmaze-medium-explore", tmp_path, resume=True, **kw)
    with open(partial / "qpos.bin", "r+b") as f:  # its size back: now the record is what is damaged
        f.truncate(44 * 11 * 2 * 4)
    (partial / "progress.npz").write_bytes(b"not an npz")
    with pytest.raises(OGBenchInputError, match="progress.npz: unreadable"):
        generate_dataset("pointmaze-medium-explore", tmp_path, resume=True, **kw)
    settings = json.loads((partial / "settings.json").read_text())
    (partial / "settings.json").write_text(json.dumps({k: v for k, v in settings.items() if k != "fields"}))
    with pytest.raises(OGBenchInputError, match="unreadable settings.json"):
        generate_dataset("pointmaze-medium-explore", tmp_path, resume=True, **kw)
    ref = generate_dataset("pointmaze-medium-explore", tmp_path / "ref", **kw)
    got = generate_dataset("pointmaze-medium-explore", tmp_path, resume=True, overwrite=True, **kw)
    _same_files(ref, got)
    assert not partial.exists()
    assert json.loads(got[0].with_suffix(".json").read_text())["resumed_from_episodes"] == 0


_KILLED_RESUMABLE = _KILLED_GENERATION.replace("spill_above_bytes=0)", "spill_above_bytes=0, resume=True, seed=2)")


def test_a_killed_resumable_collection_keeps_its_episodes_and_continues(tmp_path):
    """SIGTERM mid-collection with resume=True: the process exits 143, the finished chunk is kept, and a
    later call writes the files an uninterrupted collection writes."""
    assert "resume=True" in _KILLED_RESUMABLE
    out, ready = tmp_path / "data", tmp_path / "ready"
    _sigterm_mid_collection(_KILLED_RESUMABLE, out, ready)
    partial = out / ".pointmaze-medium-explore-v0-partial"
    with np.load(partial / "progress.npz") as p:
        kept = int(p["done"].sum())
    assert 0 < kept < 44
    kw = dict(num_episodes=40, episode_length=10, workers=1, progress=False, spill_above_bytes=0, seed=2)
    got = generate_dataset("pointmaze-medium-explore", out, resume=True, **kw)
    _same_files(generate_dataset("pointmaze-medium-explore", tmp_path / "ref", **kw), got)
    assert json.loads(got[0].with_suffix(".json").read_text())["resumed_from_episodes"] == kept
    assert not partial.exists()


def test_a_resumable_collection_interrupted_while_writing_its_files_only_writes_them_again(tmp_path, monkeypatch):
    import torchrl_ebm.data.generation.generate as gen

    kw = dict(num_episodes=40, episode_length=10, workers=1, progress=False, spill_above_bytes=0)
    original_save, calls = gen._atomic_savez, []

    def failing_val(path, arrays):
        if path.name.endswith("-val.npz"):
            raise KeyboardInterrupt
        original_save(path, arrays)

    monkeypatch.setattr(gen, "_atomic_savez", failing_val)
    with pytest.raises(KeyboardInterrupt):
        generate_dataset("pointmaze-medium-explore", tmp_path, resume=True, **kw)
    partial = tmp_path / ".pointmaze-medium-explore-v0-partial"
    with np.load(partial / "progress.npz") as p:
        assert p["done"].all()
    monkeypatch.setattr(gen, "_atomic_savez", original_save)
    original_collect = gen._collect_chunk
    monkeypatch.setattr(gen, "_collect_chunk", lambda i: calls.append(i) or original_collect(i))
    got = generate_dataset("pointmaze-medium-explore", tmp_path, resume=True, **kw)
    assert calls == [] and not partial.exists()
    _same_files(generate_dataset("pointmaze-medium-explore", tmp_path / "ref", **kw), got)


def test_a_second_resumable_collection_waits_for_the_first_and_finds_its_files(tmp_path, monkeypatch):
    """Two collections of one dataset (two pipeline seeds on one task): the second waits for the first's lock,
    then returns the files the first wrote, collecting nothing."""
    import threading

    import torchrl_ebm.data.generation.generate as gen

    kw = dict(num_episodes=40, episode_length=10, workers=1, progress=False, spill_above_bytes=0)
    got, calls = {}, []
    with gen._locked(tmp_path / ".pointmaze-medium-explore-v0-partial.lock", "the first collection"):
        second = threading.Thread(target=lambda: got.update(
            paths=generate_dataset("pointmaze-medium-explore", tmp_path, resume=True, **kw)))
        second.start()
        second.join(1.0)
        assert second.is_alive()  # waiting for the lock
        first = generate_dataset("pointmaze-medium-explore", tmp_path, **kw)
        original = gen._collect_chunk
        monkeypatch.setattr(gen, "_collect_chunk", lambda i: calls.append(i) or original(i))
    second.join(60)
    assert not second.is_alive() and got["paths"] == first and calls == []


_HARD_KILLED = """
import os, sys, signal
import torchrl_ebm.data.generation.generate as gen

original = gen._collect_chunk

def kill_on_third(indices):  # SIGKILL: no handler runs, only the periodic record can have kept anything
    if indices[0] >= 22:
        os.kill(os.getpid(), signal.SIGKILL)
    return original(indices)

gen._collect_chunk = kill_on_third
gen.generate_dataset("pointmaze-medium-explore", sys.argv[1], num_episodes=40, episode_length=10, workers=1,
                     progress=False, spill_above_bytes=0, resume=True, save_every_seconds=0)
"""


def test_a_hard_killed_resumable_collection_keeps_what_its_last_record_holds(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "data"
    proc = subprocess.run([sys.executable, "-c", _HARD_KILLED, str(out)], timeout=120)
    assert proc.returncode == -9
    with np.load(out / ".pointmaze-medium-explore-v0-partial" / "progress.npz") as p:
        assert p["done"].tolist() == [True] * 22 + [False] * 22  # recorded after each chunk (save_every_seconds=0)
    kw = dict(num_episodes=40, episode_length=10, workers=1, progress=False, spill_above_bytes=0)
    got = generate_dataset("pointmaze-medium-explore", out, resume=True, **kw)
    _same_files(generate_dataset("pointmaze-medium-explore", tmp_path / "ref", **kw), got)
