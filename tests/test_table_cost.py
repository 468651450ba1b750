"""The table's cost on this machine (torchrl_ebm.trainers.table_cost): priced from its own measurements."""
from __future__ import annotations

import json

import pytest
import torch

from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.tasks import get_task
from torchrl_ebm.trainers.table_cost import evaluation_fractions, linear_fit, measurement_family, \
    run_table_cost, to_markdown

TASK = "pointmaze-medium-navigate"


def _cfg(compose_cfg, tmp_path, *extra):
    cfg = compose_cfg("table_cost", [f"tasks=[{TASK}]", "methods=[gcbc,ebm,ebm_paper]", "seeds=2", "threads=1",
                                     "timing.warmup_steps=1", "timing.steps_per_round=1", "timing.rounds=2",
                                     "evaluation.episodes_per_task=2", "evaluation.horizons=[3,6]", "evaluation.rounds=1",
                                     "generation.episodes=[1,2]", "generation.episode_length=10",
                                     f"results=[{tmp_path}/**/results.json]", *extra])
    # the pipeline's own overrides (the tiny size; the energy model eager: compiling it takes longer than the test)
    cfg.pipeline_overrides = ["size=tiny", 'overrides.ebm=["agent.compile=false"]',
                              'overrides.ebm_paper=["agent.compile=false"]']
    return cfg


def _fake_run(path, method, env_steps, episodes=2, wall=False, size="tiny", max_steps=None):
    path.parent.mkdir(parents=True, exist_ok=True)
    res = {"task": TASK, "seed": 0, "size": size, "config": {"eval": {"max_episode_steps": max_steps}},
           "final": {method: {"per_task": {f"task{i}": 0.5 for i in range(1, 6)}, "episodes_per_task": episodes,
                              "env_steps": env_steps}}}
    if wall:
        res["wall_seconds"] = {"dataset": 0.0}
    path.write_text(json.dumps(res))


def test_evaluation_fractions_read_env_steps_over_the_time_limit(tmp_path):
    _fake_run(tmp_path / "a" / "results.json", "gcbc", env_steps=2500)
    _fake_run(tmp_path / "b" / "results.json", "gcbc", env_steps=5000)
    _fake_run(tmp_path / "c" / "results.json", "gcbc", env_steps=9999, wall=True)  # a pipeline summary: skipped
    _fake_run(tmp_path / "d" / "results.json", "gcbc", env_steps=9999, size="paper")  # another size: skipped
    _fake_run(tmp_path / "e" / "results.json", "qrl", env_steps=250, max_steps=100)  # evaluated at 100 steps
    (tmp_path / "f").mkdir()
    (tmp_path / "f" / "results.json").write_text("[1, 2]")  # not a results file: skipped
    limit = 5 * 2 * get_task(TASK).eval_episode_length  # 5 tasks x 2 episodes x 1000 steps
    out = evaluation_fractions([f"{tmp_path}/**/results.json", f"{tmp_path}/./a/results.json"], size="tiny")
    assert out == {(TASK, "gcbc"): [2500 / limit, 5000 / limit], (TASK, "qrl"): [250 / 1000]}  # a file once


def test_linear_fit_recovers_rate_and_fixed_part():
    assert linear_fit(100, 3.0 + 0.01 * 100, 300, 3.0 + 0.01 * 300) == pytest.approx((0.01, 3.0))
    assert linear_fit(100, 5.0, 300, 4.0) == (4.0 / 300, 0.0)  # the long run was faster: no fixed part
    assert linear_fit(100, 1.0, 300, 4.0)[1] == 0.0  # never a negative fixed part


def test_measurements_are_shared_within_an_env_family():
    assert measurement_family("pointmaze-giant-stitch") == measurement_family("pointmaze-medium-navigate") == "point"
    assert measurement_family("antmaze-large-explore") == "ant"
    assert measurement_family("PointMaze_Medium-v3") != "point"  # gymnasium-robotics: 4-D observations


def test_the_table_is_priced_from_its_measurements(compose_cfg, compose_train, tmp_path):
    _fake_run(tmp_path / "runs" / "results.json", "gcbc", env_steps=2500)
    cfg = _cfg(compose_cfg, tmp_path)
    threads, state = torch.get_num_threads(), torch.random.get_rng_state()
    torch.set_num_threads(2)
    try:
        res = run_table_cost(cfg, lambda o: compose_cfg("pipeline", o), compose_train, progress=False)
        assert torch.get_num_threads() == 2  # the caller's threads back (the run used threads=1)
    finally:
        torch.set_num_threads(threads)
    from torchrl_ebm.cpu import machine_info

    assert res["machine"]["torch_threads"] == 1 and machine_info().items() <= res["machine"].items()
    assert torch.equal(torch.random.get_rng_state(), state)  # the caller's random stream untouched
    m, stages, seeds = res["measured"], res["stages"], 2
    assert set(stages) == {f"{TASK}/{s}" for s in ("gcbc", "hilp", "ebm", "ebm_paper")}  # HILP once, for two methods
    assert set(m["evaluations"]) == {"gcbc/point", "hilp/point", "hilp_plan/point", "ebm/point", "ebm_paper/point"}
    assert all(len(u["rounds"]) == 2 for u in m["updates"].values())  # every update in each round
    for key, e in stages.items():
        stage = key.split("/")[1]
        assert e["steps"] == 20 and e["evaluations"] == 1  # size=tiny: 20 steps; the pipeline evaluates at the end only
        assert e["train_seconds"] == pytest.approx(20 * m["updates"][f"{stage}/point"]["seconds_per_step"])
        for name, x in e["methods"].items():
            ev = m["evaluations"][f"{name}/point"]
            f = 2500 / 10000 if name == "gcbc" else 1.0  # gcbc: the committed run's share; others: the time limit
            assert x["fraction_of_time_limit"] == pytest.approx(f)
            assert x["fraction_from_runs"] == (1 if name == "gcbc" else 0)
            assert x["seconds"] == pytest.approx(ev["fixed_seconds"] + ev["seconds_per_env_step"] * 5 * 2 * 1000 * f)
        assert e["seconds"] == pytest.approx(e["train_seconds"] + sum(x["seconds"] for x in e["methods"].values()))
    hilp = stages[f"{TASK}/hilp"]
    assert set(hilp["methods"]) == {"hilp", "hilp_plan"}  # the pipeline's HILP stage evaluates HILP-Plan too
    cell = res["cells"][f"{TASK}/ebm"]
    assert cell["stages"] == {"hilp": hilp["seconds"], "ebm": stages[f"{TASK}/ebm"]["seconds"]}
    assert cell["seconds"] == pytest.approx(hilp["seconds"] + stages[f"{TASK}/ebm"]["seconds"])
    parts = res["parts"]
    assert parts["hilp training"]["seconds"] == pytest.approx(seeds * hilp["train_seconds"])  # not twice
    assert parts["hilp_plan evaluation"]["seconds"] == pytest.approx(seeds * hilp["methods"]["hilp_plan"]["seconds"])
    transitions, workers = res["datasets"][get_task(TASK).name]["transitions"], res["datasets"][TASK]["workers"]
    assert transitions == 1100 * 1000  # OGBench's 1000 + 100 val episodes of 1000 steps
    assert parts["dataset generation"]["seconds"] == pytest.approx(
        m["generation"]["point"]["seconds_per_transition"] * transitions / workers)
    assert m["generation"]["point"]["transitions"] == [10, 20]  # 1 and 2 episodes of 10 steps (no val episode)
    assert res["total_seconds"] == pytest.approx(sum(p["seconds"] for p in parts.values()))
    assert sum(p["share"] for p in parts.values()) == pytest.approx(1.0)
    md = to_markdown(res)
    assert "| pointmaze-medium-navigate |" in md and "upper bound" in md and "ebm_paper" in md


def test_intermediate_evaluations_are_priced(compose_cfg, compose_train, tmp_path):
    cfg = _cfg(compose_cfg, tmp_path, "methods=[gcbc]", "seeds=1")
    cfg.pipeline_overrides = ["size=tiny", 'overrides.gcbc=["eval.interval=5","eval.max_episode_steps=300"]']
    res = run_table_cost(cfg, lambda o: compose_cfg("pipeline", o), compose_train, progress=False)
    e, ev = res["stages"][f"{TASK}/gcbc"], res["measured"]["evaluations"]["gcbc/point"]
    assert e["evaluations"] == 4  # at steps 5, 10, 15 and the end (20)
    one = ev["fixed_seconds"] + ev["seconds_per_env_step"] * 5 * 2 * 300  # the stage's 300-step limit
    assert e["methods"]["gcbc"]["seconds_per_evaluation"] == pytest.approx(one)
    assert e["methods"]["gcbc"]["seconds"] == pytest.approx(4 * one)


@pytest.mark.parametrize("override, message", [
    ("methods=[nope]", "nope"),
    ("tasks=[pointmaze-tiny-navigate]", "tiny"),
    ("evaluation.horizons=[6,3]", "evaluation.horizons"),
    ("generation.episodes=[2]", "generation.episodes"),
    ("seeds=0", "seeds"),
    ("timing.rounds=0", "timing.rounds"),
    ("timing.warmup_steps=-1", "warmup_steps"),
    ("threads=0", "threads"),
    ("evaluation.horizons=[3,6.5]", "evaluation.horizons"),
    ("methods=[gcbc,gcbc]", "more than once"),
    ("tasks=[pointmaze-medium-navigate,pointmaze-medium-navigate-v0]", "more than once"),
    ("pipeline_overrides", "pipeline_overrides"),  # (set below: a cell's seed)
])
def test_bad_settings_name_themselves(compose_cfg, compose_train, tmp_path, override, message):
    cfg = _cfg(compose_cfg, tmp_path, *([] if override == "pipeline_overrides" else [override]))
    if override == "pipeline_overrides":
        cfg.pipeline_overrides = ["size=tiny", "seed=3"]
    with pytest.raises(OGBenchInputError, match=message):
        run_table_cost(cfg, lambda o: compose_cfg("pipeline", o), compose_train, progress=False)


def test_a_device_override_is_refused(compose_cfg, compose_train, tmp_path):
    cfg = _cfg(compose_cfg, tmp_path, "methods=[gcbc]")
    cfg.pipeline_overrides = ["size=tiny", "device=cuda"]
    with pytest.raises(OGBenchInputError, match="device=cuda"):
        run_table_cost(cfg, lambda o: compose_cfg("pipeline", o), compose_train, progress=False)
