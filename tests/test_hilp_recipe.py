"""The HILP recipe at tiny size: end to end, resume equivalence, the paper config, evaluate.py."""
import json
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
sys.path.insert(0, str(RECIPES))

from evaluate import run_evaluation  # noqa: E402
from hilp import load_hilp_model, train_hilp  # noqa: E402

from torchrl_ebm import OGBenchInputError  # noqa: E402


def _cfg(data_dir, tmp_path, *overrides, name="train_hilp"):
    with initialize_config_dir(config_dir=str(RECIPES / "config"), version_base="1.3"):
        return compose(name, overrides=[
            f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}", "data.generate_if_missing=false",
            *overrides,
        ])


TINY = ["size=tiny", "train.log_interval=5", "train.val_interval=5", "train.val_batches=1",
        "train.checkpoint_interval=10", "eval.episodes_per_task=1", "eval.max_episode_steps=20",
        "eval.correlation_states=500", "logger.backend=csv"]


def test_tiny_end_to_end(small_navigate, data_dir, tmp_path):
    cfg = _cfg(data_dir, tmp_path, *TINY, "eval.planning=true", "eval.planning_states=200")
    results = train_hilp(cfg, tmp_path / "run", progress=False)
    run = tmp_path / "run"
    for f in ("config.yaml", "results.json", "hilp_model.pt", "checkpoints/last.pt"):
        assert (run / f).exists(), f
    saved = json.loads((run / "results.json").read_text())
    assert saved["steps"] == 20 and set(saved["final"]) == {"hilp", "hilp_plan", "latent_maze_correlation"}
    assert 0.0 <= saved["final"]["hilp"]["overall"] <= 1.0
    assert -1.0 <= saved["final"]["latent_maze_correlation"]["spearman"] <= 1.0
    scalars = run / "logs" / "scalars"
    assert (scalars / "loss_hilbert.csv").exists() and (scalars / "val" / "loss_hilbert.csv").exists()
    model = load_hilp_model(run / "hilp_model.pt")
    assert model["step"] == 20 and model["task"] == "pointmaze-medium-navigate"
    assert results["final"]["hilp"]["per_task"].keys() == {f"task{k}" for k in range(1, 6)}


def test_resume_gives_the_same_numbers(small_navigate, data_dir, tmp_path):
    common = [*TINY, "train.steps=20", "train.val_interval=0"]
    straight = tmp_path / "straight"
    train_hilp(_cfg(data_dir, tmp_path, *common), straight, progress=False)
    resumed = tmp_path / "resumed"
    out = train_hilp(_cfg(data_dir, tmp_path, *common, "train.stop_after=10"), resumed, progress=False)
    assert out == {"stopped_at": 10} and not (resumed / "hilp_model.pt").exists()
    train_hilp(_cfg(data_dir, tmp_path, *common), resumed, progress=False)
    a = torch.load(straight / "checkpoints" / "last.pt", weights_only=False)
    b = torch.load(resumed / "checkpoints" / "last.pt", weights_only=False)
    assert a["step"] == b["step"] == 20
    for key in ("hilbert_loss", "skill_loss"):
        for name, tensor in a[key].items():
            torch.testing.assert_close(tensor, b[key][name], rtol=0, atol=0, msg=f"{key}.{name}")


def test_resume_refuses_a_different_config(small_navigate, data_dir, tmp_path):
    run = tmp_path / "run"
    train_hilp(_cfg(data_dir, tmp_path, *TINY, "train.stop_after=10"), run, progress=False)
    with pytest.raises(OGBenchInputError, match="different config"):
        train_hilp(_cfg(data_dir, tmp_path, *TINY, "optim.lr=1e-3"), run, progress=False)


def test_paper_config_runs_a_few_steps(small_navigate, data_dir, tmp_path):
    cfg = _cfg(data_dir, tmp_path, "size=paper", "train.steps=2", "train.val_interval=0", "eval.interval=0",
               "train.stop_after=1", "logger.backend=")
    assert cfg.train.batch_size == 1024 and list(cfg.model.hidden) == [512, 512, 512]
    assert train_hilp(cfg, tmp_path / "paper", progress=False) == {"stopped_at": 1}


def test_evaluate_recipe(small_navigate, data_dir, tmp_path):
    train_hilp(_cfg(data_dir, tmp_path, *TINY), tmp_path / "run", progress=False)
    with initialize_config_dir(config_dir=str(RECIPES / "config"), version_base="1.3"):
        cfg = compose("evaluate", overrides=[f"checkpoint={tmp_path / 'run' / 'hilp_model.pt'}", "policy=hilp_plan",
                                             "episodes_per_task=2", "max_episode_steps=10", "planning.states=100",
                                             f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}"])
    out = run_evaluation(cfg)
    saved = json.loads(Path(out["output"]).read_text())
    assert saved["policy"] == "hilp_plan" and saved["episodes_per_task"] == 2 and saved["checkpoint_step"] == 20
    assert set(saved["per_task"]) == {f"task{k}" for k in range(1, 6)}
    with initialize_config_dir(config_dir=str(RECIPES / "config"), version_base="1.3"):
        bad = compose("evaluate", overrides=[f"checkpoint={tmp_path / 'nope.pt'}"])
    with pytest.raises(OGBenchInputError, match="not found"):
        run_evaluation(bad)


def test_bfloat16_precision_trains_in_mixed_precision_and_checks_its_value(small_navigate, data_dir, tmp_path):
    common = [*TINY, "train.steps=10", "train.val_interval=5", "eval.interval=0"]
    fp32 = train_hilp(_cfg(data_dir, tmp_path, *common), tmp_path / "fp32", progress=False)
    bf16 = train_hilp(_cfg(data_dir, tmp_path, *common, "train.precision=bfloat16"), tmp_path / "bf16", progress=False)
    assert bf16["steps"] == 10
    a = torch.load(tmp_path / "fp32" / "checkpoints" / "last.pt", weights_only=False)["hilbert_loss"]
    b = torch.load(tmp_path / "bf16" / "checkpoints" / "last.pt", weights_only=False)["hilbert_loss"]
    for name, tensor in b.items():  # parameters stay float32, and moved differently (bfloat16 matmuls)
        assert tensor.dtype == a[name].dtype
    assert any(not torch.equal(t, a[n]) for n, t in b.items() if n.startswith("encoder_network_params"))
    # same data and start: after 10 steps the validation losses agree to bfloat16 rounding
    def val_losses(run):
        rows = (tmp_path / run / "logs" / "scalars" / "val" / "loss_hilbert.csv").read_text().split()
        return [float(r.split(",")[-1]) for r in rows]
    assert fp32["steps"] == 10 and len(val_losses("fp32")) == len(val_losses("bf16")) >= 1
    for x, y in zip(val_losses("fp32"), val_losses("bf16")):
        assert abs(x - y) <= 0.05 * abs(x), (x, y)
    with pytest.raises(OGBenchInputError, match="train.precision"):
        train_hilp(_cfg(data_dir, tmp_path, *common, "train.precision=float16"), tmp_path / "bad", progress=False)
    assert not (tmp_path / "bad").exists()  # refused before anything is written
    # a run is not resumed under another precision
    train_hilp(_cfg(data_dir, tmp_path, *TINY, "train.stop_after=10"), tmp_path / "resume", progress=False)
    with pytest.raises(OGBenchInputError, match="different config"):
        train_hilp(_cfg(data_dir, tmp_path, *TINY, "train.precision=bfloat16"), tmp_path / "resume", progress=False)
