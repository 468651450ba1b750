import os

import numpy as np
import ogbench
import torch
from torchrl.data import SamplerWithoutReplacement
from torchrl.data.datasets import load_dataset

import torchrl_ebm.data  # noqa: F401  (registers the "ogbench" prefix)
from torchrl_ebm.data import OGBenchExperienceReplay


def test_ted_layout_matches_ogbench_loader(small_navigate, data_dir, tmp_path):
    train_path, _ = small_navigate
    ds = OGBenchExperienceReplay("pointmaze-medium-navigate", data_dir=data_dir, root=tmp_path)
    ref = ogbench.load_dataset(str(train_path), add_info=True)
    td = ds[:]
    assert len(ds) == 20 * 200
    np.testing.assert_array_equal(td["observation"].numpy(), ref["observations"])
    np.testing.assert_array_equal(td["next", "observation"].numpy(), ref["next_observations"])
    np.testing.assert_array_equal(td["action"].numpy(), ref["actions"])
    np.testing.assert_array_equal(td["qpos"].numpy(), ref["qpos"])
    np.testing.assert_array_equal(td["next", "truncated"].squeeze(-1).numpy(), ref["terminals"].astype(bool))
    assert torch.equal(td["next", "done"], td["next", "truncated"])
    assert not td["next", "terminated"].any()
    assert td["next", "done"].shape == (4000, 1) and td["next", "done"].dtype == torch.bool
    # trajectory bookkeeping
    assert torch.equal(td["traj_id"], torch.arange(20).repeat_interleave(200))
    assert torch.equal(td["step_index"], torch.arange(200).repeat(20))
    # a transition's next observation is the following transition's observation inside a trajectory
    inside = ~td["next", "done"].squeeze(-1)[:-1]
    assert torch.equal(td["next", "observation"][:-1][inside], td["observation"][1:][inside])


def test_val_split_and_cache_reuse(small_navigate, data_dir, tmp_path):
    val = OGBenchExperienceReplay("pointmaze-medium-navigate", split="val", data_dir=data_dir, root=tmp_path)
    assert len(val) == 2 * 200
    cache = val.data_path
    assert cache.name == "pointmaze-medium-navigate-v0-val" and cache.is_dir()
    mtime = os.stat(cache).st_mtime_ns
    again = OGBenchExperienceReplay("pointmaze-medium-navigate", split="val", data_dir=data_dir, root=tmp_path)
    assert os.stat(again.data_path).st_mtime_ns == mtime  # reused, not rebuilt
    assert torch.equal(again[:]["observation"], val[:]["observation"])


def test_cache_is_rebuilt_when_source_changes(tmp_path):
    from torchrl_ebm.data import generate_dataset

    kw = dict(num_episodes=2, episode_length=10, workers=1, progress=False)
    generate_dataset("pointmaze-medium-navigate", tmp_path / "d", seed=0, **kw)
    a = OGBenchExperienceReplay("pointmaze-medium-navigate", data_dir=tmp_path / "d", root=tmp_path / "c")[:]
    generate_dataset("pointmaze-medium-navigate", tmp_path / "d", seed=1, overwrite=True, **kw)
    b = OGBenchExperienceReplay("pointmaze-medium-navigate", data_dir=tmp_path / "d", root=tmp_path / "c")[:]
    assert not torch.equal(a["observation"], b["observation"])


def test_sampling_and_torchrl_registry(small_navigate, data_dir, tmp_path):
    ds = load_dataset(
        "ogbench:pointmaze-medium-navigate", data_dir=data_dir, root=tmp_path, batch_size=64,
        sampler=SamplerWithoutReplacement(drop_last=True),
    )
    assert isinstance(ds, OGBenchExperienceReplay)
    batch = ds.sample()
    assert batch["observation"].shape == (64, 2) and batch["next", "truncated"].shape == (64, 1)
    assert batch["observation"].dtype == torch.float32


def test_generate_if_missing(tmp_path, monkeypatch):
    import torchrl_ebm.data.dataset as dataset_module

    calls = []

    def fake_generate(task, data_dir):
        calls.append(task.name)
        from torchrl_ebm.data.generation import generate_dataset

        return generate_dataset(task, data_dir, num_episodes=2, episode_length=5, workers=1, progress=False)

    monkeypatch.setattr(dataset_module, "generate_dataset", fake_generate)
    ds = OGBenchExperienceReplay("pointmaze-giant-stitch", data_dir=tmp_path, root=tmp_path / "c", generate_if_missing=True)
    assert calls == ["pointmaze-giant-stitch"] and len(ds) == 10
