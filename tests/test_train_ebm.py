"""Training the energy model through the trainer at tiny size, on a tiny HILP model: end to end, resume
equivalence, precision, compilation switch, relabelling, evaluation of its policies."""
import glob
import json

import pytest
import torch

from torchrl_ebm import OGBenchInputError
from torchrl_ebm.agents import EBMAgent, load_agent, resolve_goal_radius
from torchrl_ebm.trainers import train
from torchrl_ebm.trainers.evaluation import evaluate_checkpoint


@pytest.fixture(scope="module")
def hilp_checkpoint(small_navigate, data_dir, tmp_path_factory, compose_cfg):
    run = tmp_path_factory.mktemp("hilp")
    cfg = compose_cfg("train", ["agent=hilp", f"data.data_dir={data_dir}", f"data.cache_dir={run / 'cache'}",
                                   "size=tiny", "train.val_interval=0", "eval.episodes_per_task=1",
                                   "eval.max_episode_steps=5", "agent.eval.correlation_states=100", "logger.backend="])
    train(cfg, run, progress=False)
    return run / "hilp_model.pt"


@pytest.fixture
def cfg(hilp_checkpoint, compose_cfg, data_dir, tmp_path):
    def make(*extra, checkpoint=hilp_checkpoint):
        return compose_cfg("train", [
            "agent=ebm", f"agent.hilp_checkpoint={checkpoint}", f"data.data_dir={data_dir}",
            f"data.cache_dir={tmp_path / 'cache'}", "size=tiny", "train.log_interval=5", "train.val_interval=10",
            "train.val_batches=1", "train.checkpoint_interval=10", "eval.episodes_per_task=1",
            "eval.max_episode_steps=10", "agent.compile=false", *extra])
    return make


def loss_state(run) -> dict:
    (path,) = glob.glob(str(run / "checkpoints" / "last" / "components" / "*-agent" / "state.pt"))
    state = torch.load(path, weights_only=True)
    return {k: v for k, v in state.items() if k.startswith("loss_module.")}


def test_tiny_end_to_end(cfg, tmp_path):
    c = cfg("agent.target_offset=5")
    assert c.task is None and c.train.steps == 20  # the task is the HILP model's
    results = train(c, tmp_path / "run", progress=False)
    saved = json.loads((tmp_path / "run" / "results.json").read_text())
    assert saved["steps"] == 20 and saved["target_offset"] == 5 and saved["task"] == "pointmaze-medium-navigate"
    assert set(saved["final"]) == {"ebm", "hilp", "planner", "basin"}
    assert [b["steps"] for b in saved["final"]["basin"]] == [3, 20]
    assert set(saved["final"]["ebm"]["per_task"]) == {f"task{k}" for k in range(1, 6)}
    assert saved["requires"]["hilp_checkpoint"]["agent"] == "hilp" and len(saved["requires"]["hilp_checkpoint"]["sha256"]) == 64
    agent = load_agent(tmp_path / "run" / "ebm_model.pt")  # self-contained: the HILP parts are inside
    assert isinstance(agent, EBMAgent) and agent.alpha == pytest.approx(results["alpha"])
    assert agent.config.target_offset == 5 and agent.hilp_digest == saved["requires"]["hilp_checkpoint"]["sha256"]
    assert (tmp_path / "run" / "logs" / "scalars" / "loss_refine.csv").exists()
    # the candidate replay buffer is part of the loss's state
    assert len(agent.loss_module.replay_buffer) > 0


def test_resume_gives_the_same_numbers(cfg, tmp_path):
    straight, resumed = tmp_path / "a", tmp_path / "b"
    train(cfg("train.val_interval=0"), straight, progress=False)
    assert train(cfg("train.val_interval=0", "train.stop_after=10"), resumed, progress=False) == {"stopped_at": 10}
    train(cfg("train.val_interval=0"), resumed, progress=False)
    a, b = loss_state(straight), loss_state(resumed)
    assert a.keys() == b.keys() and "loss_module._extra_state" in a
    for name, tensor in a.items():
        if isinstance(tensor, torch.Tensor):
            torch.testing.assert_close(tensor, b[name], rtol=0, atol=0, msg=name)
    ra, rb = a["loss_module._extra_state"]["replay"]["_storage"], b["loss_module._extra_state"]["replay"]["_storage"]
    n = ra["_len"]  # the stored candidates (the rest of the storage is unwritten memory)
    assert n == rb["_len"] > 0
    torch.testing.assert_close(ra["_storage"]["candidate"][:n], rb["_storage"]["candidate"][:n], rtol=0, atol=0)


def test_bfloat16_precision_trains_the_energy_in_mixed_precision(cfg, tmp_path):
    common = ["train.steps=10", "train.val_interval=5", "eval.episodes_per_task=1", "eval.max_episode_steps=2",
              "agent.eval.compare_hilp=false", "agent.eval.basin_states=16"]
    train(cfg(*common), tmp_path / "fp32", progress=False)
    train(cfg(*common, "train.precision=bfloat16"), tmp_path / "bf16", progress=False)
    a, b = loss_state(tmp_path / "fp32"), loss_state(tmp_path / "bf16")
    for name, tensor in b.items():  # float32 parameters, moved differently (bfloat16 matmuls)
        if isinstance(tensor, torch.Tensor):
            assert tensor.dtype == a[name].dtype, name
    key = "loss_module.energy_network.net.0.parametrizations.weight.original"
    assert not torch.equal(a[key], b[key])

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
        train(cfg(*common, "train.precision=half"), tmp_path / "bad", progress=False)
    assert not (tmp_path / "bad").exists()  # refused before anything is written
    with pytest.raises(OGBenchInputError, match="different config"):  # not resumed under another precision
        train(cfg(*common, "train.precision=bfloat16", "train.steps=20"), tmp_path / "fp32", progress=False)


def test_compile_setting_reaches_the_energy_gradient(cfg, tmp_path, monkeypatch):
    import torchrl_ebm.modules.energy as energy_module

    calls = []

    def eager_spy(*args):  # stands in for torch.compile's function (compiling is tested in test_analytic_gradient)
        calls.append(args[3].shape[0])
        return energy_module._energy_and_input_grads(*args)
    monkeypatch.setattr(energy_module, "_compiled_energy_and_input_grads", lambda: eager_spy)
    common = ["train.steps=2", "train.val_interval=0", "eval.episodes_per_task=1", "eval.max_episode_steps=2",
              "agent.eval.compare_hilp=false", "agent.eval.basin_states=16"]
    train(cfg(*common), tmp_path / "eager", progress=False)
    assert calls == []
    train(cfg(*common, "agent.compile=true"), tmp_path / "compiled", progress=False)
    assert len(calls) >= 4  # two steps of at least two refinement steps each (planning stays eager)


def test_evaluate_policies_of_the_energy_model(cfg, compose_cfg, tmp_path):
    train(cfg("agent.eval.compare_hilp=false"), tmp_path / "run", progress=False)
    model = tmp_path / "run" / "ebm_model.pt"
    out = evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={model}", "episodes_per_task=1",
                                                       "max_episode_steps=5", f"output={tmp_path / 'eval.json'}",
                                                       'agent_overrides=["planner.steps=3"]']))
    saved = json.loads((tmp_path / "eval.json").read_text())
    assert saved["policy"] == "ebm" and saved["agent"] == "ebm" and 0 <= out["overall"] <= 1
    # the HILP policy of the energy model's own encoder and actor
    out = evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={model}", "policy=hilp", "episodes_per_task=1",
                                                       "max_episode_steps=5", f"output={tmp_path / 'hilp.json'}"]))
    assert out["policy"] == "hilp"
    with pytest.raises(OGBenchInputError, match="'planer' is not in struct.*'planner'"):
        evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={model}", 'agent_overrides=["planer.steps=3"]']))


def test_missing_or_wrong_hilp_checkpoint(cfg, tmp_path):
    with pytest.raises(OGBenchInputError, match="not found"):
        train(cfg(checkpoint=tmp_path / "nope.pt"), tmp_path / "run", progress=False)
    with pytest.raises(OGBenchInputError, match="needs agent.hilp_checkpoint"):
        train(cfg(checkpoint="null"), tmp_path / "run", progress=False)
    with pytest.raises(OGBenchInputError, match="trained on pointmaze-medium-navigate, not on pointmaze-large"):
        train(cfg("task=pointmaze-large-navigate"), tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_value_guided_relabelling_runs_and_is_recorded(cfg, tmp_path):
    c = cfg("train.steps=10", "agent.relabel.p_random=0.5", "agent.relabel.candidates=500",
            "agent.eval.compare_hilp=false", "agent.eval.basin_steps=[3]")
    results = train(c, tmp_path / "run", progress=False)
    assert results["relabel"]["p_random"] == 0.5 and results["relabel"]["radius"] > 0
    # the planner's final approach uses the k-step radius, saved with the model
    assert results["final"]["planner"]["goal_radius"] == pytest.approx(results["relabel"]["radius"])
    assert load_agent(tmp_path / "run" / "ebm_model.pt").target_radius == pytest.approx(results["relabel"]["radius"])
    assert results["steps"] == 10


def test_goal_radius_setting():
    assert resolve_goal_radius("auto", 12.5) == 12.5 and resolve_goal_radius("auto", None) is None
    assert resolve_goal_radius(None, 12.5) is None and resolve_goal_radius(3, 12.5) == 3.0
    with pytest.raises(OGBenchInputError, match="goal_radius"):
        resolve_goal_radius("near", 1.0)


def test_training_time_evaluation_agrees_with_evaluating_the_saved_model(cfg, compose_cfg, data_dir, tmp_path):
    """Evaluation runs in eval mode: it does not change the model (no spectral-norm power iterations), so
    results.json and recipes/evaluate.py report the same on the same checkpoint and episodes."""
    from torchrl_ebm.agents import OfflineData

    c = cfg("eval.episodes_per_task=2", "eval.max_episode_steps=15")
    results = train(c, tmp_path / "run", progress=False)
    model = tmp_path / "run" / "ebm_model.pt"
    out = evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={model}", "episodes_per_task=2",
                                                       "max_episode_steps=15", f"output={tmp_path / 'e.json'}"]))
    for key in ("per_task", "episode_lengths", "env_steps"):
        assert out[key] == results["final"]["ebm"][key], key
    agent = load_agent(model)
    data = OfflineData.for_training(agent.task, batch_size=c.train.batch_size,
                                    goal_sampling=EBMAgent.goal_sampling(agent.config), data_dir=str(data_dir),
                                    cache_dir=str(tmp_path / "cache"), generate_if_missing=False)
    extras = agent.evaluation_extras(data, seed=c.seed)
    assert extras["basin"] == results["final"]["basin"] and extras["planner"] == results["final"]["planner"]


def test_a_published_energy_model_is_reused_only_on_the_same_hilp_model(cfg, hilp_checkpoint, tmp_path):
    pub = f"publish_dir={tmp_path / 'pub'}"
    first = train(cfg(pub), tmp_path / "a", progress=False)
    assert train(cfg(pub), tmp_path / "b", progress=False)["final"]["ebm"] == first["final"]["ebm"]
    assert not (tmp_path / "b").exists()  # published with these settings, on this HILP model: not redone
    other = tmp_path / "other_hilp.pt"
    blob = torch.load(hilp_checkpoint, weights_only=False)
    blob["step"] += 1  # another file (as a HILP model retrained elsewhere)
    torch.save(blob, other)
    with pytest.raises(OGBenchInputError, match="trained on another hilp model"):
        train(cfg(pub, checkpoint=other), tmp_path / "c", progress=False)
