"""Wall time of a 2-job sweep through hydra's joblib launcher beside the same jobs one after the other.

    python recipes/sweep_wall_time.py                       (GCBC, 2 seeds x 5000 steps, cpu size)
    python recipes/sweep_wall_time.py steps=20000 agent=gcivl out=results/sweep/<date>

Both sweeps run ``recipes/train.py -m seed=0,1`` with the same overrides, without the caller's
``OMP_NUM_THREADS``, so each recipe picks its own threads as a user's would get them: the basic
launcher runs the jobs in turn with torch's default threads (all cores), the joblib launcher runs
``n_jobs=2`` at once with ``cores / 2`` threads each (``runtime.launcher_threads``). A speed
measurement: run it alone on the machine. Writes ``<out>/sweep_wall_time.json`` (both wall times, each job's
training seconds and success, the machine) and prints it.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from torchrl_ebm.cpu import machine_info

ROOT = Path(__file__).resolve().parents[1]


def _args(argv: list[str]) -> dict:
    opts = {"agent": "gcbc", "steps": "5000", "task": "pointmaze-medium-navigate", "episodes": "10",
            "out": f"results/sweep/{time.strftime('%Y-%m-%d')}"}
    for a in argv:
        key, _, value = a.partition("=")
        if key not in opts or not value:
            raise SystemExit(f"unknown or empty argument {a!r}; expected key=value with key in {sorted(opts)}")
        opts[key] = value
    return opts


def _sweep(opts: dict, launcher: list[str], sweep_dir: Path) -> dict:
    cmd = [sys.executable, str(ROOT / "recipes" / "train.py"), "-m", *launcher, f"agent={opts['agent']}",
           f"task={opts['task']}", "size=cpu", "seed=0,1", f"train.steps={opts['steps']}", "train.val_interval=0",
           f"eval.episodes_per_task={opts['episodes']}", "logger.backend=", f"train.checkpoint_interval={opts['steps']}",
           f"hydra.sweep.dir={sweep_dir}"]
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    start = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"sweep {' '.join(launcher) or 'basic'} failed:\n{done.stderr[-3000:]}")
    jobs = []
    for res_path in sorted(sweep_dir.glob("**/results.json")):
        res = json.loads(res_path.read_text())
        jobs.append({"seed": res["seed"], "threads": res["threads"],
                     "train_seconds": res.get("train_seconds_this_run"),
                     "success": res["final"][opts["agent"]]["overall"]})
    return {"command": " ".join(cmd[1:]), "wall_seconds": round(wall, 1), "jobs": jobs}


def main(argv: list[str]) -> None:
    opts = _args(argv)
    out = Path(opts["out"])
    scratch = ROOT / "outputs" / "sweep_wall_time"
    for name in ("sequential", "joblib"):
        if (scratch / name).exists():
            import shutil

            shutil.rmtree(scratch / name)
    results = {"budget": {k: opts[k] for k in ("agent", "task", "steps", "episodes")} | {"size": "cpu", "seeds": [0, 1]},
               "machine": machine_info(),
               "sequential": _sweep(opts, [], scratch / "sequential"),
               "joblib": _sweep(opts, ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"], scratch / "joblib")}
    results["speedup"] = round(results["sequential"]["wall_seconds"] / results["joblib"]["wall_seconds"], 3)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep_wall_time.json").write_text(json.dumps(results, indent=2))
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main(sys.argv[1:])
