"""train_hilp_seeds: S seeds in one vmapped run give each seed the numbers of its own train_hilp run."""
import json
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
sys.path.insert(0, str(RECIPES))

from hilp import load_hilp_model, train_hilp  # noqa: E402
from hilp_seeds import train_hilp_seeds  # noqa: E402

from torchrl_ebm import OGBenchInputError  # noqa: E402

TINY = ["size=tiny", "train.steps=12", "train.log_interval=4", "train.val_interval=0", "train.checkpoint_interval=6",
        "eval.episodes_per_task=1", "eval.max_episode_steps=5", "eval.correlation_states=200", "logger.backend="]


def _cfg(name, data_dir, tmp_path, *overrides):
    with initialize_config_dir(config_dir=str(RECIPES / "config"), version_base="1.3"):
        return compose(name, overrides=[f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}",
                                        "data.generate_if_missing=false", *TINY, *overrides])


def test_each_seed_equals_its_separate_run(small_navigate, data_dir, tmp_path):
    out = train_hilp_seeds(_cfg("train_hilp_seeds", data_dir, tmp_path, "seeds=[0,3]"), tmp_path / "stack",
                           progress=False)
    assert set(out) == {0, 3}
    for s in (0, 3):
        train_hilp(_cfg("train_hilp", data_dir, tmp_path, f"seed={s}"), tmp_path / f"single{s}", progress=False)
        stacked = load_hilp_model(tmp_path / "stack" / f"seed{s}" / "hilp_model.pt")
        single = load_hilp_model(tmp_path / f"single{s}" / "hilp_model.pt")
        for part in ("encoder", "actor"):
            a, b = stacked[part].state_dict(), single[part].state_dict()
            assert a.keys() == b.keys()
            for k in a:
                torch.testing.assert_close(a[k], b[k], rtol=1e-4, atol=1e-5, msg=f"seed {s} {part} {k}")
        saved = json.loads((tmp_path / "stack" / f"seed{s}" / "results.json").read_text())
        assert saved["seed"] == s and saved["trained_with"]["seed_stack"] == [0, 3]
        # evaluated from the seed's own RNG stream: the same states as its separate run
        alone = json.loads((tmp_path / f"single{s}" / "results.json").read_text())
        assert saved["final"]["latent_maze_correlation"]["spearman"] == pytest.approx(
            alone["final"]["latent_maze_correlation"]["spearman"], abs=1e-3)
    # the two seeds really differ
    w0 = load_hilp_model(tmp_path / "stack" / "seed0" / "hilp_model.pt")["encoder"].state_dict()
    w3 = load_hilp_model(tmp_path / "stack" / "seed3" / "hilp_model.pt")["encoder"].state_dict()
    assert any(not torch.equal(w0[k], w3[k]) for k in w0)


def test_resume_and_bad_seeds(small_navigate, data_dir, tmp_path):
    straight = train_hilp_seeds(_cfg("train_hilp_seeds", data_dir, tmp_path, "seeds=[1,2]"), tmp_path / "a",
                                progress=False)
    assert train_hilp_seeds(_cfg("train_hilp_seeds", data_dir, tmp_path, "seeds=[1,2]", "train.stop_after=6"),
                            tmp_path / "b", progress=False) == {"stopped_at": 6}
    resumed = train_hilp_seeds(_cfg("train_hilp_seeds", data_dir, tmp_path, "seeds=[1,2]"), tmp_path / "b",
                               progress=False)
    for s in (1, 2):
        a = load_hilp_model(tmp_path / "a" / f"seed{s}" / "hilp_model.pt")["encoder"].state_dict()
        b = load_hilp_model(tmp_path / "b" / f"seed{s}" / "hilp_model.pt")["encoder"].state_dict()
        for k in a:
            torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)
    assert straight[1]["steps"] == resumed[1]["steps"] == 12
    with pytest.raises(OGBenchInputError, match="distinct"):
        train_hilp_seeds(_cfg("train_hilp_seeds", data_dir, tmp_path, "seeds=[1,1]"), tmp_path / "c", progress=False)
