"""Every kind of bad dataset file gets an OGBenchInputError naming the file and field."""
import numpy as np
import pytest

from torchrl_ebm import get_task, OGBenchInputError
from torchrl_ebm.data import OGBenchExperienceReplay, read_ogbench_file

TASK = get_task("pointmaze-medium-navigate")


def _arrays(episodes=3, rows=5, ob_dim=2):
    n = episodes * rows
    terminals = np.zeros(n, dtype=bool)
    terminals[rows - 1 :: rows] = True
    return {
        "observations": np.random.default_rng(0).normal(size=(n, ob_dim)).astype(np.float32),
        "actions": np.zeros((n, 2), np.float32),
        "terminals": terminals,
        "qpos": np.zeros((n, 2), np.float32),
        "qvel": np.zeros((n, 2), np.float32),
    }


def _write(path, arrays):
    np.savez_compressed(path, **arrays)
    return path


def test_good_file_roundtrip(tmp_path):
    out = read_ogbench_file(_write(tmp_path / "ok.npz", _arrays()), TASK)
    assert out["observations"].shape == (15, 2) and out["terminals"].dtype == bool


def test_missing_file(tmp_path):
    with pytest.raises(OGBenchInputError, match="not found"):
        read_ogbench_file(tmp_path / "nope.npz")


def test_not_a_zip(tmp_path):
    p = tmp_path / "junk.npz"
    p.write_bytes(b"this is not an npz archive at all" * 10)
    with pytest.raises(OGBenchInputError, match="junk.npz"):
        read_ogbench_file(p)


def test_truncated_file(tmp_path):
    p = _write(tmp_path / "full.npz", _arrays(episodes=50, rows=100))
    cut = tmp_path / "cut.npz"
    cut.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    with pytest.raises(OGBenchInputError, match="cut.npz"):
        read_ogbench_file(cut)


def test_corrupt_member(tmp_path):
    p = _write(tmp_path / "c.npz", _arrays(episodes=50, rows=100))
    raw = bytearray(p.read_bytes())
    mid = len(raw) // 3
    raw[mid : mid + 200] = bytes(200)  # zero out a block inside a compressed member
    p.write_bytes(bytes(raw))
    with pytest.raises(OGBenchInputError, match="c.npz"):
        read_ogbench_file(p)


def test_missing_key(tmp_path):
    a = _arrays()
    del a["actions"]
    with pytest.raises(OGBenchInputError, match="missing required key.*actions"):
        read_ogbench_file(_write(tmp_path / "k.npz", a))


def test_mismatched_lengths(tmp_path):
    a = _arrays()
    a["actions"] = a["actions"][:-2]
    with pytest.raises(OGBenchInputError, match="'actions' has 13 rows but 'observations' has 15"):
        read_ogbench_file(_write(tmp_path / "m.npz", a))


def test_wrong_rank(tmp_path):
    a = _arrays()
    a["terminals"] = a["terminals"][:, None]
    with pytest.raises(OGBenchInputError, match="'terminals' has shape"):
        read_ogbench_file(_write(tmp_path / "r.npz", a))


def test_observation_size_does_not_match_task(tmp_path):
    with pytest.raises(OGBenchInputError, match="size 29.*2-D observations"):
        read_ogbench_file(_write(tmp_path / "o.npz", _arrays(ob_dim=29)), TASK)


@pytest.mark.parametrize("field, value", [("observations", np.nan), ("actions", np.inf), ("qvel", -np.inf)])
def test_non_finite_values(tmp_path, field, value):
    a = _arrays()
    a[field][7, 0] = value
    with pytest.raises(OGBenchInputError, match=f"'{field}' contains NaN/inf in 1 row.*row 7"):
        read_ogbench_file(_write(tmp_path / "n.npz", a))


def test_actions_outside_the_action_bounds(tmp_path):
    a = _arrays()
    a["actions"] = np.full_like(a["actions"], 0.5) * 50  # every action x 50
    with pytest.raises(OGBenchInputError, match=r"'actions' leaves the action bounds \[-1, 1\] in 15 row.*25"):
        read_ogbench_file(_write(tmp_path / "a.npz", a))
    a["actions"] = np.ones_like(a["actions"])  # on the bound: fine
    read_ogbench_file(_write(tmp_path / "b.npz", a))


def test_a_scaled_dataset_leaves_no_cache(tmp_path):
    a = _arrays()
    a["actions"][4] = 3.0
    _write(tmp_path / "pointmaze-medium-navigate-v0.npz", a)
    with pytest.raises(OGBenchInputError, match="action bounds"):
        OGBenchExperienceReplay("pointmaze-medium-navigate", data_dir=tmp_path, root=tmp_path / "cache")
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").iterdir())


def test_unfinished_last_trajectory(tmp_path):
    a = _arrays()
    a["terminals"][-1] = False
    with pytest.raises(OGBenchInputError, match="last row"):
        read_ogbench_file(_write(tmp_path / "t.npz", a))


def test_single_row_trajectory(tmp_path):
    a = _arrays()
    a["terminals"][5] = True  # row 5 starts trajectory 1; now it also ends it
    with pytest.raises(OGBenchInputError, match="single row"):
        read_ogbench_file(_write(tmp_path / "s.npz", a))


def test_dataset_with_missing_source_explains_how_to_generate(tmp_path):
    with pytest.raises(OGBenchInputError, match="generate_dataset.py task=pointmaze-large-stitch"):
        OGBenchExperienceReplay("pointmaze-large-stitch", data_dir=tmp_path, root=tmp_path / "cache")
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").iterdir())


def test_dataset_bad_file_leaves_no_cache(tmp_path):
    a = _arrays()
    a["observations"][3, 1] = np.nan
    _write(tmp_path / "pointmaze-medium-navigate-v0.npz", a)
    with pytest.raises(OGBenchInputError, match="NaN"):
        OGBenchExperienceReplay("pointmaze-medium-navigate", data_dir=tmp_path, root=tmp_path / "cache")
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").iterdir())


def test_dataset_bad_arguments(tmp_path):
    with pytest.raises(OGBenchInputError, match="split"):
        OGBenchExperienceReplay("pointmaze-medium-navigate", split="test", data_dir=tmp_path)
    with pytest.raises(OGBenchInputError, match="unknown task"):
        OGBenchExperienceReplay("pointmaze-tiny-navigate", data_dir=tmp_path)
