"""The main job: from a task name to a run folder with results.json, report.md and figures.

    python recipes/pipeline.py task=pointmaze-medium-navigate

Stages (each skipped when its artifact exists, so a re-run continues after a crash):
dataset (generated if missing) -> HILP (train_hilp) -> energy model (train_ebm, which evaluates the
EBM planner and the HILP policy side by side) -> figures -> results.json + report.md.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import hydra
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from ebm import load_ebm_model, MODEL_FILE as EBM_FILE, train_ebm
from hilp import load_hilp_model, MODEL_FILE as HILP_FILE, train_hilp
from torchrl_ebm.checkpoint import atomic_write_text
from torchrl_ebm.data import OGBenchExperienceReplay
from torchrl_ebm.data.generation import dataset_paths, generate_dataset
from torchrl_ebm.envs import make_ogbench_env
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.maze import maze_layout
from torchrl_ebm.planning import EnergyPlanner
from torchrl_ebm.tasks import get_task
from torchrl_ebm.viz import plot_energy_landscape, plot_latent_distance_map, plot_latent_plan, \
    plot_learning_curves, save_figure

CONFIG_DIR = Path(__file__).resolve().parent / "config"


def _stage_config(name: str, overrides: list[str]) -> DictConfig:
    """Compose a stage's own config (train_hilp / train_ebm) with the pipeline's overrides."""
    if GlobalHydra.instance().is_initialized():
        return compose(name, overrides=overrides)
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(name, overrides=overrides)


def _common(cfg: DictConfig) -> list[str]:
    out = [f"task={cfg.task}", f"seed={cfg.seed}", f"size={cfg.size.name}", f"device={cfg.device}"]
    # every size field as set here (e.g. size.batch_size=512 on the pipeline's command line)
    out += [f"size.{k}={OmegaConf.to_container(v) if OmegaConf.is_config(v) else v}".replace(" ", "")
            for k, v in cfg.size.items() if k not in ("name", "pipeline_hilp_steps")]
    if cfg.data_dir:
        out.append(f"data.data_dir={cfg.data_dir}")
    if cfg.cache_dir:
        out.append(f"data.cache_dir={cfg.cache_dir}")
    return out


def _check_finished_stage(stage_dir: Path, stage_cfg: DictConfig) -> None:
    """A finished stage is reused only if it was run with the config composed now."""
    saved = stage_dir / "config.yaml"
    if saved.exists() and saved.read_text() != OmegaConf.to_yaml(stage_cfg, resolve=True):
        raise OGBenchInputError(
            f"{stage_dir} holds a finished stage trained with a different config than this run's (changed "
            f"overrides, size or device?); use another run folder (hydra.run.dir=...) or delete {stage_dir}")


def make_figures(cfg: DictConfig, run_dir: Path, hilp_path: Path, ebm_path: Path, planner_steps: int) -> dict[str, str]:
    task = get_task(cfg.task)
    hilp, ebm = load_hilp_model(hilp_path), load_ebm_model(ebm_path)
    layout = maze_layout(task.maze)
    ds = OGBenchExperienceReplay(task.name, data_dir=cfg.data_dir, root=cfg.cache_dir)
    gen = torch.Generator().manual_seed(cfg.seed)
    obs = ds[torch.randperm(len(ds), generator=gen)[: int(cfg.figures.states)]]["observation"]
    env = make_ogbench_env(task, task_id=int(cfg.figures.task_id), seed=cfg.seed)
    td = env.reset()
    env.close()
    start, goal = td["observation"], td["goal"]
    planner = EnergyPlanner(hilp["encoder"], ebm["energy"], steps=planner_steps, step_size=ebm["alpha"])
    fig_dir = run_dir / "figures"
    figs = {
        "energy_landscape": plot_energy_landscape(
            ebm["energy"], hilp["encoder"], obs, start, goal, layout,
            title=f"{task.name}, task {cfg.figures.task_id}: energy relative to the current state"),
        "latent_plan": plot_latent_plan(planner, obs, start, goal, layout, n=int(cfg.figures.plan_waypoints),
                                        beta=float(cfg.figures.plan_beta)),
        "latent_distance": plot_latent_distance_map(hilp["encoder"], obs, start, layout),
        "hilp_curves": plot_learning_curves(hilp_path.parent / "logs" / "scalars",
                                            ["loss_hilbert", "loss_value", "loss_qvalue", "loss_actor",
                                             "hilbert/v_mean", "skill/awr_weight_mean"], title="HILP training"),
        "ebm_curves": plot_learning_curves(ebm_path.parent / "logs" / "scalars",
                                           ["loss_refine", "ebm/final_distance_fresh", "ebm/direction_cosine",
                                            "ebm/alpha", "ebm/energy_gap"], title="energy-model training"),
    }
    return {name: str(save_figure(fig, fig_dir / f"{name}.png").relative_to(run_dir)) for name, fig in figs.items()}


def write_report(run_dir: Path, results: dict) -> None:
    ev = results["evaluation"]
    methods = [m for m in ("ebm", "hilp") if m in ev]
    tasks = list(ev[methods[0]]["per_task"])
    lines = [f"# {results['task']} (seed {results['seed']}, size {results['size']})", "",
             "Success rate (OGBench protocol: 5 tasks, deterministic actions, success at the final step).", "",
             "| method | " + " | ".join(tasks) + " | overall |", "|---" * (len(tasks) + 2) + "|"]
    names = {"ebm": "EBM planner", "hilp": "HILP"}
    for m in methods:
        row = [f"{100 * ev[m]['per_task'][t]:.0f}" for t in tasks]
        lines.append(f"| {names[m]} | " + " | ".join(row) + f" | **{100 * ev[m]['overall']:.1f}** |")
    lines += ["", f"Episodes per task: {ev[methods[0]]['episodes_per_task']}. "
              f"Latent/maze-distance Spearman: {results['latent_maze_spearman']:.3f}.", "",
              "| stage | seconds |", "|---|---|"]
    lines += [f"| {k} | {v:.0f} |" for k, v in results["wall_seconds"].items()]
    lines += ["", "## Figures", ""]
    lines += [f"![{name}]({path})" for name, path in results["figures"].items()]
    lines += ["", "## Config", "", "```yaml", OmegaConf.to_yaml(OmegaConf.create(results["config"])), "```"]
    atomic_write_text(run_dir / "report.md", "\n".join(lines))


def run_pipeline(cfg: DictConfig, run_dir: str | Path, *, progress: bool = True) -> dict:
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    task = get_task(cfg.task)
    walls = {}

    start = time.perf_counter()
    if not all(p.exists() for p in dataset_paths(task, cfg.data_dir)):
        gen = cfg.get("generate") or {}
        generate_dataset(task, cfg.data_dir, seed=cfg.data_seed, num_episodes=gen.get("num_episodes"),
                         episode_length=gen.get("episode_length"), progress=progress)
    walls["dataset"] = time.perf_counter() - start

    hilp_dir, start = run_dir / "hilp", time.perf_counter()
    base = [f"train.steps={cfg.size.pipeline_hilp_steps}", "eval.interval=0"]
    hilp_cfg = _stage_config("train_hilp", _common(cfg) + base + list(cfg.hilp_overrides))
    if not (hilp_dir / HILP_FILE).exists() or not (hilp_dir / "results.json").exists():
        if (run_dir / "ebm" / "results.json").exists():
            raise OGBenchInputError(
                f"{run_dir / 'ebm'} holds an energy model trained on a previous HILP model, which is missing or "
                f"unfinished in {hilp_dir}; delete {run_dir / 'ebm'} too, or use another run folder")
        train_hilp(hilp_cfg, hilp_dir, progress=progress)
    else:
        _check_finished_stage(hilp_dir, hilp_cfg)
    walls["hilp"] = time.perf_counter() - start

    ebm_dir, start = run_dir / "ebm", time.perf_counter()
    ebm_overrides = [o for o in _common(cfg) if not o.startswith("data.")]
    ebm_overrides += [f"data.{o.split('data.', 1)[1]}" for o in _common(cfg) if o.startswith("data.")]
    ebm_cfg = _stage_config("train_ebm", ebm_overrides + [f"hilp_checkpoint={hilp_dir / HILP_FILE}"]
                            + list(cfg.ebm_overrides))
    if not (ebm_dir / EBM_FILE).exists() or not (ebm_dir / "results.json").exists():
        train_ebm(ebm_cfg, ebm_dir, progress=progress)
    else:
        _check_finished_stage(ebm_dir, ebm_cfg)
    walls["ebm"] = time.perf_counter() - start

    start = time.perf_counter()
    figures = make_figures(cfg, run_dir, hilp_dir / HILP_FILE, ebm_dir / EBM_FILE, int(ebm_cfg.planner.steps))
    walls["figures"] = time.perf_counter() - start

    hilp_res = json.loads((hilp_dir / "results.json").read_text())
    ebm_res = json.loads((ebm_dir / "results.json").read_text())
    results = {
        "task": task.name, "seed": cfg.seed, "size": cfg.size.name,
        "evaluation": {m: ebm_res["final"][m] for m in ("ebm", "hilp") if m in ebm_res["final"]},
        "hilp_plan": hilp_res["final"].get("hilp_plan"),
        "latent_maze_spearman": hilp_res["final"]["latent_maze_correlation"]["spearman"],
        "basin": ebm_res["final"].get("basin"),
        "planner": ebm_res["final"].get("planner"),
        "wall_seconds": walls, "figures": figures,
        "artifacts": {"hilp": str(hilp_dir / HILP_FILE), "ebm": str(ebm_dir / EBM_FILE)},
        "config": {"pipeline": OmegaConf.to_container(cfg, resolve=True),
                   "hilp": OmegaConf.to_container(hilp_cfg, resolve=True),
                   "ebm": OmegaConf.to_container(ebm_cfg, resolve=True)},
    }
    atomic_write_text(run_dir / "results.json", json.dumps(results, indent=2))
    write_report(run_dir, results)
    return results


@hydra.main(config_path="config", config_name="pipeline", version_base="1.3")
def main(cfg: DictConfig) -> None:
    results = run_pipeline(cfg, HydraConfig.get().runtime.output_dir)
    ev = results["evaluation"]
    print(json.dumps({m: {"per_task": ev[m]["per_task"], "overall": ev[m]["overall"]} for m in ev}, indent=2))
    print(f"report: {Path(HydraConfig.get().runtime.output_dir) / 'report.md'}")


if __name__ == "__main__":
    main()
