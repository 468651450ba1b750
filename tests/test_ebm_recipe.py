"""The EBM recipe at tiny size: end to end on a tiny HILP model, resume equivalence, evaluate policy=ebm."""
import json
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
sys.path.insert(0, str(RECIPES))

from ebm import load_ebm_model, train_ebm  # noqa: E402
from evaluate import run_evaluation  # noqa: E402
from hilp import train_hilp  # noqa: E402

from torchrl_ebm import OGBenchInputError  # noqa: E402


def _compose(name, overrides):
    with initialize_config_dir(config_dir=str(RECIPES / "config"), version_base="1.3"):
        return compose(name, overrides=overrides)


@pytest.fixture(scope="module")
def hilp_checkpoint(small_navigate, data_dir, tmp_path_factory):
    run = tmp_path_factory.mktemp("hilp")
    cfg = _compose("train_hilp", [f"data.data_dir={data_dir}", f"data.cache_dir={run / 'cache'}", "size=tiny",
                                  "train.val_interval=0", "eval.episodes_per_task=1", "eval.max_episode_steps=5",
                                  "eval.correlation_states=100", "logger.backend="])
    train_hilp(cfg, run, progress=False)
    return run / "hilp_model.pt"


def _ebm_cfg(hilp_checkpoint, data_dir, tmp_path, *extra):
    return _compose("train_ebm", [
        f"hilp_checkpoint={hilp_checkpoint}", f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}",
        "size=tiny", "train.log_interval=5", "train.val_interval=10", "train.val_batches=1",
        "train.checkpoint_interval=10", "eval.episodes_per_task=1", "eval.max_episode_steps=10", "train.compile=false",
        *extra])


def test_tiny_end_to_end(hilp_checkpoint, data_dir, tmp_path):
    results = train_ebm(_ebm_cfg(hilp_checkpoint, data_dir, tmp_path, "data.target_offset=5"), tmp_path / "run",
                        progress=False)
    saved = json.loads((tmp_path / "run" / "results.json").read_text())
    assert saved["steps"] == 20 and saved["target_offset"] == 5
    assert set(saved["final"]) == {"ebm", "hilp", "planner", "basin"}
    assert [b["steps"] for b in saved["final"]["basin"]] == [3, 20]
    assert set(saved["final"]["ebm"]["per_task"]) == {f"task{k}" for k in range(1, 6)}
    model = load_ebm_model(tmp_path / "run" / "ebm_model.pt")
    assert model["alpha"] == pytest.approx(results["alpha"]) and model["target_offset"] == 5
    assert (tmp_path / "run" / "logs" / "scalars" / "loss_refine.csv").exists()


def test_resume_gives_the_same_numbers(hilp_checkpoint, data_dir, tmp_path):
    straight, resumed = tmp_path / "a", tmp_path / "b"
    train_ebm(_ebm_cfg(hilp_checkpoint, data_dir, tmp_path, "train.val_interval=0"), straight, progress=False)
    out = train_ebm(_ebm_cfg(hilp_checkpoint, data_dir, tmp_path, "train.val_interval=0", "train.stop_after=10"),
                    resumed, progress=False)
    assert out == {"stopped_at": 10}
    train_ebm(_ebm_cfg(hilp_checkpoint, data_dir, tmp_path, "train.val_interval=0"), resumed, progress=False)
    a = torch.load(straight / "checkpoints" / "last.pt", weights_only=False)["loss"]
    b = torch.load(resumed / "checkpoints" / "last.pt", weights_only=False)["loss"]
    for name, tensor in a.items():
        torch.testing.assert_close(tensor, b[name], rtol=0, atol=0, msg=name)


def test_bfloat16_precision_trains_the_energy_in_mixed_precision(hilp_checkpoint, data_dir, tmp_path):
    common = ["train.steps=10", "train.val_interval=5", "eval.episodes_per_task=1", "eval.max_episode_steps=2",
              "eval.compare_hilp=false", "eval.basin_states=16"]
    train_ebm(_ebm_cfg(hilp_checkpoint, data_dir, tmp_path, *common), tmp_path / "fp32", progress=False)
    train_ebm(_ebm_cfg(hilp_checkpoint, data_dir, tmp_path, *common, "train.precision=bfloat16"), tmp_path / "bf16",
              progress=False)
    a = torch.load(tmp_path / "fp32" / "checkpoints" / "last.pt", weights_only=False)["loss"]
    b = torch.load(tmp_path / "bf16" / "checkpoints" / "last.pt", weights_only=False)["loss"]
    for name, tensor in b.items():  # float32 parameters, moved differently (bfloat16 matmuls)
        assert tensor.dtype == a[name].dtype, name
    assert not torch.equal(a["energy_network.net.0.parametrizations.weight.original"],
                           b["energy_network.net.0.parametrizations.weight.original"])

    def val(run, metric):
        rows = (tmp_path / run / "logs" / "scalars" / "val" / f"{metric}.csv").read_text().split()
        return [float(r.split(",")[-1]) for r in rows]
    # same data and start: the validation loss and refined distances agree to bfloat16 rounding
    for metric in ("loss_refine", "ebm/final_distance"):
        x, y = val("fp32", metric), val("bf16", metric)
        assert len(x) == len(y) == 2
        for u, v in zip(x, y):
            assert abs(u - v) <= 0.05 * abs(u), (metric, u, v)
    with pytest.raises(OGBenchInputError, match="train.precision"):
        train_ebm(_ebm_cfg(hilp_checkpoint, data_dir, tmp_path, *common, "train.precision=half"), tmp_path / "bad",
                  progress=False)
    assert not (tmp_path / "bad").exists()  # refused before anything is written
    with pytest.raises(OGBenchInputError, match="different config"):  # not resumed under another precision
        train_ebm(_ebm_cfg(hilp_checkpoint, data_dir, tmp_path, *common, "train.precision=bfloat16", "train.steps=20"),
                  tmp_path / "fp32", progress=False)


def test_compile_setting_reaches_the_energy_gradient(hilp_checkpoint, data_dir, tmp_path, monkeypatch):
    import torchrl_ebm.modules.energy as energy_module

    calls = []

    def eager_spy(*args):  # stands in for torch.compile's function (compiling is tested in test_analytic_gradient)
        calls.append(args[3].shape[0])
        return energy_module._energy_and_input_grads(*args)
    monkeypatch.setattr(energy_module, "_compiled_energy_and_input_grads", lambda: eager_spy)
    common = ["train.steps=2", "train.val_interval=0", "eval.episodes_per_task=1", "eval.max_episode_steps=2",
              "eval.compare_hilp=false", "eval.basin_states=16"]
    train_ebm(_ebm_cfg(hilp_checkpoint, data_dir, tmp_path, *common), tmp_path / "eager", progress=False)
    assert calls == []
    train_ebm(_ebm_cfg(hilp_checkpoint, data_dir, tmp_path, *common, "train.compile=true"), tmp_path / "compiled",
              progress=False)
    assert len(calls) >= 4  # two steps of at least two refinement steps each (planning stays eager)


def test_evaluate_policy_ebm(hilp_checkpoint, data_dir, tmp_path):
    train_ebm(_ebm_cfg(hilp_checkpoint, data_dir, tmp_path, "eval.compare_hilp=false"), tmp_path / "run",
              progress=False)
    cfg = _compose("evaluate", [f"checkpoint={hilp_checkpoint}", "policy=ebm",
                                f"ebm_checkpoint={tmp_path / 'run' / 'ebm_model.pt'}", "episodes_per_task=1",
                                "max_episode_steps=5", f"output={tmp_path / 'eval.json'}"])
    out = run_evaluation(cfg)
    assert json.loads((tmp_path / "eval.json").read_text())["policy"] == "ebm" and 0 <= out["overall"] <= 1
    with pytest.raises(OGBenchInputError, match="ebm_checkpoint"):
        run_evaluation(_compose("evaluate", [f"checkpoint={hilp_checkpoint}", "policy=ebm"]))


def test_missing_hilp_checkpoint(tmp_path, data_dir):
    with pytest.raises(OGBenchInputError, match="HILP checkpoint not found"):
        train_ebm(_ebm_cfg(tmp_path / "nope.pt", data_dir, tmp_path), tmp_path / "run", progress=False)


def test_value_guided_relabelling_runs_and_is_recorded(hilp_checkpoint, data_dir, tmp_path):
    cfg = _ebm_cfg(hilp_checkpoint, data_dir, tmp_path, "train.steps=10", "data.relabel.p_random=0.5",
                   "data.relabel.candidates=500", "eval.compare_hilp=false", "eval.basin_steps=[3]")
    results = train_ebm(cfg, tmp_path / "run", progress=False)
    assert results["relabel"]["p_random"] == 0.5 and results["relabel"]["radius"] > 0
    # the planner's final approach uses the k-step radius, saved with the model
    assert results["final"]["planner"]["goal_radius"] == pytest.approx(results["relabel"]["radius"])
    assert load_ebm_model(tmp_path / "run" / "ebm_model.pt")["target_radius"] == pytest.approx(results["relabel"]["radius"])
    assert results["steps"] == 10


def test_goal_radius_setting():
    from ebm import resolve_goal_radius

    assert resolve_goal_radius("auto", 12.5) == 12.5 and resolve_goal_radius("auto", None) is None
    assert resolve_goal_radius(None, 12.5) is None and resolve_goal_radius(3, 12.5) == 3.0
    with pytest.raises(OGBenchInputError, match="goal_radius"):
        resolve_goal_radius("near", 1.0)
