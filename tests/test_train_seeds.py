"""Several seeds through the same trainer (seeds=[...]): one vmapped SeedStack run gives each seed the numbers
of its own single-seed run."""
import json

import pytest
import torch

from torchrl_ebm import OGBenchInputError
from torchrl_ebm.agents import load_agent
from torchrl_ebm.trainers import train

TINY = ["agent=hilp", "size=tiny", "train.steps=12", "train.log_interval=4", "train.val_interval=0",
        "train.checkpoint_interval=6", "eval.episodes_per_task=1", "eval.max_episode_steps=5",
        "agent.eval.correlation_states=200", "logger.backend="]


@pytest.fixture
def cfg(compose_cfg, data_dir, tmp_path):
    return lambda *overrides: compose_cfg("train", [f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}",
                                                    "data.generate_if_missing=false", *TINY, *overrides])


def test_each_seed_equals_its_separate_run(small_navigate, cfg, tmp_path):
    out = train(cfg("seeds=[0,3]"), tmp_path / "stack", progress=False)
    assert set(out) == {0, 3}
    for s in (0, 3):
        train(cfg(f"seed={s}"), tmp_path / f"single{s}", progress=False)
        stacked = load_agent(tmp_path / "stack" / f"seed{s}" / "hilp_model.pt").state_dict()
        single = load_agent(tmp_path / f"single{s}" / "hilp_model.pt").state_dict()
        assert stacked.keys() == single.keys()
        for k in stacked:
            torch.testing.assert_close(stacked[k], single[k], rtol=1e-4, atol=1e-5, msg=f"seed {s} {k}")
        saved = json.loads((tmp_path / "stack" / f"seed{s}" / "results.json").read_text())
        assert saved["seed"] == s and saved["trained_with"]["seed_stack"] == [0, 3]
        # evaluated from the seed's own RNG stream: the same states as its separate run
        alone = json.loads((tmp_path / f"single{s}" / "results.json").read_text())
        assert saved["final"]["latent_maze_correlation"]["spearman"] == pytest.approx(
            alone["final"]["latent_maze_correlation"]["spearman"], abs=1e-3)
    # the two seeds really differ
    w0 = load_agent(tmp_path / "stack" / "seed0" / "hilp_model.pt").encoder.state_dict()
    w3 = load_agent(tmp_path / "stack" / "seed3" / "hilp_model.pt").encoder.state_dict()
    assert any(not torch.equal(w0[k], w3[k]) for k in w0)


def test_resume_and_bad_seeds(small_navigate, cfg, tmp_path):
    straight = train(cfg("seeds=[1,2]"), tmp_path / "a", progress=False)
    assert train(cfg("seeds=[1,2]", "train.stop_after=6"), tmp_path / "b", progress=False) == {"stopped_at": 6}
    resumed = train(cfg("seeds=[1,2]"), tmp_path / "b", progress=False)
    for s in (1, 2):
        a = load_agent(tmp_path / "a" / f"seed{s}" / "hilp_model.pt").encoder.state_dict()
        b = load_agent(tmp_path / "b" / f"seed{s}" / "hilp_model.pt").encoder.state_dict()
        for k in a:
            torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)
    assert straight[1]["steps"] == resumed[1]["steps"] == 12
    with pytest.raises(OGBenchInputError, match="distinct"):
        train(cfg("seeds=[1,1]"), tmp_path / "c", progress=False)


def test_an_agent_whose_loss_draws_random_numbers_is_refused(cfg, compose_cfg, tmp_path):
    c = compose_cfg("train", ["agent=ebm", "agent.hilp_checkpoint=x.pt", "task=pointmaze-medium-navigate",
                              "seeds=[0,1]"])
    with pytest.raises(OGBenchInputError, match="cannot train several seeds as one vmapped model"):
        train(c, tmp_path / "d", progress=False)
    assert not (tmp_path / "d").exists()
