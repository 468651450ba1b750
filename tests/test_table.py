import json
import sys
from pathlib import Path

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
sys.path.insert(0, str(RECIPES))

from table import build_table  # noqa: E402


def _result(path, task, seed, ebm, hilp):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"task": task, "seed": seed,
                                "evaluation": {"ebm": {"overall": ebm}, "hilp": {"overall": hilp}}}))


def test_table_mean_std_and_figures(tmp_path):
    _result(tmp_path / "a" / "results.json", "pointmaze-medium-navigate", 0, 0.6, 0.4)
    _result(tmp_path / "b" / "results.json", "pointmaze-medium-navigate", 1, 0.8, 0.5)
    _result(tmp_path / "c" / "results.json", "pointmaze-large-stitch-v0", 0, 0.2, 0.1)
    info = build_table([str(tmp_path / "**" / "results.json")], tmp_path / "out")
    assert len(info["files"]) == 3
    md = (tmp_path / "out" / "table.md").read_text()
    assert "| pointmaze-medium-navigate | 70.0 ± 10.0 (2) | 45.0 ± 5.0 (2) |" in md
    assert "| pointmaze-large-stitch | 20.0 ± 0.0 (1) | 10.0 ± 0.0 (1) |" in md
    assert "GCIQL (published)" in md and "| average | 45.0 | 27.5 |" in md
    for png in ("success_vs_maze_size.png", "success_per_category.png"):
        assert (tmp_path / "out" / png).read_bytes()[:4] == b"\x89PNG"


def test_table_refuses_mixed_sizes_and_filters_by_size(tmp_path):
    import pytest

    from torchrl_ebm.errors import OGBenchInputError

    for name, size, ebm in (("a", "cpu", 0.6), ("b", "paper", 0.9)):
        p = tmp_path / name / "results.json"
        p.parent.mkdir(parents=True)
        p.write_text(json.dumps({"task": "pointmaze-medium-navigate", "seed": 0, "size": size,
                                 "evaluation": {"ebm": {"overall": ebm}}}))
    with pytest.raises(OGBenchInputError, match="several sizes"):
        build_table([str(tmp_path / "**" / "results.json")], tmp_path / "out")
    build_table([str(tmp_path / "**" / "results.json")], tmp_path / "out", size="paper")
    assert "| pointmaze-medium-navigate | 90.0 ± 0.0 (1) |" in (tmp_path / "out" / "table.md").read_text()
