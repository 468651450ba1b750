"""HILP recipe building blocks: model factory, saved-model IO, and the offline training loop."""
from __future__ import annotations

import json
import time
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from common import autocast, check_resume, log_metrics, make_goal_buffers, make_logger, MetricMeans, resolve_device, \
    resume_signature, seed_everything, training_loop
from torchrl_ebm.devices import module_device
from torchrl_ebm.checkpoint import atomic_write_text, load_checkpoint, rng_state, save_checkpoint, set_rng_state
from torchrl_ebm.evaluation import evaluate_goal_policy, latent_maze_distance_correlation
from torchrl_ebm.modules import HilbertEncoder, make_skill_actor, make_skill_critic, make_skill_value
from torchrl_ebm.objectives import ForeachSoftUpdate, HilbertRepresentationLoss, SkillPolicyLoss
from torchrl_ebm.planning import make_hilp_policy, MidpointPlanner
from torchrl_ebm.tasks import get_task

MODEL_FILE = "hilp_model.pt"


# --- model ---------------------------------------------------------------------------
def make_hilp_modules(model_cfg, observation_dim: int, action_dim: int) -> dict:
    hidden = tuple(model_cfg.hidden)
    d = model_cfg.latent_dim
    return {
        "encoder": HilbertEncoder(observation_dim, latent_dim=d, num_cells=hidden,
                                  ensemble_size=model_cfg.encoder_ensemble, layer_norm=model_cfg.layer_norm),
        "actor": make_skill_actor(observation_dim, d, action_dim, num_cells=hidden),
        "critic": make_skill_critic(observation_dim, d, action_dim, num_cells=hidden,
                                    ensemble_size=model_cfg.critic_ensemble),
        "value": make_skill_value(observation_dim, d, num_cells=hidden),
    }


def save_hilp_model(path: Path, modules: dict, cfg: DictConfig, step: int) -> None:
    """Encoder + actor weights with what is needed to rebuild them (atomic)."""
    task = get_task(cfg.task)
    save_checkpoint(path, {
        "task": task.name, "step": step,
        "observation_dim": task.observation_dim, "action_dim": task.action_dim,
        "model": OmegaConf.to_container(cfg.model, resolve=True),
        "encoder": modules["encoder"].state_dict(), "actor": modules["actor"].state_dict(),
    })


def load_hilp_model(path: str | Path) -> dict:
    """``{"encoder", "actor", "task", "step", "model"}`` from a :func:`save_hilp_model` file."""
    blob = load_checkpoint(path)
    modules = make_hilp_modules(OmegaConf.create(blob["model"]), blob["observation_dim"], blob["action_dim"])
    modules["encoder"].load_state_dict(blob["encoder"])
    modules["actor"].load_state_dict(blob["actor"])
    return {"encoder": modules["encoder"], "actor": modules["actor"], "task": blob["task"], "step": blob["step"],
            "model": blob["model"]}


def make_planner(encoder: HilbertEncoder, dataset, eval_cfg) -> MidpointPlanner:
    """HILP-Plan: latents of ``planning_states`` uniformly sampled dataset states."""
    idx = torch.randint(len(dataset), (int(eval_cfg.planning_states),))
    with torch.no_grad():
        latents = encoder.encode(dataset[idx]["observation"].to(module_device(encoder)))
    return MidpointPlanner(latents, num_recursions=eval_cfg.planning_recursions, num_knns=eval_cfg.planning_knns)


def evaluate_hilp(encoder, actor, cfg: DictConfig, dataset, *, seed: int, progress: bool = True) -> dict:
    """Success rates of HILP (and HILP-Plan if ``eval.planning``) + latent/maze-distance Spearman."""
    with torch.random.fork_rng():  # evaluation never perturbs the training RNG stream
        out = {"hilp": evaluate_goal_policy(make_hilp_policy(encoder, actor), cfg.task,
                                            episodes_per_task=cfg.eval.episodes_per_task, seed=seed,
                                            max_episode_steps=cfg.eval.max_episode_steps, progress=progress)}
        if cfg.eval.planning:
            planner = make_planner(encoder, dataset, cfg.eval)
            out["hilp_plan"] = evaluate_goal_policy(make_hilp_policy(encoder, actor, planner=planner), cfg.task,
                                                    episodes_per_task=cfg.eval.episodes_per_task, seed=seed,
                                                    max_episode_steps=cfg.eval.max_episode_steps,
                                                    progress=progress)
        n = min(int(cfg.eval.correlation_states), len(dataset))
        obs = dataset[torch.randperm(len(dataset))[:n]]["observation"]
        out["latent_maze_correlation"] = latent_maze_distance_correlation(encoder, obs, cfg.task)
    return out


# --- training ------------------------------------------------------------------------
def train_hilp(cfg: DictConfig, run_dir: str | Path, *, progress: bool = True) -> dict:
    """Train HILP offline; resumable. Writes checkpoints, logs, ``hilp_model.pt`` and ``results.json``."""
    run_dir = Path(run_dir)
    task = get_task(cfg.task)
    device = resolve_device(cfg.device)
    mixed_precision = autocast(str(cfg.train.precision), device)  # bad values refused before anything is written
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    seed_everything(cfg.seed)
    dataset, train_rb, val_rb = make_goal_buffers(cfg, batch_size=cfg.train.batch_size)

    modules = {k: m.to(device) for k, m in make_hilp_modules(cfg.model, task.observation_dim, task.action_dim).items()}
    hilbert_loss = HilbertRepresentationLoss(modules["encoder"], expectile=cfg.loss.hilbert_expectile,
                                             discount=cfg.loss.discount)
    skill_loss = SkillPolicyLoss(modules["actor"], modules["critic"], modules["value"], modules["encoder"],
                                 expectile=cfg.loss.skill_expectile, temperature=cfg.loss.awr_temperature,
                                 max_weight=cfg.loss.awr_max_weight, discount=cfg.loss.skill_discount)
    updaters = [ForeachSoftUpdate(hilbert_loss, tau=cfg.loss.tau), ForeachSoftUpdate(skill_loss, tau=cfg.loss.tau)]
    # HILP: one Adam over all parameters, no schedule, no clipping.
    optimizer = torch.optim.Adam(list(hilbert_loss.parameters()) + list(skill_loss.parameters()), lr=cfg.optim.lr,
                                 fused=bool(cfg.optim.fused))

    ckpt_path = run_dir / "checkpoints" / "last.pt"
    step = 0
    if cfg.train.resume and ckpt_path.exists():
        ckpt = load_checkpoint(ckpt_path)
        check_resume(ckpt["signature"], cfg, ckpt_path)
        hilbert_loss.load_state_dict(ckpt["hilbert_loss"])
        skill_loss.load_state_dict(ckpt["skill_loss"])
        optimizer.load_state_dict(ckpt["optimizer"])
        step = ckpt["step"]
        set_rng_state(ckpt["rng"])
        print(f"resumed from {ckpt_path} at step {step}")

    def checkpoint(at_step: int):
        save_checkpoint(ckpt_path, {
            "step": at_step, "signature": resume_signature(cfg), "rng": rng_state(),
            "hilbert_loss": hilbert_loss.state_dict(), "skill_loss": skill_loss.state_dict(),
            "optimizer": optimizer.state_dict(),
        })

    def losses(batch):
        out = hilbert_loss(batch).update(skill_loss(batch))
        total = sum(v for k, v in out.items() if k.startswith("loss_"))
        return total, out

    def update(batch):
        optimizer.zero_grad(set_to_none=True)
        with mixed_precision():
            total, out = losses(batch)
        total.backward()
        # HILP updates the targets from the pre-update parameters, so step them before Adam.
        for u in updaters:
            u.step()
        optimizer.step()
        return out.detach()

    def validate():
        with torch.no_grad(), torch.random.fork_rng():
            val = MetricMeans()
            for _ in range(cfg.train.val_batches):
                with mixed_precision():
                    val.add(losses(val_rb.sample().to(device))[1])
        return val.pop()

    history = []

    def periodic_eval(at_step: int):
        result = evaluate_hilp(modules["encoder"], modules["actor"], cfg, dataset, seed=cfg.seed, progress=False)
        history.append({"step": at_step, **result})
        log_metrics(logger, _flat_eval(result), at_step)

    logger = make_logger(cfg, run_dir)
    start_time = time.perf_counter()
    step, stopped = training_loop(
        step=step, total_steps=int(cfg.train.steps), sample=lambda: train_rb.sample().to(device, non_blocking=True),
        update=update, checkpoint=checkpoint,
        train_cfg=cfg.train, logger=logger, validate=validate, periodic=[(cfg.eval.interval, periodic_eval)],
        postfix=lambda m: {"hilbert": f"{m['loss_hilbert']:.3f}", "actor": f"{m['loss_actor']:.3f}"},
        desc=f"hilp {task.name}", progress=progress,
    )
    if stopped:
        return {"stopped_at": step}

    save_hilp_model(run_dir / MODEL_FILE, modules, cfg, step)
    final = evaluate_hilp(modules["encoder"], modules["actor"], cfg, dataset, seed=cfg.seed, progress=progress)
    log_metrics(logger, _flat_eval(final), step)
    results = {
        "task": task.name, "method": "hilp", "seed": cfg.seed, "size": cfg.size.name, "steps": step,
        "batch_size": cfg.train.batch_size, "hidden": list(cfg.model.hidden),
        "train_seconds_this_run": time.perf_counter() - start_time,
        "checkpoint": str(run_dir / MODEL_FILE), "final": final, "history": history,
        "config": OmegaConf.to_container(cfg, resolve=True),
    }
    atomic_write_text(run_dir / "results.json", json.dumps(results, indent=2))
    return results


def _flat_eval(result: dict) -> dict[str, float]:
    out = {"eval/latent_maze_spearman": result["latent_maze_correlation"]["spearman"]}
    for method in ("hilp", "hilp_plan"):
        if method in result:
            out[f"eval/{method}/overall_success"] = result[method]["overall"]
            for k, v in result[method]["per_task"].items():
                out[f"eval/{method}/{k}_success"] = v
    return out
