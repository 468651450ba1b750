"""The table's cost on this machine (torchrl_ebm.trainers.table_cost): priced from its own measurements."""
from __future__ import annotations

import json

import pytest

from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.tasks import get_task
from torchrl_ebm.trainers.table_cost import evaluation_fractions, run_table_cost, to_markdown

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


def _fake_run(path, method, env_steps, episodes=2, wall=False):
    path.parent.mkdir(parents=True, exist_ok=True)
    res = {"task": TASK, "seed": 0, "final": {method: {"per_task": {f"task{i}": 0.5 for i in range(1, 6)},
                                                       "episodes_per_task": episodes, "env_steps": env_steps}}}
    if wall:
        res["wall_seconds"] = {"dataset": 0.0}
    path.write_text(json.dumps(res))


def test_evaluation_fractions_read_env_steps_over_the_time_limit(tmp_path):
    _fake_run(tmp_path / "a" / "results.json", "gcbc", env_steps=2500)
    _fake_run(tmp_path / "b" / "results.json", "gcbc", env_steps=5000)
    _fake_run(tmp_path / "c" / "results.json", "gcbc", env_steps=9999, wall=True)  # a pipeline summary: skipped
    limit = 5 * 2 * get_task(TASK).eval_episode_length  # 5 tasks x 2 episodes x 1000 steps
    out = evaluation_fractions([f"{tmp_path}/**/results.json", f"{tmp_path}/a/results.json"])  # a file once
    assert out == {(TASK, "gcbc"): [2500 / limit, 5000 / limit]}


def test_the_table_is_priced_from_its_measurements(compose_cfg, compose_train, tmp_path):
    _fake_run(tmp_path / "runs" / "results.json", "gcbc", env_steps=2500)
    cfg = _cfg(compose_cfg, tmp_path)
    res = run_table_cost(cfg, lambda o: compose_cfg("pipeline", o), compose_train, progress=False)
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


@pytest.mark.parametrize("override, message", [
    ("methods=[nope]", "nope"),
    ("tasks=[pointmaze-tiny-navigate]", "tiny"),
    ("evaluation.horizons=[6,3]", "evaluation.horizons"),
    ("generation.episodes=[2]", "generation.episodes"),
    ("seeds=0", "seeds"),
    ("timing.rounds=0", "timing.rounds"),
])
def test_bad_settings_name_themselves(compose_cfg, compose_train, tmp_path, override, message):
    with pytest.raises(OGBenchInputError, match=message):
        run_table_cost(_cfg(compose_cfg, tmp_path, override), lambda o: compose_cfg("pipeline", o), compose_train,
                       progress=False)
