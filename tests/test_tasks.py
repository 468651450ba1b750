import pytest

from torchrl_ebm import get_task, list_tasks, OGBenchInputError


def test_parse_with_and_without_version():
    a = get_task("pointmaze-medium-navigate")
    b = get_task("pointmaze-medium-navigate-v0")
    assert a == b
    assert a.env_id == "pointmaze-medium-v0"
    assert a.dataset_id == "pointmaze-medium-navigate-v0"
    assert (a.observation_dim, a.action_dim, a.goal_tolerance) == (2, 2, 1.0)


@pytest.mark.parametrize(
    "name, episodes, length, noise",
    [
        ("pointmaze-medium-navigate", 1000, 1000, 0.5),
        ("pointmaze-large-navigate", 1000, 1000, 0.5),
        ("pointmaze-giant-navigate", 500, 2000, 0.5),
        ("pointmaze-giant-stitch", 5000, 200, 0.5),
        ("antmaze-large-navigate", 1000, 1000, 0.2),
        ("antmaze-medium-explore", 10000, 500, 1.0),
    ],
)
def test_collection_settings_match_ogbench(name, episodes, length, noise):
    task = get_task(name)
    assert (task.num_episodes, task.episode_length, task.action_noise) == (episodes, length, noise)


def test_official_flags():
    assert get_task("antmaze-large-explore").official
    assert not get_task("pointmaze-medium-explore").official
    assert "pointmaze-medium-explore" not in list_tasks(official_only=True)
    assert len(list_tasks()) == 18


@pytest.mark.parametrize("bad", ["pointmaze-huge-navigate", "cheetah-run", "pointmaze-medium", "", 3])
def test_unknown_task_names_raise(bad):
    with pytest.raises(OGBenchInputError, match="task"):
        get_task(bad)


@pytest.mark.parametrize("name", ["pointmaze-medium-navigate", "antmaze-medium-navigate"])
def test_making_an_env_leaves_no_descriptor_and_no_file(name, tmp_path, monkeypatch):
    """OGBench's MazeEnv leaks mkstemp's descriptor and its maze .xml; make_gym_env closes and removes them."""
    import os
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # the xml files land here
    task = get_task(name)
    fds = len(os.listdir("/proc/self/fd"))
    envs = [task.make_gym_env() for _ in range(3)]
    for env in envs:  # the model was read: the envs run without their file
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.close()
    assert list(tmp_path.iterdir()) == []
    assert len(os.listdir("/proc/self/fd")) <= fds
    assert tempfile.mkstemp.__module__ == "tempfile"  # the stand-in is gone
