"""Training HILP through the trainer at tiny size: end to end, resume equivalence, the paper config, evaluation."""
import glob
import json
from pathlib import Path

import pytest
import torch

from torchrl_ebm import OGBenchInputError
from torchrl_ebm.agents import HILPAgent, load_agent
from torchrl_ebm.trainers import train
from torchrl_ebm.trainers.evaluation import evaluate_checkpoint

TINY = ["agent=hilp", "size=tiny", "train.log_interval=5", "train.val_interval=5", "train.val_batches=1",
        "train.checkpoint_interval=10", "eval.episodes_per_task=1", "eval.max_episode_steps=20",
        "agent.eval.correlation_states=500", "logger.backend=csv"]


@pytest.fixture
def cfg(compose_cfg, data_dir, tmp_path):
    def make(*overrides):
        return compose_cfg("train", [f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}",
                                     "data.generate_if_missing=false", *TINY, *overrides])
    return make


def agent_state(run: Path) -> dict:
    (path,) = glob.glob(str(run / "checkpoints" / "last" / "components" / "*-agent" / "state.pt"))
    return torch.load(path, weights_only=True)


def test_tiny_end_to_end(small_navigate, cfg, tmp_path):
    results = train(cfg("agent.eval.planning=true", "agent.eval.planning_states=200"), tmp_path / "run",
                    progress=False)
    run = tmp_path / "run"
    for f in ("config.yaml", "results.json", "hilp_model.pt", "checkpoints/last/manifest.json"):
        assert (run / f).exists(), f
    saved = json.loads((run / "results.json").read_text())
    assert saved["steps"] == 20 and saved["agent"] == "hilp"
    assert set(saved["final"]) == {"hilp", "hilp_plan", "latent_maze_correlation", "latent_shortcuts", "latent_profile",
                                   "latent_descent"}
    descent = saved["final"]["latent_descent"]  # where greedy latent descent stalls
    assert 0.0 <= descent["reach"] <= 1.0 and descent["num_cells"] == saved["final"]["latent_shortcuts"]["num_cells"]
    assert len(descent["tasks"]) == 5
    assert 0.0 <= saved["final"]["hilp"]["overall"] <= 1.0
    assert -1.0 <= saved["final"]["latent_maze_correlation"]["spearman"] <= 1.0
    shortcuts = saved["final"]["latent_shortcuts"]  # the encoder's most wall-crossing cell pairs
    assert shortcuts["pairs"] and shortcuts["median_latent_per_cell"] > 0
    assert all(p["relative"] <= q["relative"] for p, q in zip(shortcuts["pairs"], shortcuts["pairs"][1:]))
    profile = saved["final"]["latent_profile"]  # latent distance by maze distance
    assert profile["maze_distance"] == sorted(profile["maze_distance"]) and profile["maze_distance"][0] >= 1
    assert sum(profile["pairs"]) == shortcuts["num_cells"] * (shortcuts["num_cells"] - 1) // 2
    scalars = run / "logs" / "scalars"
    assert (scalars / "loss_hilbert.csv").exists() and (scalars / "val" / "loss_hilbert.csv").exists()
    assert "agent: {'name': 'hilp'" in (run / "logs" / "texts" / "hparams0.txt").read_text()  # config logged
    agent = load_agent(run / "hilp_model.pt")
    assert isinstance(agent, HILPAgent) and agent.step == 20 and agent.task.name == "pointmaze-medium-navigate"
    assert list(agent.config.model.hidden) == [32, 32] and not agent.training
    assert results["final"]["hilp"]["per_task"].keys() == {f"task{k}" for k in range(1, 6)}


def test_resume_gives_the_same_numbers(small_navigate, cfg, tmp_path):
    common = ["train.steps=20", "train.val_interval=0"]
    straight = tmp_path / "straight"
    train(cfg(*common), straight, progress=False)
    resumed = tmp_path / "resumed"
    out = train(cfg(*common, "train.stop_after=10"), resumed, progress=False)
    assert out == {"stopped_at": 10} and not (resumed / "hilp_model.pt").exists()
    train(cfg(*common), resumed, progress=False)
    a, b = agent_state(straight), agent_state(resumed)
    assert a.keys() == b.keys()
    for name, tensor in a.items():
        if isinstance(tensor, torch.Tensor):
            torch.testing.assert_close(tensor, b[name], rtol=0, atol=0, msg=name)


def test_resume_refuses_a_different_config(small_navigate, cfg, tmp_path):
    run = tmp_path / "run"
    train(cfg("train.stop_after=10"), run, progress=False)
    with pytest.raises(OGBenchInputError, match="different config"):
        train(cfg("agent.optim.lr=1e-3"), run, progress=False)
    # evaluation-only fields may change
    assert train(cfg("agent.eval.correlation_states=400", "train.stop_after=5"), run, progress=False) == {
        "stopped_at": 15}


def test_unknown_agent_field_and_agent_are_clear_errors(cfg, tmp_path):
    with pytest.raises(OGBenchInputError, match="no_such_field"):
        train(cfg("+agent.no_such_field=1"), tmp_path / "a", progress=False)
    with pytest.raises(OGBenchInputError, match="unknown agent 'nope'"):
        train(cfg("agent.name=nope"), tmp_path / "b", progress=False)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_paper_config_runs_a_few_steps(small_navigate, cfg, tmp_path):
    c = cfg("size=paper", "train.steps=2", "train.val_interval=0", "eval.interval=0", "train.stop_after=1",
            "logger.backend=")
    assert c.train.batch_size == 1024 and list(c.agent.model.hidden) == [512, 512, 512]
    assert train(c, tmp_path / "paper", progress=False) == {"stopped_at": 1}


def test_evaluate_checkpoint(small_navigate, cfg, compose_cfg, data_dir, tmp_path):
    train(cfg(), tmp_path / "run", progress=False)
    model = tmp_path / "run" / "hilp_model.pt"
    common = ["episodes_per_task=2", "max_episode_steps=10", f"data.data_dir={data_dir}",
              f"data.cache_dir={tmp_path / 'cache'}"]
    out = evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={model}", "policy=hilp_plan",
                                                       'agent_overrides=["eval.planning_states=100"]', *common]))
    saved = json.loads(Path(out["output"]).read_text())
    assert saved["policy"] == "hilp_plan" and saved["agent"] == "hilp" and saved["episodes_per_task"] == 2
    assert saved["checkpoint_step"] == 20 and set(saved["per_task"]) == {f"task{k}" for k in range(1, 6)}
    # the episodes drawn beside the JSON (record_paths, default 10: here both episodes of each task), no paths in it
    assert saved["figure"] == str(Path(out["output"]).with_suffix(".png")) and Path(saved["figure"]).is_file()
    assert "paths" not in saved
    assert (tmp_path / "run" / "figures" / "rollouts_hilp.png").is_file()  # the training's final evaluation drew its own
    # a custom start/goal cell pair instead of the evaluation tasks
    out = evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={model}", "init_ij=[1,1]", "goal_ij=[1,2]",
                                                       f"output={tmp_path / 'custom.json'}", *common]))
    assert set(out["per_task"]) == {"custom"} and out["init_ij"] == [1, 1] and out["policy"] == "hilp"
    assert out["figure"] == str(tmp_path / "custom.png")
    out = evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={model}", "record_paths=0",
                                                       f"output={tmp_path / 'nofig.json'}", *common]))
    assert "figure" not in out and not (tmp_path / "nofig.png").exists()
    # the maze's validation pairs (where settings are chosen): one entry per pair, its own file
    out = evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={model}", "pairs=validation",
                                                       "episodes_per_task=1", "max_episode_steps=5",
                                                       f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}"]))
    assert set(out["per_task"]) == {f"pair{k}" for k in range(1, 11)} and out["output"].endswith("eval_hilp_validation.json")
    assert out["pairs"][0]["like"] == "task1"
    # the encoder's measurements alone (no rollouts), as the training's final evaluation takes them
    out = evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={model}", "extras=true", "episodes_per_task=0",
                                                       f"output={tmp_path / 'geometry.json'}", f"data.data_dir={data_dir}",
                                                       f"data.cache_dir={tmp_path / 'cache'}"]))
    trained = json.loads((tmp_path / "run" / "results.json").read_text())["final"]
    assert "per_task" not in out and set(out["extras"]) == {"latent_maze_correlation", "latent_shortcuts",
                                                             "latent_profile", "latent_descent"}
    assert set(out["extras"]["latent_descent"]) == set(trained["latent_descent"])  # (another draw of states)
    assert 0.0 <= out["extras"]["latent_descent"]["reach"] <= 1.0
    with pytest.raises(OGBenchInputError, match="episodes_per_task must be >= 1"):  # no rollouts without extras
        evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={model}", "episodes_per_task=0",
                                                     f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}"]))
    with pytest.raises(OGBenchInputError, match="pairs must be"):
        evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={model}", "pairs=test", *common]))
    with pytest.raises(OGBenchInputError, match="not a free cell"):
        evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={model}", "init_ij=[0,0]", "goal_ij=[1,2]",
                                                     *common]))
    with pytest.raises(OGBenchInputError, match="position only"):  # goal_pose is for goals with a body (antmaze)
        evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={model}", "goal_pose=current", *common]))
    with pytest.raises(OGBenchInputError, match="no policy 'ebm'"):
        evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={model}", "policy=ebm", *common]))
    with pytest.raises(OGBenchInputError, match="not found"):
        evaluate_checkpoint(compose_cfg("evaluate", [f"checkpoint={tmp_path / 'nope.pt'}"]))


def test_bfloat16_precision_trains_in_mixed_precision_and_checks_its_value(small_navigate, cfg, tmp_path):
    common = ["train.steps=10", "train.val_interval=5", "eval.interval=0"]
    fp32 = train(cfg(*common), tmp_path / "fp32", progress=False)
    bf16 = train(cfg(*common, "train.precision=bfloat16"), tmp_path / "bf16", progress=False)
    assert bf16["steps"] == 10
    a, b = agent_state(tmp_path / "fp32"), agent_state(tmp_path / "bf16")
    for name, tensor in b.items():  # parameters stay float32, and moved differently (bfloat16 matmuls)
        if isinstance(tensor, torch.Tensor):
            assert tensor.dtype == a[name].dtype
    assert any(not torch.equal(t, a[n]) for n, t in b.items() if n.startswith("hilbert_loss.encoder_network_params"))

    def val_losses(run):  # same data and start: after 10 steps the validation losses agree to bfloat16 rounding
        rows = (tmp_path / run / "logs" / "scalars" / "val" / "loss_hilbert.csv").read_text().split()
        return [float(r.split(",")[-1]) for r in rows]
    assert fp32["steps"] == 10 and len(val_losses("fp32")) == len(val_losses("bf16")) >= 1
    for x, y in zip(val_losses("fp32"), val_losses("bf16")):
        assert abs(x - y) <= 0.05 * abs(x), (x, y)
    with pytest.raises(OGBenchInputError, match="train.precision"):
        train(cfg(*common, "train.precision=float16"), tmp_path / "bad", progress=False)
    assert not (tmp_path / "bad").exists()  # refused before anything is written
    # a run is not resumed under another precision
    train(cfg("train.stop_after=10"), tmp_path / "resume", progress=False)
    with pytest.raises(OGBenchInputError, match="different config"):
        train(cfg("train.precision=bfloat16"), tmp_path / "resume", progress=False)


def test_skill_tau_sets_the_skill_critics_target_rate_alone():
    def agent(loss):
        torch.manual_seed(0)
        return HILPAgent(HILPAgent.make_config({"model": {"hidden": [16]}, "loss": loss}), "pointmaze-medium-navigate")

    def moved(a):  # the fraction of the way each target moved toward its online network in one step
        pairs = {"hilbert": (a.hilbert_loss.encoder_network_params, a.hilbert_loss.target_encoder_network_params),
                 "skill": (a.skill_loss.qvalue_network_params, a.skill_loss.target_qvalue_network_params)}
        with torch.no_grad():
            for online, _ in pairs.values():
                for p in online.values(True, True):
                    p.add_(1.0)  # online = target + 1 everywhere
        a.soft_update()
        out = {}
        for name, (online, target) in pairs.items():
            gaps = [(o - t).detach() for o, t in zip(online.values(True, True), target.values(True, True))]
            out[name] = {round(1.0 - float(g.max()), 6) for g in gaps} | {round(1.0 - float(g.min()), 6) for g in gaps}
        return out

    assert moved(agent({})) == {"hilbert": {0.005}, "skill": {0.005}}  # null: the skill critic follows tau
    assert moved(agent({"skill_tau": 0.05})) == {"hilbert": {0.005}, "skill": {0.05}}
    assert moved(agent({"tau": 0.02, "skill_tau": 0.005})) == {"hilbert": {0.02}, "skill": {0.005}}
    assert agent({"skill_tau": 0.005}).soft_update_tau == 0.005  # equal rates: a seed stack can take them
    with pytest.raises(OGBenchInputError, match=r"skill_tau=0\.05 differs from agent\.loss\.tau=0\.005.*seed stack"):
        agent({"skill_tau": 0.05}).soft_update_tau
    with pytest.raises(OGBenchInputError, match=r"agent\.loss\.skill_tau=1\.5: a Polyak rate must be in \(0, 1\]"):
        agent({"skill_tau": 1.5})
