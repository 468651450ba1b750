"""Helpers shared by the recipes: seeding, datasets, loggers, metric averaging, config checks."""
from __future__ import annotations

import contextlib
import functools
import json
import random
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.record.loggers import get_logger

from torchrl_ebm.data import GoalConditionedReplayBuffer, GoalSampling, OGBenchExperienceReplay
from torchrl_ebm.errors import OGBenchInputError


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def resolve_device(name: str) -> torch.device:
    """``cfg.device`` as a torch device, with a clear error when it is not available here."""
    try:
        device = torch.device(name)
    except RuntimeError as err:
        raise OGBenchInputError(f"device={name!r} is not a torch device (cpu, cuda, cuda:1, ...)") from err
    if device.type == "cuda" and not torch.cuda.is_available():
        raise OGBenchInputError(f"device={name!r} was asked for but CUDA is not available on this machine")
    if device.type == "cuda" and device.index is not None and device.index >= torch.cuda.device_count():
        raise OGBenchInputError(f"device={name!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    return device


PRECISIONS = {"float32": None, "bfloat16": torch.bfloat16}


def autocast(precision: str, device: torch.device) -> Callable[[], contextlib.AbstractContextManager]:
    """A factory of the context for a training step's forward (the value is checked here, once):
    ``torch.autocast`` to bfloat16 for ``precision="bfloat16"`` (matmuls in bfloat16, outputs,
    losses and optimizer in float32), a no-op for ``"float32"``."""
    if precision not in PRECISIONS:
        raise OGBenchInputError(f"train.precision={precision!r}: expected one of {sorted(PRECISIONS)}")
    dtype = PRECISIONS[precision]
    return contextlib.nullcontext if dtype is None else functools.partial(torch.autocast, device.type, dtype=dtype)


def make_goal_buffers(cfg: DictConfig, *, batch_size: int, actor_goals: GoalSampling | None = None):
    """Train and validation :class:`GoalConditionedReplayBuffer` for ``cfg.task``."""
    kw = dict(data_dir=cfg.data.data_dir, root=cfg.data.cache_dir)
    train = OGBenchExperienceReplay(cfg.task, split="train", generate_if_missing=cfg.data.generate_if_missing, **kw)
    val = OGBenchExperienceReplay(cfg.task, split="val", generate_if_missing=cfg.data.generate_if_missing, **kw)
    goals = GoalSampling(**OmegaConf.to_container(cfg.data.goals))
    buffers = [
        GoalConditionedReplayBuffer(storage=ds._storage, batch_size=batch_size, value_goals=goals,
                                    actor_goals=actor_goals)
        for ds in (train, val)
    ]
    return train, buffers[0], buffers[1]


def make_logger(cfg: DictConfig, run_dir: Path):
    if not cfg.logger.backend:
        return None
    return get_logger(cfg.logger.backend, logger_name=str(run_dir), experiment_name="logs")


class MetricMeans:
    """Accumulates detached scalar tensors without host syncs; ``.pop()`` returns floats."""

    def __init__(self):
        self._sums: dict[str, torch.Tensor] = {}
        self._count = 0

    def add(self, metrics) -> None:
        for k, v in metrics.items():
            v = v.detach()
            self._sums[k] = self._sums[k] + v if k in self._sums else v.clone()
        self._count += 1

    def pop(self) -> dict[str, float]:
        out = {k: (v / max(self._count, 1)).item() for k, v in self._sums.items()}
        self._sums, self._count = {}, 0
        return out


def log_metrics(logger, metrics: dict[str, float], step: int) -> None:
    if logger is not None:
        for k, v in metrics.items():
            logger.log_scalar(k, v, step=step)


def resume_signature(cfg: DictConfig, keys=("task", "seed", "data", "model", "loss", "optim")) -> str:
    """The config entries that must not change when a run is resumed (plus the batch size)."""
    sub = {k: OmegaConf.to_container(cfg[k], resolve=True) if OmegaConf.is_config(cfg[k]) else cfg[k] for k in keys}
    sub["batch_size"] = cfg.train.batch_size
    if cfg.train.get("precision", "float32") != "float32":  # (absent from float32 runs' signatures)
        sub["precision"] = cfg.train.precision
    return json.dumps(sub, sort_keys=True)


def check_resume(saved_signature: str, cfg: DictConfig, checkpoint: Path) -> None:
    if saved_signature != resume_signature(cfg):
        raise OGBenchInputError(
            f"{checkpoint}: this checkpoint was written with a different config "
            f"(task/seed/data/model/loss/optim/batch size/precision); resume with the original config, pass "
            f"train.resume=false to start over, or choose another hydra.run.dir"
        )


def training_loop(
    *,
    step: int,
    total_steps: int,
    sample,
    update,
    checkpoint,
    train_cfg: DictConfig,
    logger=None,
    validate=None,
    periodic=(),
    postfix=None,
    desc: str = "train",
    progress: bool = True,
) -> tuple[int, bool]:
    """The offline loop shared by the recipes; returns ``(step, stopped_early)``.

    Each step: ``update(sample())`` (detached metrics, averaged without host syncs until logged).
    Every ``log_interval``: log means (+ steps/s). Every ``val_interval``: log ``validate()`` under
    ``val/``. ``periodic``: ``(interval, fn(step))`` hooks (e.g. evaluation) before the final step.
    Every ``checkpoint_interval`` and at the end: ``checkpoint(step)``. With ``stop_after`` the
    loop checkpoints and stops once this invocation has run that many steps.
    """
    import time

    from tqdm.auto import tqdm

    means, start_step, start_time = MetricMeans(), step, time.perf_counter()
    bar = tqdm(total=total_steps, initial=step, desc=desc, disable=not progress)
    try:
        while step < total_steps:
            means.add(update(sample()))
            step += 1
            bar.update(1)
            if step % train_cfg.log_interval == 0 or step == total_steps:
                metrics = means.pop()
                metrics["time/steps_per_second"] = (step - start_step) / (time.perf_counter() - start_time)
                log_metrics(logger, metrics, step)
                if postfix is not None:
                    bar.set_postfix(postfix(metrics))
            if validate is not None and train_cfg.val_interval and (
                step % train_cfg.val_interval == 0 or step == total_steps
            ):
                log_metrics(logger, {f"val/{k}": v for k, v in validate().items()}, step)
            for interval, hook in periodic:
                if interval and step % interval == 0 and step < total_steps:
                    hook(step)
            if step % train_cfg.checkpoint_interval == 0 or step == total_steps:
                checkpoint(step)
            if train_cfg.stop_after and step - start_step >= train_cfg.stop_after and step < total_steps:
                checkpoint(step)
                return step, True
    finally:
        bar.close()
    return step, False
