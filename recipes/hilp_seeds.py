"""HILP for several seeds at once: one SeedStack (vmapped) update per step, one run folder per seed.

Each seed consumes its own RNG stream exactly as a separate ``train_hilp`` run with that seed
does (model init, then per step: the batch, then the skills), so seed ``s`` gets the same data
order and numbers as that run (up to float rounding of batched matmuls; tested at tiny size).
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict
from torch import nn

from common import autocast, log_metrics, make_goal_buffers, make_logger, resolve_device, resume_signature, \
    seed_everything, training_loop
from hilp import _flat_eval, evaluate_hilp, make_hilp_modules, MODEL_FILE, save_hilp_model
from torchrl_ebm.checkpoint import atomic_write_text, load_checkpoint, rng_state, save_checkpoint, set_rng_state
from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.objectives import HilbertRepresentationLoss, sample_unit_skills, SeedStack, SkillPolicyLoss
from torchrl_ebm.tasks import get_task


def _hilp_box(cfg: DictConfig, task, device) -> nn.ModuleDict:
    m = {k: v.to(device) for k, v in make_hilp_modules(cfg.model, task.observation_dim, task.action_dim).items()}
    hilbert = HilbertRepresentationLoss(m["encoder"], expectile=cfg.loss.hilbert_expectile, discount=cfg.loss.discount)
    skill = SkillPolicyLoss(m["actor"], m["critic"], m["value"], m["encoder"], expectile=cfg.loss.skill_expectile,
                            temperature=cfg.loss.awr_temperature, max_weight=cfg.loss.awr_max_weight,
                            discount=cfg.loss.skill_discount)
    return nn.ModuleDict(dict(hilbert=hilbert, skill=skill, encoder=m["encoder"], actor=m["actor"]))


def hilp_losses(box: nn.ModuleDict, batch: TensorDict) -> TensorDict:
    """The HILP update's loss terms (``loss_*``) of a box with ``hilbert`` and ``skill`` losses."""
    out = box["hilbert"](batch).update(box["skill"](batch))
    return out.select(*[k for k in out.keys() if k.startswith("loss_")])


def seed_dir(root: Path, seed: int) -> Path:
    return Path(root) / f"seed{seed}"


def train_hilp_seeds(cfg: DictConfig, root: str | Path, *, progress: bool = True) -> dict:
    """Train ``cfg.seeds`` HILP seeds as one vmapped model; writes ``<root>/seed<s>/{hilp_model.pt,results.json}``."""
    root = Path(root)
    seeds = [int(s) for s in cfg.seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise OGBenchInputError(f"seeds must be a non-empty list of distinct integers, got {seeds}")
    task = get_task(cfg.task)
    device = resolve_device(cfg.device)
    mixed_precision = autocast(str(cfg.train.precision), device)  # bad values refused before anything is written
    root.mkdir(parents=True, exist_ok=True)
    atomic_write_text(root / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))

    boxes, streams = [], []
    for s in seeds:  # the same RNG consumption as train_hilp before its first step
        seed_everything(s)
        dataset, train_rb, val_rb = make_goal_buffers(cfg, batch_size=cfg.train.batch_size)
        boxes.append(_hilp_box(cfg, task, device))
        streams.append(rng_state())
    stack = SeedStack(boxes, hilp_losses)
    optimizer = torch.optim.Adam(stack.parameters(), lr=cfg.optim.lr, fused=bool(cfg.optim.fused))  # elementwise
    skill_dim = int(cfg.model.latent_dim)

    ckpt_path = root / "checkpoints" / "last.pt"
    signature = resume_signature(cfg, keys=("task", "seeds", "data", "model", "loss", "optim"))
    step = 0
    if cfg.train.resume and ckpt_path.exists():
        ckpt = load_checkpoint(ckpt_path)
        if ckpt["signature"] != signature:
            raise OGBenchInputError(f"{ckpt_path}: written with a different config; pass train.resume=false or "
                                    f"choose another hydra.run.dir")
        stack.load_state_dict(ckpt["stack"])
        optimizer.load_state_dict(ckpt["optimizer"])
        streams, step = ckpt["streams"], ckpt["step"]
        print(f"resumed from {ckpt_path} at step {step}")

    def sample() -> TensorDict:
        parts = []
        for i in range(len(seeds)):
            set_rng_state(streams[i])
            batch = train_rb.sample()
            # as SkillPolicyLoss would draw them: on the training device's generator
            batch.set("skill", sample_unit_skills(batch.shape[0], skill_dim, device=device).to(batch.device))
            streams[i] = rng_state()
            parts.append(batch)
        return torch.stack(parts).to(device, non_blocking=True)

    def update(batch: TensorDict) -> TensorDict:
        optimizer.zero_grad(set_to_none=True)
        with mixed_precision():
            out = stack(batch)
        sum(v.sum() for v in out.values()).backward()
        stack.soft_update(float(cfg.loss.tau))  # before Adam, as train_hilp
        optimizer.step()
        return out.detach().mean(0)  # the mean over seeds is logged

    def checkpoint(at_step: int):
        save_checkpoint(ckpt_path, {"step": at_step, "signature": signature, "streams": streams,
                                    "stack": stack.state_dict(), "optimizer": optimizer.state_dict()})

    logger = make_logger(cfg, root)
    start_time = time.perf_counter()
    step, stopped = training_loop(
        step=step, total_steps=int(cfg.train.steps), sample=sample, update=update, checkpoint=checkpoint,
        train_cfg=OmegaConf.merge(cfg.train, {"val_interval": 0}), logger=logger,
        postfix=lambda m: {"hilbert": f"{m['loss_hilbert']:.3f}", "actor": f"{m['loss_actor']:.3f}"},
        desc=f"hilp x{len(seeds)} {task.name}", progress=progress,
    )
    if stopped:
        return {"stopped_at": step}

    train_seconds = time.perf_counter() - start_time
    out = {}
    for i, s in enumerate(seeds):
        box = stack.load_into(i, _hilp_box(cfg, task, device))
        set_rng_state(streams[i])  # evaluate from this seed's stream, as its own train_hilp run would
        seed_cfg = OmegaConf.merge(cfg, {"seed": s})
        run = seed_dir(root, s)
        modules = {"encoder": box["encoder"], "actor": box["actor"]}
        save_hilp_model(run / MODEL_FILE, modules, seed_cfg, step)
        final = evaluate_hilp(box["encoder"], box["actor"], seed_cfg, dataset, seed=s, progress=progress)
        log_metrics(logger, {f"seed{s}/{k}": v for k, v in _flat_eval(final).items()}, step)
        results = {
            "task": task.name, "method": "hilp", "seed": s, "size": cfg.size.name, "steps": step,
            "batch_size": cfg.train.batch_size, "hidden": list(cfg.model.hidden),
            "trained_with": {"seed_stack": seeds, "train_seconds_all_seeds": train_seconds},
            "checkpoint": str(run / MODEL_FILE), "final": final, "history": [],
            "config": OmegaConf.to_container(seed_cfg, resolve=True),
        }
        atomic_write_text(run / "results.json", json.dumps(results, indent=2))
        out[s] = results
    return out
