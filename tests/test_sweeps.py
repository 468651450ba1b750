"""Real sweeps: a tiny multirun of recipes/train.py through hydra's joblib launcher (2 parallel jobs) and
submitit's local executor; every run lands in the layout recipes/table.py reads, with its threads set."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _sweep(launcher: list[str], data_dir, tmp_path) -> Path:
    out = tmp_path / "outputs"
    cmd = [sys.executable, str(ROOT / "recipes" / "train.py"), "-m", *launcher, "agent=gcbc", "size=tiny",
           "seed=0,1", "train.steps=4", "train.val_interval=0", "eval.episodes_per_task=1", "eval.max_episode_steps=3",
           "logger.backend=", f"data.data_dir={data_dir}", f"data.cache_dir={tmp_path / 'cache'}",
           "data.generate_if_missing=false", f"hydra.sweep.dir={out}"]
    # without the caller's thread settings: the recipe itself must pick cores / parallel jobs
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    return out


@pytest.mark.parametrize("launcher, threads", [
    (["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"], max(1, (os.cpu_count() or 1) // 2)),
    (["hydra/launcher=submitit_local", "hydra.launcher.cpus_per_task=1", "hydra.launcher.timeout_min=10"], 1),
])
def test_a_multirun_through_a_launcher_fills_the_table_layout(small_navigate, data_dir, tmp_path, launcher, threads):
    out = _sweep(launcher, data_dir, tmp_path)
    for seed in (0, 1):
        res = json.loads((out / "gcbc" / "pointmaze-medium-navigate" / "tiny" / f"seed{seed}" / "results.json").read_text())
        assert res["seed"] == seed and res["steps"] == 4 and "gcbc" in res["final"]
        assert res["threads"] == threads  # cores / parallel jobs: a sweep does not oversubscribe the machine
    from torchrl_ebm.agents import method_names
    from torchrl_ebm.viz.table import collect

    table = collect([str(p) for p in out.glob("**/results.json")], names=method_names())
    assert set(table[("pointmaze-medium-navigate", "gcbc")]) == {0, 1}
