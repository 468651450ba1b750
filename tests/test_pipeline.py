"""The smoke pipeline end to end: every artifact exists and parses, the numbers are the recorded ones
(tests/data/record_pipeline_smoke.py), a re-run skips finished stages, finished stages are never reused on
other inputs, other agents' stages join the same folder."""
import glob
import json
import math
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.trainers.pipeline import agent_chain, run_pipeline, task_stage_defaults

REFERENCE = Path(__file__).parent / "data" / "pipeline_smoke_reference.json"


# state-dict names that moved: the skill critic is its own TensorDictModuleBase now (no ``module`` level)
RENAMED = {"qvalue_network_params.module.ensemble": "qvalue_network_params.ensemble"}


def _fingerprints_match(reference: dict, state: dict, prefix: str, what: str) -> None:
    """Each recorded tensor's sum and norm (float64) against the tensor under ``prefix + name``."""
    for name, (total, norm, first) in reference.items():
        for old, new in RENAMED.items():
            name = name.replace(old, new)
        t = state[prefix + name].double()
        if norm < 1e-3:
            # A tensor at rounding-noise level (at the smoke size two of the encoder's biases stay ~1e-4,
            # their true gradients ~0): Adam scales rounding noise up to full-size steps, so its value
            # depends on the CPU's kernels (an AVX2 EPYC and an AVX-512 Xeon give 15% different norms while
            # every other tensor agrees to 1e-7). Only "still at noise level" is a property of the code.
            assert t.norm().item() < 1e-3, f"{what}: {name} left noise level ({t.norm().item():.2e})"
            continue
        # a sum cancels: its tolerance is on the scale it could have (norm x sqrt(numel)), not on its value
        assert t.sum().item() == pytest.approx(total, rel=1e-4, abs=max(1e-6, 1e-4 * norm * math.sqrt(t.numel()))), \
            f"{what}: {name}"
        assert t.norm().item() == pytest.approx(norm, rel=1e-4, abs=1e-6), f"{what}: {name}"
        assert t.flatten()[:3].tolist() == pytest.approx(first, rel=1e-3, abs=1e-5), f"{what}: {name}"


def _checkpoint_state(stage_dir: Path) -> dict:
    (path,) = glob.glob(str(stage_dir / "checkpoints" / "last" / "components" / "*-agent" / "state.pt"))
    return torch.load(path, weights_only=True)


def test_smoke_pipeline_reproduces_its_recorded_numbers(tmp_path, compose_cfg, compose_train):
    cfg = compose_cfg("pipeline_smoke", [f"data_dir={tmp_path / 'data'}", f"cache_dir={tmp_path / 'cache'}"])
    results = run_pipeline(cfg, tmp_path / "run", compose_stage=compose_train, progress=False)
    run = tmp_path / "run"
    saved = json.loads((run / "results.json").read_text())
    assert saved == json.loads(json.dumps(results))
    # agent=ebm trains the paper's energy model beside the default one (with_agents: {ebm: [ebm_paper]})
    assert set(saved["evaluation"]) == {"ebm", "ebm_paper", "hilp", "hilp_plan"}
    assert saved["stages"] == ["hilp", "ebm", "ebm_paper"] and saved["agent"] == "ebm"
    for method in ("ebm", "ebm_paper", "hilp", "hilp_plan"):
        assert set(saved["evaluation"][method]["per_task"]) == {f"task{k}" for k in range(1, 6)}
    report = (run / "report.md").read_text()
    assert "| EBM planner |" in report and "| HILP |" in report and "| HILP-Plan |" in report
    assert "| EBM planner (paper: trajectory goals) |" in report
    for name in ("energy_landscape", "latent_plan", "latent_distance", "latent_profile", "hilp_curves", "ebm_curves",
                 "ebm_paper_energy_landscape", "ebm_paper_curves", "rollouts_hilp", "rollouts_hilp_plan", "rollouts_ebm",
                 "rollouts_ebm_paper"):
        png = run / "figures" / f"{name}.png"
        assert png.read_bytes()[:4] == b"\x89PNG" and f"figures/{name}.png" in report
    # each stage's final evaluation drew its methods' episodes; results.json holds no paths
    assert (run / "hilp" / "figures" / "rollouts_hilp_plan.png").is_file()
    assert (run / "ebm" / "figures" / "rollouts_ebm.png").is_file()
    assert "paths" not in json.dumps(json.loads((run / "ebm" / "results.json").read_text())["final"])

    # The numbers of this run, as tests/data/record_pipeline_smoke.py recorded them in
    # tests/data/pipeline_smoke_reference.json (model and checkpoint tensors as sum / norm / first values,
    # alpha, the k-step radius, success rates, episode lengths, the Spearman correlation, the basin
    # statistics). History: the agents refactor reproduced the recipes' numbers of commit 47e0c8c exactly
    # (commit c56e7fc); evaluation in eval mode then changed the energy model's slightly; the actors' mean
    # heads initialised as OGBench's / HILP's default_init(1e-2) (variance, not weights, scaled) changed
    # HILP's actor. Any other change to these numbers is a change of behaviour: re-record only on purpose.
    ref = json.loads(REFERENCE.read_text())
    hilp = torch.load(run / "hilp" / "hilp_model.pt", weights_only=False)
    ebm = torch.load(run / "ebm" / "ebm_model.pt", weights_only=False)
    assert hilp["agent"] == "hilp" and ebm["agent"] == "ebm" and ebm["config"]["target_offset"] == 25
    _fingerprints_match(ref["hilp_model"]["encoder"], hilp["state_dict"], "encoder.", "HILP encoder")
    _fingerprints_match(ref["hilp_model"]["actor"], hilp["state_dict"], "actor.", "HILP actor")
    hilp_last, ebm_last = _checkpoint_state(run / "hilp"), _checkpoint_state(run / "ebm")
    _fingerprints_match(ref["hilp_last"]["hilbert_loss"], hilp_last, "hilbert_loss.", "Hilbert loss")
    _fingerprints_match(ref["hilp_last"]["skill_loss"], hilp_last, "skill_loss.", "skill loss")
    assert saved["latent_maze_spearman"] == pytest.approx(ref["latent_maze_spearman"], abs=1e-4)
    _fingerprints_match(ref["ebm_model"]["energy"], ebm["state_dict"], "energy.", "energy")
    _fingerprints_match(ref["ebm_last"]["loss"], ebm_last, "loss_module.", "energy loss")
    alpha = math.exp(ebm["state_dict"]["loss_module.log_alpha"].item())
    assert alpha == pytest.approx(ref["ebm_model"]["alpha"], rel=1e-5)
    assert ebm["extras"]["target_radius"] == pytest.approx(ref["ebm_model"]["target_radius"], rel=1e-5)
    for method in ("ebm", "hilp"):
        for key in ("per_task", "overall", "episode_lengths"):
            assert saved["evaluation"][method][key] == ref["evaluation"][method][key], (method, key)
    assert saved["planner"] == pytest.approx(ref["planner"], rel=1e-5)
    for got, want in zip(saved["basin"], ref["basin"], strict=True):
        assert got == pytest.approx(want, rel=1e-4, abs=1e-6)

    # a second run finds every stage finished and only redraws the figures and the report
    mtime = (run / "ebm" / "ebm_model.pt").stat().st_mtime_ns
    again = run_pipeline(cfg, run, compose_stage=compose_train, progress=False)
    assert (run / "ebm" / "ebm_model.pt").stat().st_mtime_ns == mtime
    assert again["wall_seconds"]["hilp"] < 1.0 and again["wall_seconds"]["ebm"] < 1.0 and again["wall_seconds"]["ebm_paper"] < 1.0
    # ... and says so, keeping each stage's own training time (what a reader of the summary needs)
    assert saved["reused_stages"] == [] and again["reused_stages"] == ["hilp", "ebm", "ebm_paper"]
    for stage in ("hilp", "ebm", "ebm_paper"):
        recorded = json.loads((run / stage / "results.json").read_text())["train_seconds_this_run"]
        assert again["train_seconds"][stage] == saved["train_seconds"][stage] == recorded > 0
    assert "hilp | 0 (reused) |" in (run / "report.md").read_text()
    assert saved["size"] == "tiny" and saved["config"]["hilp"]["train"]["steps"] == 20
    from torchrl_ebm.cpu import machine_info  # the machine its times were measured on, with the summary and each stage

    assert saved["machine"] == json.loads((run / "hilp" / "results.json").read_text())["machine"] == machine_info()
    # publish_dir: the finished run's small files are copied to the committed-results folder ...
    common = [f"data_dir={tmp_path / 'data'}", f"cache_dir={tmp_path / 'cache'}", f"publish_dir={tmp_path / 'pub'}"]
    run_pipeline(compose_cfg("pipeline_smoke", common), run, compose_stage=compose_train, progress=False)
    pub = tmp_path / "pub" / "pointmaze-medium-navigate" / "tiny" / "seed0"
    assert sorted(p.relative_to(pub).as_posix() for p in pub.rglob("*") if p.is_file()) == \
        ["ebm/config.yaml", "ebm/results.json", "ebm_paper/config.yaml", "ebm_paper/results.json", "hilp/config.yaml",
         "hilp/results.json", "report.md", "results.json"]
    assert json.loads((pub / "results.json").read_text())["evaluation"] == saved["evaluation"]
    # ... and a run already published with these settings is not redone, in any run folder (another machine)
    fresh = tmp_path / "fresh"
    assert run_pipeline(compose_cfg("pipeline_smoke", common), fresh, compose_stage=compose_train,
                        progress=False)["evaluation"] == saved["evaluation"]
    assert not (fresh / "hilp").exists()
    assert run_pipeline(compose_cfg("pipeline_smoke", common), fresh, compose_stage=compose_train,
                        progress=False)["published_from"] == str(pub)
    with pytest.raises(OGBenchInputError, match=r"other settings.*train\.batch_size: 64 != 32"):
        run_pipeline(compose_cfg("pipeline_smoke", [*common, "size.batch_size=32"]), fresh,
                     compose_stage=compose_train, progress=False)
    # a published stage is checked also when another is missing (it would be overwritten otherwise)
    (pub / "ebm" / "results.json").rename(pub / "ebm.json")
    with pytest.raises(OGBenchInputError, match=r"hilp/results.json.*other settings.*train\.batch_size"):
        run_pipeline(compose_cfg("pipeline_smoke", [*common, "size.batch_size=32"]), fresh,
                     compose_stage=compose_train, progress=False)
    (pub / "ebm.json").rename(pub / "ebm" / "results.json")
    # another agent of the same task and seed joins the published summary (the published methods are kept)
    joined = run_pipeline(compose_cfg("pipeline_smoke", [*common, "agent=gcbc"]), fresh, compose_stage=compose_train,
                          progress=False)
    assert set(joined["evaluation"]) == {"gcbc"} and not (fresh / "hilp").exists()
    published = json.loads((pub / "results.json").read_text())
    assert set(published["evaluation"]) == {"gcbc", "ebm", "ebm_paper", "hilp", "hilp_plan"}
    assert (pub / "gcbc" / "results.json").exists()
    assert published["stages"] == ["gcbc"] and set(published["other_stages"]) == {"hilp", "ebm", "ebm_paper"}
    assert published["latent_maze_spearman"] == saved["latent_maze_spearman"] and set(published["config"]) >= {"hilp", "ebm", "gcbc"}
    report = (pub / "report.md").read_text()  # written from the merged summary
    assert "| GCBC |" in report and "| EBM planner |" in report and "not published" in report
    # the default chain is still published there: reused, with this run's agent, chain and top-level planner
    # (the last publisher was gcbc)
    reused = run_pipeline(compose_cfg("pipeline_smoke", common), fresh, compose_stage=compose_train, progress=False)
    assert reused["published_from"] == str(pub) and reused["agent"] == "ebm"
    assert reused["stages"] == ["hilp", "ebm", "ebm_paper"] and set(reused["other_stages"]) == {"gcbc"}
    assert reused["planner"] == saved["planner"] and reused["basin"] == saved["basin"]
    # a stage the published summary marks stale is not reused
    from torchrl_ebm.trainers.pipeline import _published_summary, stage_overrides

    default_cfg = compose_cfg("pipeline_smoke", common)
    stage_cfgs = {st: compose_train(o) for st, o in stage_overrides(default_cfg, fresh).items()}
    summary = json.loads((pub / "results.json").read_text())
    assert _published_summary(pub, list(stage_cfgs), stage_cfgs, default_cfg) is not None
    (pub / "results.json").write_text(json.dumps({**summary, "stale_stages": {"ebm": "trained on another hilp"}}))
    assert _published_summary(pub, list(stage_cfgs), stage_cfgs, default_cfg) is None
    (pub / "results.json").write_text(json.dumps(summary))
    # a baseline in the same folder (pipeline.py agent=gcbc): its own stage, and every method in the summary
    gcbc_cfg = compose_cfg("pipeline_smoke", [f"data_dir={tmp_path / 'data'}", f"cache_dir={tmp_path / 'cache'}",
                                              "agent=gcbc"])
    both = run_pipeline(gcbc_cfg, run, compose_stage=compose_train, progress=False)
    assert both["stages"] == ["gcbc"] and set(both["other_stages"]) == {"hilp", "ebm", "ebm_paper"}
    assert set(both["evaluation"]) == {"gcbc", "ebm", "ebm_paper", "hilp", "hilp_plan"}
    # the other stages' extras stay in the summary: the folder's HILP encoder keeps its Spearman
    assert both["latent_maze_spearman"] == saved["latent_maze_spearman"] is not None
    assert both["evaluation"]["ebm"] == saved["evaluation"]["ebm"]  # read from the finished stage, not redone
    assert (run / "ebm" / "ebm_model.pt").stat().st_mtime_ns == mtime and "| GCBC |" in (run / "report.md").read_text()
    # the paper's energy model (trajectory goals only) on the same HILP model: its own row (agent=ebm_paper
    # reuses the stage the default run trained beside the EBM planner)
    paper_mtime = (run / "ebm_paper" / "ebm_paper_model.pt").stat().st_mtime_ns
    paper = run_pipeline(compose_cfg("pipeline_smoke", [f"data_dir={tmp_path / 'data'}",
                                                        f"cache_dir={tmp_path / 'cache'}", "agent=ebm_paper"]),
                         run, compose_stage=compose_train, progress=False)
    assert paper["stages"] == ["hilp", "ebm_paper"] and {"ebm", "ebm_paper", "gcbc"} <= set(paper["evaluation"])
    assert (run / "ebm_paper" / "ebm_paper_model.pt").stat().st_mtime_ns == paper_mtime
    # the two energy models' own planner settings and basins, apart (the top level holds this run's)
    assert paper["stage_extras"]["ebm"]["planner"] == saved["planner"] and paper["planner"] == \
        paper["stage_extras"]["ebm_paper"]["planner"] and "latent_maze_correlation" in paper["stage_extras"]["hilp"]
    paper_stage = json.loads((run / "ebm_paper" / "results.json").read_text())
    assert paper_stage["relabel"] is None and paper_stage["requires"]["hilp_checkpoint"]["sha256"] == \
        json.loads((run / "ebm" / "results.json").read_text())["requires"]["hilp_checkpoint"]["sha256"]
    assert (run / "figures" / "ebm_paper_energy_landscape.png").exists()
    # the final agent's stage deleted (as the config-mismatch error suggests) while its companion is finished:
    # only that stage is trained again, the companion (built on HILP, not on it) is kept
    import shutil

    shutil.rmtree(run / "ebm")
    redone = run_pipeline(cfg, run, compose_stage=compose_train, progress=False)
    assert (run / "ebm_paper" / "ebm_paper_model.pt").stat().st_mtime_ns == paper_mtime
    assert redone["evaluation"]["ebm"]["per_task"] == saved["evaluation"]["ebm"]["per_task"]  # the same seeds
    # a stage trained on a model file that has since changed is left out of the summary, and said so
    gcbc_again = run_pipeline(gcbc_cfg, run, compose_stage=compose_train, progress=False)
    assert "ebm" in gcbc_again["other_stages"] and not gcbc_again["stale_stages"]
    # a finished stage is not silently reused under another config
    changed = compose_cfg("pipeline_smoke", [f"data_dir={tmp_path / 'data'}", f"cache_dir={tmp_path / 'cache'}",
                                             "size.batch_size=32"])
    assert changed.size.batch_size == 32
    with pytest.raises(OGBenchInputError, match="different config"):
        run_pipeline(changed, run, compose_stage=compose_train, progress=False)
    # nor on another HILP model than the one it was trained on
    hilp_file = run / "hilp" / "hilp_model.pt"
    blob = torch.load(hilp_file, weights_only=False)
    blob["step"] += 1
    torch.save(blob, hilp_file)
    stale = run_pipeline(gcbc_cfg, run, compose_stage=compose_train, progress=False)
    assert {"ebm", "ebm_paper"} <= set(stale["stale_stages"]) and "ebm" not in stale["evaluation"]
    with pytest.raises(OGBenchInputError, match="another hilp model"):
        run_pipeline(cfg, run, compose_stage=compose_train, progress=False)
    # an energy model is never reused on top of a retrained HILP model
    hilp_file.unlink()
    with pytest.raises(OGBenchInputError, match="previous hilp model"):
        run_pipeline(cfg, run, compose_stage=compose_train, progress=False)


def test_pipeline_config_overrides_size_steps_and_sweep_layout(compose_cfg):
    cfg = compose_cfg("pipeline", ["size=paper", 'overrides.hilp=["train.steps=7"]'])
    assert cfg.size.name == "paper" and list(cfg.stage_defaults.hilp) == ["train.steps=1000000",
                                                                                    "agent.eval.planning=true"]
    assert list(cfg.overrides.hilp) == ["train.steps=7"] and cfg.agent.name == "ebm"
    assert cfg.task == "pointmaze-medium-navigate"  # the agent group does not override the pipeline's fields
    assert compose_cfg("pipeline", ["agent=hilp"]).agent.name == "hilp"
    default = compose_cfg("pipeline", [])
    assert default.size.name == "cpu" and default.size.pipeline_hilp_steps == 30000 and default.data_seed == 0
    assert agent_chain("ebm") == ["hilp", "ebm"] and agent_chain("hilp") == ["hilp"]
    assert agent_chain("ebm_paper") == ["hilp", "ebm_paper"] and agent_chain("gciql") == ["gciql"]


def test_the_paper_energy_model_trains_beside_the_default_one_unless_told_not_to(compose_cfg):
    from torchrl_ebm.trainers.pipeline import pipeline_chain, stage_overrides

    chain = {args: pipeline_chain(compose_cfg("pipeline", list(args))) for args in
             [(), ("~with_agents",), ("with_agents.ebm=[]",), ("agent=ebm_paper",), ("agent=gcbc",), ("agent=hilp",),
              ("agent=gcbc", "+with_agents.gcbc=[ebm]")]}
    assert chain[()] == ["hilp", "ebm", "ebm_paper"]
    assert chain[("~with_agents",)] == chain[("with_agents.ebm=[]",)] == ["hilp", "ebm"]
    assert chain[("agent=ebm_paper",)] == ["hilp", "ebm_paper"]  # companions are per final agent
    assert chain[("agent=gcbc",)] == ["gcbc"] and chain[("agent=hilp",)] == ["hilp"]
    assert chain[("agent=gcbc", "+with_agents.gcbc=[ebm]")] == ["gcbc", "hilp", "ebm"]
    default = compose_cfg("pipeline", [])
    stages = stage_overrides(default, "/run")
    assert list(stages) == ["hilp", "ebm", "ebm_paper"]
    assert "agent.hilp_checkpoint=/run/hilp/hilp_model.pt" in stages["ebm_paper"]  # the same HILP model
    assert list(stage_overrides(default, "/run", companions=False)) == ["hilp", "ebm"]  # table_cost's cells
    with pytest.raises(OGBenchInputError, match="with_agents.ebm must be a list"):
        pipeline_chain(compose_cfg("pipeline", ["with_agents.ebm=ebm_paper"]))


def test_episodes_per_task_reaches_every_stage_as_its_own_override_would(compose_cfg, compose_train):
    from torchrl_ebm.trainers.pipeline import stage_overrides

    def stage_cfgs(args):
        return {stage: OmegaConf.to_yaml(compose_train(o), resolve=True)
                for stage, o in stage_overrides(compose_cfg("pipeline", args), "/run").items()}

    one = stage_cfgs(["episodes_per_task=50"])
    each = stage_cfgs([f'overrides.{s}=["eval.episodes_per_task=50"]' for s in ("hilp", "ebm", "ebm_paper")])
    assert one == each and "episodes_per_task: 50" in one["ebm_paper"]  # a published run of either form is reused
    assert "episodes_per_task: 20" in stage_cfgs([])["hilp"]  # null: train.yaml's
    # a stage's own override still wins
    assert "episodes_per_task: 5" in stage_cfgs(["episodes_per_task=50", 'overrides.hilp=["eval.episodes_per_task=5"]'])["hilp"]
    for bad in ("0", "-3", "true", "fifty"):
        with pytest.raises(OGBenchInputError, match="episodes_per_task must be a positive integer"):
            stage_overrides(compose_cfg("pipeline", [f"episodes_per_task={bad}"]), "/run")


def test_unavailable_device_is_a_clear_error():
    from torchrl_ebm.trainers import resolve_device

    assert resolve_device("cpu") == torch.device("cpu")
    with pytest.raises(OGBenchInputError, match="not a torch device"):
        resolve_device("gpu0")
    if not torch.cuda.is_available():
        with pytest.raises(OGBenchInputError, match="CUDA is not available"):
            resolve_device("cuda")


def test_antmaze_pipeline_runs_end_to_end_with_an_expert_file(tmp_path, compose_cfg, compose_train):
    """The ant's 29-D observation through dataset generation (the expert given as a file), HILP, the energy
    model, evaluation and figures; a random-weight expert: the plumbing, not the numbers."""
    from torchrl_ebm.experts import make_sac_actor, save_ant_expert

    torch.manual_seed(0)
    expert = save_ant_expert(make_sac_actor(num_cells=(16, 16)), tmp_path / "ant.pt", hidden=(16, 16), env_steps=0)
    cfg = compose_cfg("pipeline_smoke", ["task=antmaze-medium-navigate", f"data_dir={tmp_path / 'data'}",
                                         f"cache_dir={tmp_path / 'cache'}", f"+generate.expert={expert}",
                                         "with_agents.ebm=[]"])  # (the paper's energy model left out: the plumbing)
    results = run_pipeline(cfg, tmp_path / "run", compose_stage=compose_train, progress=False)
    assert results["task"] == "antmaze-medium-navigate" and set(results["evaluation"]) == {"hilp", "hilp_plan", "ebm"}
    assert results["stages"] == ["hilp", "ebm"] and not (tmp_path / "run" / "ebm_paper").exists()
    hilp = torch.load(tmp_path / "run" / "hilp" / "hilp_model.pt", weights_only=False)
    assert hilp["state_dict"]["encoder.ensemble.params.0.weight"].shape[-1] == 29
    meta = json.loads((tmp_path / "data" / "antmaze-medium-navigate-v0.json").read_text())
    assert meta["num_episodes"] == 10 and meta["episode_length"] == 100
    assert (tmp_path / "run" / "figures" / "latent_plan.png").is_file()


def test_task_defaults_apply_per_task_family_and_size(compose_cfg):
    """The pipeline's per-task budget: antmaze's and the large pointmazes' HILP trains size.steps at the cpu
    size, the giant pointmazes' 100k, pointmaze-medium's the pipeline default; the run's own overrides still
    win; a malformed entry is refused by name."""
    ant = compose_cfg("pipeline", ["task=antmaze-medium-navigate"])
    assert task_stage_defaults(ant, "hilp") == ["train.steps=50000"] and task_stage_defaults(ant, "ebm") == []
    assert task_stage_defaults(compose_cfg("pipeline", []), "hilp") == []  # medium: the pipeline's 30k
    large = compose_cfg("pipeline", ["task=pointmaze-large-navigate"])  # chosen on large's validation pairs
    assert task_stage_defaults(large, "hilp") == ["train.steps=50000"]
    giant = compose_cfg("pipeline", ["task=pointmaze-giant-stitch"])  # chosen on giant's validation pairs
    assert task_stage_defaults(giant, "hilp") == ["train.steps=100000"]
    assert task_stage_defaults(compose_cfg("pipeline", ["task=antmaze-medium-navigate", "size=paper"]), "hilp") == []
    cfg = compose_cfg("pipeline", ["task=pointmaze-giant-stitch"])
    cfg.task_defaults = [{"tasks": ["pointmaze-giant-*"], "stages": {"hilp": ["train.steps=1", "agent.x=1"]}},
                         {"tasks": ["*-stitch"], "stages": {"hilp": ["train.steps=2"]}},
                         {"tasks": ["antmaze-*"], "stages": {"hilp": ["train.steps=3"]}}]
    assert task_stage_defaults(cfg, "hilp") == ["train.steps=1", "agent.x=1", "train.steps=2"]  # later wins in hydra
    cfg.task_defaults = [{"task": ["*"]}]
    with pytest.raises(OGBenchInputError, match=r"task_defaults\[0\]"):
        task_stage_defaults(cfg, "hilp")
    cfg.task_defaults = [{"tasks": "antmaze-*"}]  # a string would match character by character
    with pytest.raises(OGBenchInputError, match=r"task_defaults\[0\].tasks must be a list"):
        task_stage_defaults(cfg, "hilp")
    cfg.task_defaults = [{"tasks": ["*"], "stages": {"hilp": "train.steps=1"}}]
    with pytest.raises(OGBenchInputError, match=r"stages.hilp must be a list"):
        task_stage_defaults(cfg, "hilp")


def test_the_report_says_how_often_the_ant_turned_over(tmp_path):
    from torchrl_ebm.trainers.pipeline import write_report

    def ev(rate, turned=None):
        out = {"per_task": {"task1": rate, "task2": 0.0}, "overall": rate / 2, "episodes_per_task": 50}
        return out if turned is None else {**out, "turned_over": {"task1": turned, "task2": 0.5}}

    res = {"task": "antmaze-medium-navigate", "seed": 0, "size": "cpu", "latent_maze_spearman": 0.9,
           "evaluation": {"hilp": ev(0.1, 0.8), "ebm": ev(0.6, 0.2)}, "wall_seconds": {"hilp": 1.0},
           "figures": {}, "config": {}}
    write_report(tmp_path, res)
    text = (tmp_path / "report.md").read_text()
    assert "Episodes per task: 50. Latent/maze-distance Spearman: 0.900." in text
    assert "| HILP | 80 | 50 | 65.0 |" in text and "| EBM planner | 20 | 50 | 35.0 |" in text
    res["evaluation"] = {"hilp": ev(0.1)}  # pointmaze: no such table
    write_report(tmp_path, res)
    assert "turned over" not in (tmp_path / "report.md").read_text()


def test_a_finished_stage_saved_before_a_null_field_existed_is_reused(tmp_path):
    from torchrl_ebm.trainers.pipeline import _check_finished_stage

    stage = tmp_path / "hilp"
    stage.mkdir()
    (stage / "results.json").write_text(json.dumps({"requires": {}}))
    (stage / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create({"seed": 0, "agent": {"loss": {"tau": 0.005}}})))
    _check_finished_stage(stage, OmegaConf.create({"seed": 0, "agent": {"loss": {"tau": 0.005, "skill_tau": None}}}))
    with pytest.raises(OGBenchInputError, match=r"different config.*agent\.loss\.skill_tau: \(absent\) != 0\.02"):
        _check_finished_stage(stage, OmegaConf.create({"seed": 0, "agent": {"loss": {"tau": 0.005, "skill_tau": 0.02}}}))
    with pytest.raises(OGBenchInputError, match=r"different config.*seed: 0 != 1"):
        _check_finished_stage(stage, OmegaConf.create({"seed": 1, "agent": {"loss": {"tau": 0.005}}}))


def test_generate_resume_is_not_a_dataset_setting_of_a_published_run(tmp_path, compose_cfg):
    """A summary published before ``generate.resume`` existed is still this run's (resuming writes the same
    files); a field that does change the dataset still refuses it, by name."""
    from torchrl_ebm.trainers.pipeline import _dataset_settings
    from torchrl_ebm.trainers.publish import check_published

    now = OmegaConf.to_container(compose_cfg("pipeline", ["task=pointmaze-medium-navigate"]), resolve=True)
    assert now["generate"]["resume"] is True
    older = json.loads(json.dumps(now))
    del older["generate"]["resume"]
    check_published(tmp_path / "results.json", _dataset_settings(now), _dataset_settings(older))
    check_published(tmp_path / "results.json", _dataset_settings({**now, "generate": {**now["generate"], "resume": False}}),
                    _dataset_settings(older))
    older["generate"]["expert"] = "other_expert.pt"
    with pytest.raises(OGBenchInputError, match="expert"):
        check_published(tmp_path / "results.json", _dataset_settings(now), _dataset_settings(older))
