"""The results table: mean ± std over seeds per task and method, the published columns, the figures."""
import glob
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from torchrl_ebm.agents import method_names
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.viz import build_table
from torchrl_ebm.viz.table import costs, full_table_cost

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
PUBLISHED = yaml.safe_load((RECIPES / "config" / "published_ogbench.yaml").read_text())


def table(globs, out, size=None):
    return build_table(globs, out, size, names=method_names(), published=PUBLISHED)


def _result(path, task, seed, ebm, hilp):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"task": task, "seed": seed,
                                "evaluation": {"ebm": {"overall": ebm}, "hilp": {"overall": hilp}}}))


def test_table_mean_std_and_figures(tmp_path):
    _result(tmp_path / "a" / "results.json", "pointmaze-medium-navigate", 0, 0.6, 0.4)
    _result(tmp_path / "b" / "results.json", "pointmaze-medium-navigate", 1, 0.8, 0.5)
    _result(tmp_path / "c" / "results.json", "pointmaze-large-stitch-v0", 0, 0.2, 0.1)
    info = table([str(tmp_path / "**" / "results.json")], tmp_path / "out")
    assert len(info["files"]) == 3
    md = (tmp_path / "out" / "table.md").read_text()
    assert "| pointmaze-medium-navigate | 45.0 ± 5.0 (2) | 70.0 ± 10.0 (2) |" in md
    assert "| pointmaze-large-stitch | 10.0 ± 0.0 (1) | 20.0 ± 0.0 (1) |" in md
    assert "GCIQL (published)" in md and "| average | 27.5 | 45.0 |" in md
    for png in ("success_vs_maze_size.png", "success_per_category.png"):
        assert (tmp_path / "out" / png).read_bytes()[:4] == b"\x89PNG"


def test_gym_robotics_rows_stay_out_of_the_ogbench_average(tmp_path):
    _result(tmp_path / "a" / "results.json", "pointmaze-medium-navigate", 0, 0.6, 0.4)
    _result(tmp_path / "b" / "results.json", "PointMaze_Medium-v3", 0, 1.0, 1.0)
    table([str(tmp_path / "**" / "results.json")], tmp_path / "out")
    md = (tmp_path / "out" / "table.md").read_text().splitlines()
    rows = [line.split(" | ")[0] for line in md if line.startswith("| ")]
    assert rows[1:] == ["| pointmaze-medium-navigate", "| average", "| PointMaze_Medium-v3 (gymnasium-robotics, not OGBench)"]
    assert any(line.startswith("| average | 40.0 | 60.0 |") for line in md)  # OGBench's task alone


def test_table_refuses_mixed_sizes_and_filters_by_size(tmp_path):
    import pytest

    from torchrl_ebm.errors import OGBenchInputError

    for name, size, ebm in (("a", "cpu", 0.6), ("b", "paper", 0.9)):
        p = tmp_path / name / "results.json"
        p.parent.mkdir(parents=True)
        p.write_text(json.dumps({"task": "pointmaze-medium-navigate", "seed": 0, "size": size,
                                 "evaluation": {"ebm": {"overall": ebm}}}))
    with pytest.raises(OGBenchInputError, match="several sizes"):
        table([str(tmp_path / "**" / "results.json")], tmp_path / "out")
    table([str(tmp_path / "**" / "results.json")], tmp_path / "out", size="paper")
    assert "| pointmaze-medium-navigate | 90.0 ± 0.0 (1) |" in (tmp_path / "out" / "table.md").read_text()


def test_table_recipe_finds_the_methods_through_the_registry(tmp_path):
    _result(tmp_path / "runs" / "a" / "results.json", "pointmaze-medium-navigate", 0, 0.6, 0.4)
    out = subprocess.run([sys.executable, str(RECIPES / "table.py"), f"runs=[{tmp_path}/runs/**/results.json]",
                          f"out={tmp_path / 'out'}"], capture_output=True, text=True, check=True, cwd=tmp_path).stdout
    assert "| dataset | HILP (ours) | EBM planner (ours) |" in out
    assert "1 result files" in out


def test_each_measured_column_states_the_budget_of_the_run_that_trained_it(tmp_path):
    def stage(name, agent, steps, methods):
        p = tmp_path / name / "results.json"
        p.parent.mkdir(parents=True)
        p.write_text(json.dumps({"task": "pointmaze-medium-navigate", "seed": 0, "size": "cpu", "agent": agent,
                                 "steps": steps, "batch_size": 256,
                                 "final": {m: {"overall": 0.5, "episodes_per_task": 50} for m in methods}}))

    stage("hilp", "hilp", 30000, ["hilp", "hilp_plan"])
    stage("ebm", "ebm", 10000, ["ebm", "hilp"])  # re-evaluates HILP on its own episodes
    table([str(tmp_path / "**" / "results.json")], tmp_path / "out")
    md = (tmp_path / "out" / "table.md").read_text()
    assert "- HILP: 30000 steps x batch 256, 50 episodes/task (cpu)" in md  # not the energy model's 10000
    assert "- EBM planner: 10000 steps x batch 256, 50 episodes/task (cpu)" in md
    assert "- HILP-Plan: 30000 steps" in md


def test_the_cost_of_each_cell_is_the_measured_training_time(tmp_path):
    def write(name, res):
        p = tmp_path / name / "results.json"
        p.parent.mkdir(parents=True)
        final = {res["agent"]: {"overall": 0.5}} if "agent" in res else {}
        p.write_text(json.dumps({"task": "pointmaze-medium-navigate", "size": "cpu", "final": final, **res}))

    write("pipe", {"seed": 0, "wall_seconds": {"dataset": 40.0, "hilp": 999.0, "figures": 2.0}, "evaluation": {}})
    # seed 1 found the dataset on disk: its dataset stage is no cost (only its figures count)
    write("pipe1", {"seed": 1, "wall_seconds": {"dataset": 0.01, "figures": 2.0}, "evaluation": {},
                    "dataset_generated": False})
    write("pipe/hilp", {"seed": 0, "agent": "hilp", "train_seconds_this_run": 900.0})
    for s in (0, 1):  # one seed stack of two seeds: 600 s in all
        write(f"stack/seed{s}", {"seed": s, "agent": "gciql",
                                 "trained_with": {"seed_stack": [0, 1], "train_seconds_all_seeds": 600.0}})
    table([str(tmp_path / "**" / "results.json")], tmp_path / "out")
    cost = (tmp_path / "out" / "cost.md").read_text()
    assert "| pointmaze-medium-navigate | gciql | 2 | 300 | 600 |" in cost
    assert "| pointmaze-medium-navigate | hilp | 1 | 900 | 900 |" in cost
    assert "| pointmaze-medium-navigate | pipeline dataset | 1 | 40 | 40 |" in cost and "All runs: 1544 s" in cost
    # the whole table (6 pointmaze + 8 antmaze tasks x 3 seeds) at these costs; antmaze borrows pointmaze's
    assert "| gciql | 300 (2) | 300 (2) from pointmaze | 3.5 | 25% |" in cost  # 300 s x 14 tasks x 3 seeds = 3.5 h, of 14.2 h
    assert "| pipeline dataset | 40 (1) | 40 (1) from pointmaze | 0.2 | 1% |" in cost  # once per task: 560 s
    est = full_table_cost(costs(sorted(glob.glob(str(tmp_path / "**" / "results.json"), recursive=True))))
    assert est["hilp"]["seconds"] == 900 * 14 * 3 and est["pipeline figures"]["seconds"] == 2 * 14 * 3
    assert est["pipeline dataset"]["seconds"] == 40 * 14


def test_each_pipeline_run_is_listed_with_its_budget_wall_time_machine_and_commit(tmp_path):
    from torchrl_ebm.viz.table import pipeline_runs

    def write(rel, res):
        p = tmp_path / rel / "results.json"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps({"task": "pointmaze-giant-stitch", "size": "cpu", **res}))

    machine = {"cpu": "Some CPU", "cores": 2, "isa": "avx2", "torch": "2.13.0"}
    evaluation = {"ebm": {"overall": 0.5, "episodes_per_task": 50}, "hilp": {"overall": 0.1, "episodes_per_task": 50}}
    write("s1", {"seed": 1, "stages": ["hilp", "ebm"], "other_stages": {}, "evaluation": evaluation,
                 "wall_seconds": {"dataset": 60.0, "hilp": 5400.0, "ebm": 600.0, "figures": 0.0},
                 "reused_stages": [], "train_seconds": {"hilp": 5000.0, "ebm": 500.0}, "machine": machine,
                 "code": {"commit": "abcdef0123", "dirty": True},
                 "config": {"hilp": {"train": {"steps": 100000, "batch_size": 256}},
                            "ebm": {"train": {"steps": 10000, "batch_size": 256}}}})
    # an older summary: no train_seconds / reused_stages / machine fields; its stages' files hold the rest
    write("s0", {"seed": 0, "stages": ["hilp", "ebm"], "other_stages": {"gcbc": "gcbc/results.json"},
                 "evaluation": evaluation, "wall_seconds": {"dataset": 0.0, "hilp": 0.2, "ebm": 1200.0}, "config": {}})
    for stage, steps, secs in (("hilp", 30000, 3000.0), ("ebm", 10000, 900.0), ("gcbc", 50000, 700.0)):
        write(f"s0/{stage}", {"seed": 0, "agent": stage, "steps": steps, "batch_size": 128,
                              "train_seconds_this_run": secs, "final": {}})
    rows = pipeline_runs(sorted(glob.glob(str(tmp_path / "**" / "results.json"), recursive=True)))
    assert [(r["seed"], r["earlier_stages"]) for r in rows] == [(0, ["hilp", "gcbc"]), (1, [])]  # the stage files: no rows
    assert rows[0]["budget"] == {"hilp": (30000, 128), "ebm": (10000, 128), "gcbc": (50000, 128)}
    assert rows[0]["train_seconds"] == {"hilp": 3000.0, "ebm": 900.0, "gcbc": 700.0}
    assert rows[1]["wall_minutes"] == pytest.approx(6060 / 60)
    table([str(tmp_path / "**" / "results.json")], tmp_path / "out")
    md = (tmp_path / "out" / "table.md").read_text()
    assert ("| pointmaze-giant-stitch | 0 | hilp 30k x 128, ebm 10k x 128, gcbc 50k x 128 | 50 | hilp 3000 / ebm 900 / "
            "gcbc 700 | 20 | hilp, gcbc | – | – |") in md
    assert ("| pointmaze-giant-stitch | 1 | hilp 100k x 256, ebm 10k x 256 | 50 | hilp 5000 / ebm 500 | 101 | – "
            "| Some CPU, 2 cores, avx2 | abcdef0 (dirty) |") in md


def test_docs_section_is_regenerated_between_its_markers(tmp_path):
    from torchrl_ebm.viz.table import DOCS_BEGIN, DOCS_END, write_docs_section

    out = tmp_path / "out"
    out.mkdir()
    (out / "table.md").write_text("| dataset | EBM planner (ours) |\n|---|---|\n| x | 1 |")
    for name in ("success_vs_maze_size.png", "success_per_category.png"):
        (out / name).write_bytes(b"png")
    doc = tmp_path / "docs" / "results.md"
    doc.parent.mkdir()
    doc.write_text(f"# Results\n\nbefore\n{DOCS_BEGIN}\nstale table\n{DOCS_END}\nafter\n")
    write_docs_section(doc, out, ["results/**/results.json"])
    text = doc.read_text()
    assert text.startswith("# Results\n\nbefore\n") and text.endswith(f"{DOCS_END}\nafter\n")
    assert "stale table" not in text and "| x | 1 |" in text
    assert "runs=[results/**/results.json]" in text and "](figures/results_success_vs_maze_size.png)" in text
    assert (doc.parent / "figures" / "results_success_per_category.png").read_bytes() == b"png"
    write_docs_section(doc, out, ["results/**/results.json"])  # idempotent
    assert doc.read_text() == text
    assert "latent_spearman" not in text  # no HILP encoder's figure in out: none linked
    (out / "latent_spearman.png").write_bytes(b"png2")
    write_docs_section(doc, out, ["results/**/results.json"])
    assert "](figures/results_latent_spearman.png)" in doc.read_text()
    assert (doc.parent / "figures" / "results_latent_spearman.png").read_bytes() == b"png2"
    doc.write_text("no markers")
    with pytest.raises(OGBenchInputError, match="results-table:begin"):
        write_docs_section(doc, out, ["x"])


def test_table_families_are_ogbench_point_and_ant_mazes_only():
    from torchrl_ebm.viz.table import table_family

    assert table_family("pointmaze-giant-stitch") == "pointmaze"
    assert table_family("antmaze-medium-explore") == "antmaze"
    assert table_family("PointMaze_Medium-v3") is None  # gymnasium-robotics: outside the table and its cost
    cost = {("PointMaze_Medium-v3", "hilp"): [5.0], ("antmaze-medium-navigate", "hilp"): [10.0]}
    assert full_table_cost(cost)["hilp"]["seconds"] == 10.0 * 14 * 3


def test_latent_geometry_per_task_from_hilp_runs_and_pipeline_summaries(tmp_path):
    from torchrl_ebm.viz.table import descents, representation, shortcuts

    def write(name, res):
        p = tmp_path / name / "results.json"
        p.parent.mkdir(parents=True)
        p.write_text(json.dumps(res))

    # a train.py HILP run, a pipeline summary (its HILP stage's Spearman), and a run with no encoder
    write("a", {"task": "pointmaze-giant-stitch", "seed": 0, "agent": "hilp",
                "final": {"hilp": {"overall": 0.1}, "latent_maze_correlation": {"spearman": 0.5},
                          "latent_shortcuts": {"reference": "same_maze_distance",
                                               "pairs": [{"cells": [[1, 1], [3, 1]], "relative": 0.8}]},
                          "latent_descent": {"reach": 0.75, "tasks": []}}})
    write("b", {"task": "pointmaze-giant-stitch", "seed": 1, "latent_maze_spearman": 0.7,
                "latent_descent": {"reach": 0.25, "tasks": []},
                "latent_shortcuts": {"reference": "same_maze_distance",
                                     "pairs": [{"cells": [[1, 1], [1, 3]], "relative": 0.4},
                                               {"cells": [[1, 1], [2, 3]], "relative": 0.6}]},
                "evaluation": {"hilp": {"overall": 0.3}, "ebm": {"overall": 0.6}}})
    write("c", {"task": "pointmaze-medium-navigate", "seed": 0, "agent": "gcbc", "final": {"gcbc": {"overall": 0.2},
                "latent_maze_correlation": {"spearman": 0.1}}})  # not a HILP encoder's: left out
    write("d", {"task": "PointMaze_Medium-v3", "seed": 0, "latent_maze_spearman": 0.9,
                "latent_shortcuts": {"pairs": [{"cells": [[1, 1], [1, 3]], "relative": 0.1}]},  # per hop: left out
                "evaluation": {"hilp": {"overall": 0.5}}})  # outside OGBench: marked in the table, not plotted
    paths = sorted(glob.glob(str(tmp_path / "**" / "results.json"), recursive=True))
    want = {"pointmaze-giant-stitch": {0: 0.5, 1: 0.7}, "PointMaze_Medium-v3": {0: 0.9}}
    assert representation(paths) == want
    # the most wall-crossing pair of each encoder (the first of its pairs): seed 0's 0.8, seed 1's 0.4
    assert shortcuts(paths) == {"pointmaze-giant-stitch": {0: 0.8, 1: 0.4}}
    assert descents(paths) == {"pointmaze-giant-stitch": {0: 0.75, 1: 0.25}}
    info = table([str(tmp_path / "**" / "results.json")], tmp_path / "out")
    assert info["spearman"] == want
    md = (tmp_path / "out" / "table.md").read_text()
    # mean 0.6, population std 0.1; HILP's success over both seeds (10, 30), the energy planner's one seed
    # the shortcut column: mean 0.6, population std 0.2 over the two seeds; none for the older-style run
    # the descent column: 50 ± 25 % over the two seeds
    assert ("| pointmaze-giant-stitch | 0.600 ± 0.100 (2) | 20.0 ± 10.0 (2) | – | 60.0 ± 0.0 (1) | 0.60 ± 0.20 (2) | "
            "50.0 ± 25.0 (2) |") in md
    assert "| PointMaze_Medium-v3 (gymnasium-robotics, not OGBench) | 0.900 ± 0.000 (1) | 50.0 ± 0.0 (1) | – | – | – | – |" in md
    assert (tmp_path / "out" / "latent_spearman.png").read_bytes()[:4] == b"\x89PNG"
    assert "| PointMaze_Medium-v3 (gymnasium-robotics, not OGBench) | 0.900 ± 0.000 (1) |" in md.split("Latent geometry")[1]
    assert md.split("Latent geometry")[1].index("pointmaze-giant-stitch") < md.split("Latent geometry")[1].index("PointMaze")
    # no HILP encoder among the runs: no section and no figure
    only = tmp_path / "only"
    (only / "c").mkdir(parents=True)
    (only / "c" / "results.json").write_text((tmp_path / "c" / "results.json").read_text())
    table([str(only / "**" / "results.json")], tmp_path / "out")  # the same out folder: its old figure goes
    assert "Latent geometry" not in (tmp_path / "out" / "table.md").read_text()
    assert not (tmp_path / "out" / "latent_spearman.png").exists()


def test_latent_profiles_per_task_from_hilp_runs_and_pipeline_summaries(tmp_path):
    from torchrl_ebm.viz.table import plot_profiles, profiles

    def prof(medians):
        d = list(range(1, len(medians) + 1))
        return {"maze_distance": d, "median": medians, "q25": medians, "q75": medians, "pairs": [1] * len(d)}

    def write(name, res):
        p = tmp_path / name / "results.json"
        p.parent.mkdir(parents=True)
        p.write_text(json.dumps(res))

    write("a", {"task": "pointmaze-giant-navigate", "seed": 0, "agent": "hilp",
                "final": {"hilp": {"overall": 0.1}, "latent_profile": prof([10.0, 20.0, 25.0])}})
    write("b", {"task": "pointmaze-giant-navigate", "seed": 1, "latent_profile": prof([12.0, 22.0]),
                "evaluation": {"hilp": {"overall": 0.3}}})
    write("c", {"task": "pointmaze-medium-navigate", "seed": 0, "agent": "hilp",
                "final": {"hilp": {"overall": 0.5}}})  # older than the measurement: none
    paths = sorted(glob.glob(str(tmp_path / "**" / "results.json"), recursive=True))
    got = profiles(paths)
    assert set(got) == {"pointmaze-giant-navigate"} and set(got["pointmaze-giant-navigate"]) == {0, 1}
    assert got["pointmaze-giant-navigate"][1]["median"] == [12.0, 22.0]
    fig = plot_profiles(got)  # the seeds' mean at the distances both have: 1 and 2 cells
    (line,) = fig.axes[0].lines
    assert list(line.get_xdata()) == [1, 2] and list(line.get_ydata()) == [11.0, 21.0]
    table([str(tmp_path / "**" / "results.json")], tmp_path / "out")
    assert (tmp_path / "out" / "latent_profiles.png").read_bytes()[:4] == b"\x89PNG"
    (tmp_path / "a" / "results.json").unlink()
    (tmp_path / "b" / "results.json").unlink()
    table([str(tmp_path / "**" / "results.json")], tmp_path / "out")  # none left: the old figure goes
    assert not (tmp_path / "out" / "latent_profiles.png").exists()


def test_validation_settings_table_marks_the_best_per_task_and_model(tmp_path):
    from torchrl_ebm.viz.table import validation_lines

    def write(name, rate, overrides, policy="ebm", model="run/ebm/ebm_model.pt", pairs=10, goal_pose=None):
        p = tmp_path / name
        p.write_text(json.dumps({"task": "pointmaze-large-navigate", "policy": policy, "checkpoint": model,
                                 "pairs": [{"init_ij": [1, 1], "goal_ij": [2, 2]}] * pairs,
                                 "per_task": {"pair1": rate}, "overall": rate, "episodes_per_task": 20,
                                 "config": {"agent_overrides": overrides, "goal_pose": goal_pose}}))
        return str(p)

    files = [write("a.json", 0.5, []), write("b.json", 0.75, ["planner.steps=3"]),
             write("c.json", 0.25, [], policy="hilp", model="run/hilp/hilp_model.pt")]
    lines = validation_lines(files)
    assert lines[2] == ("| pointmaze-large-navigate | `run/ebm/ebm_model.pt` | ebm | planner.steps=3 | **75.0** | "
                        "10 pairs x 20 |")
    assert lines[3].endswith("| ebm | defaults | 50.0 | 10 pairs x 20 |")
    assert "| hilp | defaults | **25.0** |" in lines[4]  # its own model: best of its group
    # another policy on the same model competes only with its own settings
    lines = validation_lines(files + [write("d.json", 0.9, [], policy="hilp_plan", model="run/ebm/ebm_model.pt")])
    assert any("| hilp_plan | defaults | **90.0** |" in line for line in lines)
    assert any("| ebm | planner.steps=3 | **75.0** |" in line for line in lines)
    # the antmaze goal's body (evaluate.py goal_pose=...) is a setting too; env (OGBench's) is the default
    lines = validation_lines(files + [write("e.json", 0.6, [], goal_pose="dataset"), write("f.json", 0.4, [], goal_pose="env")])
    assert any("| ebm | goal_pose=dataset | 60.0 |" in line for line in lines)
    assert sum("| ebm | defaults |" in line for line in lines) == 2
    assert validation_lines([]) == []
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"task": "pointmaze-large-navigate", "per_task": {"task1": 1.0}, "overall": 1.0}))
    with pytest.raises(OGBenchInputError, match="not a validation-pairs evaluation"):
        validation_lines([str(bad)])


def test_each_category_averages_every_method_over_the_same_tasks():
    from torchrl_ebm.viz.table import plot_categories

    names = method_names()
    cells = {("pointmaze-medium-navigate", "gcbc"): (10.0, 0, 1), ("pointmaze-large-navigate", "gcbc"): (40.0, 0, 1),
             ("pointmaze-medium-navigate", "ebm"): (90.0, 0, 1),
             ("pointmaze-medium-stitch", "gcbc"): (20.0, 0, 1), ("pointmaze-large-stitch", "ebm"): (60.0, 0, 1)}
    tasks = sorted({t for t, _ in cells})
    fig = plot_categories(tasks, ["gcbc", "ebm"], cells, names)
    ax = fig.axes[0]
    heights = [b.get_height() for b in ax.patches]  # gcbc's bars, then ebm's: [navigate, stitch] each
    # navigate: both have medium only in common, so GCBC's large run is left out of its bar (10, not 25)
    assert heights[0] == 10.0 and heights[2] == 90.0
    # stitch: no task in common: each over its own, and the label says so
    assert heights[1] == 20.0 and heights[3] == 60.0
    labels = [t.get_text() for t in ax.get_xticklabels()]
    assert labels == ["pointmaze\nnavigate\n(1 of 2 tasks)", "pointmaze\nstitch\n(tasks differ)"]
    # the published mean of the same method over the same tasks: a tick across its bar
    published = {"pointmaze-medium-navigate": {"GCBC": [9, 6]}, "pointmaze-large-navigate": {"GCBC": [29, 6]},
                 "pointmaze-medium-stitch": {"GCBC": [23, 18]}}
    ax = plot_categories(tasks, ["gcbc", "ebm"], cells, names, published).axes[0]
    ticks = [ln for ln in ax.get_lines()]
    assert [list(ln.get_ydata()) for ln in ticks] == [[9, 9], [23, 23]]  # navigate: medium only, as the bar
    bars = ax.patches[:2]  # gcbc's: navigate, stitch
    for ln, bar in zip(ticks, bars):
        assert np.allclose(ln.get_xdata(), [bar.get_x(), bar.get_x() + bar.get_width()])


def test_the_maze_size_plot_has_a_panel_per_family_and_type_with_the_published_lines_beside_ours():
    from torchrl_ebm.viz.table import plot_maze_size

    names = method_names()
    cells = {("pointmaze-medium-navigate", "gcbc"): (10.0, 2.0, 2), ("pointmaze-large-navigate", "gcbc"): (40.0, 0, 1),
             ("pointmaze-medium-navigate", "ebm"): (90.0, 1.0, 2), ("pointmaze-medium-stitch", "ebm"): (60.0, 0, 1),
             ("antmaze-medium-navigate", "ebm"): (20.0, 0, 1)}
    published = {"pointmaze-medium-navigate": {"GCBC": [9, 6], "QRL": [82, 5]},
                 "pointmaze-giant-navigate": {"GCBC": [1, 2]}, "pointmaze-medium-stitch": {"GCBC": [23, 18]}}
    tasks = sorted({t for t, _ in cells})
    fig = plot_maze_size(tasks, ["gcbc", "ebm"], cells, names, published)
    shown = [ax for ax in fig.axes if ax.get_visible() and ax.axison]
    assert [ax.get_title() for ax in shown] == ["pointmaze navigate", "pointmaze stitch", "antmaze navigate"]
    nav = shown[0]
    def labelled(ax):  # our lines are error bars (their container has the label), the published ones plain lines
        out = {ln.get_label(): ln for ln in ax.get_lines() if not ln.get_label().startswith("_")}
        return {**out, **{c.get_label(): c.lines[0] for c in ax.containers}}

    lines = labelled(nav)
    ours, paper = lines["GCBC (ours)"], lines["GCBC (published)"]
    assert list(ours.get_ydata()[:2]) == [10.0, 40.0] and np.isnan(ours.get_ydata()[2])
    assert paper.get_ydata()[0] == 9 and np.isnan(paper.get_ydata()[1]) and paper.get_ydata()[2] == 1
    assert paper.get_linestyle() == "--" and ours.get_linestyle() == "-" and paper.get_color() == ours.get_color()
    assert lines["QRL (published)"].get_color() not in {ours.get_color(), lines["EBM planner (ours)"].get_color()}
    assert "EBM planner (ours)" in lines and "QRL (published)" in lines
    # no published value for antmaze here: that panel has our line only
    assert set(labelled(shown[2])) == {"EBM planner (ours)"}
