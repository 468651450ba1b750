"""The smoke pipeline end to end: every artifact exists and parses; a re-run skips finished stages."""
import json
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
sys.path.insert(0, str(RECIPES))

from pipeline import run_pipeline  # noqa: E402

from torchrl_ebm.errors import OGBenchInputError  # noqa: E402


def test_smoke_pipeline(tmp_path):
    with initialize_config_dir(config_dir=str(RECIPES / "config"), version_base="1.3"):
        cfg = compose("pipeline_smoke", overrides=[f"data_dir={tmp_path / 'data'}", f"cache_dir={tmp_path / 'cache'}"])
        results = run_pipeline(cfg, tmp_path / "run", progress=False)
        run = tmp_path / "run"
        saved = json.loads((run / "results.json").read_text())
        assert saved == json.loads(json.dumps(results))
        assert set(saved["evaluation"]) == {"ebm", "hilp"}
        for method in ("ebm", "hilp"):
            assert set(saved["evaluation"][method]["per_task"]) == {f"task{k}" for k in range(1, 6)}
        report = (run / "report.md").read_text()
        assert "| EBM planner |" in report and "| HILP |" in report
        for name in ("energy_landscape", "latent_plan", "latent_distance", "hilp_curves", "ebm_curves"):
            png = run / "figures" / f"{name}.png"
            assert png.read_bytes()[:4] == b"\x89PNG" and f"figures/{name}.png" in report
        assert (run / "hilp" / "hilp_model.pt").exists() and (run / "ebm" / "ebm_model.pt").exists()
        # a second run finds every stage finished and only redraws the figures and the report
        mtime = (run / "ebm" / "ebm_model.pt").stat().st_mtime_ns
        again = run_pipeline(cfg, run, progress=False)
        assert (run / "ebm" / "ebm_model.pt").stat().st_mtime_ns == mtime
        assert again["wall_seconds"]["hilp"] < 1.0 and again["wall_seconds"]["ebm"] < 1.0
        assert saved["size"] == "tiny" and saved["config"]["hilp"]["train"]["steps"] == 20
        # a finished stage is not silently reused under another config
        changed = compose("pipeline_smoke", overrides=[f"data_dir={tmp_path / 'data'}",
                                                       f"cache_dir={tmp_path / 'cache'}", "size.batch_size=32"])
        assert changed.size.batch_size == 32
        with pytest.raises(OGBenchInputError, match="different config"):
            run_pipeline(changed, run, progress=False)
        # an energy model is never reused on top of a retrained HILP model
        (run / "hilp" / "hilp_model.pt").unlink()
        with pytest.raises(OGBenchInputError, match="previous HILP model"):
            run_pipeline(cfg, run, progress=False)


def test_pipeline_config_overrides_size_steps_and_sweep_layout():
    with initialize_config_dir(config_dir=str(RECIPES / "config"), version_base="1.3"):
        cfg = compose("pipeline", overrides=["size=paper", 'hilp_overrides=["train.steps=7"]'],
                      return_hydra_config=True)
        assert cfg.size.name == "paper" and cfg.size.pipeline_hilp_steps == 1_000_000
        assert list(cfg.hilp_overrides) == ["train.steps=7"]
        assert cfg.hydra.sweep.dir == "outputs/pipeline"
        default = compose("pipeline")
        assert default.size.name == "cpu" and default.size.pipeline_hilp_steps == 30000 and default.data_seed == 0


def test_unavailable_device_is_a_clear_error():
    import torch
    from common import resolve_device

    assert resolve_device("cpu") == torch.device("cpu")
    with pytest.raises(OGBenchInputError, match="not a torch device"):
        resolve_device("gpu0")
    if not torch.cuda.is_available():
        with pytest.raises(OGBenchInputError, match="CUDA is not available"):
            resolve_device("cuda")
