"""Up-front checks of a run's config values: a bad value is refused, naming its key, before anything is written."""
from __future__ import annotations

import math
from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf

from torchrl_ebm.errors import OGBenchInputError

__all__ = ["check_run_config", "check_agent_config"]

# (kind, low, high, low_open, high_open); kind: "int" | "float" | "ints" (a list of ints); None bounds: none
_INT_POS = ("int", 1, None, False, False)
_INT_NONNEG = ("int", 0, None, False, False)
_POS = ("float", 0.0, None, True, False)
_NONNEG = ("float", 0.0, None, False, False)
_UNIT_OPEN = ("float", 0.0, 1.0, True, True)
_UNIT_HALF = ("float", 0.0, 1.0, True, False)   # (0, 1]
_PROB = ("float", 0.0, 1.0, False, False)

#: rules for run-config keys (dotted) of recipes/config/train.yaml
RUN_RULES: dict[str, tuple] = {
    "seed": ("int", None, None, False, False),
    "threads": _INT_POS,
    "train.steps": _INT_POS, "train.batch_size": _INT_POS, "train.log_interval": _INT_POS,
    "train.val_interval": _INT_NONNEG, "train.val_batches": _INT_POS, "train.checkpoint_interval": _INT_POS,
    "train.stop_after": _INT_POS,
    "eval.interval": _INT_NONNEG, "eval.episodes_per_task": _INT_POS, "eval.max_episode_steps": _INT_POS,
}

#: rules for agent-config fields, by their last key (every agent names them the same way)
AGENT_RULES: dict[str, tuple] = {
    "lr": _POS, "alpha_lr": _POS, "tau": _UNIT_HALF, "discount": _UNIT_HALF, "skill_discount": _UNIT_HALF,
    "expectile": _UNIT_OPEN, "hilbert_expectile": _UNIT_OPEN, "skill_expectile": _UNIT_OPEN,
    "p_current": _PROB, "p_trajectory": _PROB, "p_random": _PROB, "radius_quantile": _UNIT_HALF,
    "alpha": _NONNEG, "low_alpha": _NONNEG, "high_alpha": _NONNEG, "awr_temperature": _NONNEG,
    "max_weight": _POS, "awr_max_weight": _POS, "eps": _POS, "alpha_init": _POS, "step_size_spread": ("float", 1.0, None, False, False),
    "latent_dim": _INT_POS, "rep_dim": _INT_POS, "dim_per_component": _INT_POS, "subgoal_steps": _INT_POS,
    "target_offset": _INT_POS, "encoder_ensemble": _INT_POS, "critic_ensemble": _INT_POS,
    "value_ensemble": _INT_POS, "min_steps": _INT_POS, "max_steps": _INT_POS, "replay_capacity": _INT_POS,
    "candidates": _INT_POS, "knns": _INT_POS, "max_recursions": _INT_NONNEG, "replay_fraction": _PROB,
    "langevin_noise": _NONNEG, "init_noise": _NONNEG,
    "hidden": ("ints", 1, None, False, False), "energy_hidden": ("ints", 1, None, False, False),
}


def _check(key: str, value: Any, rule: tuple, where: str) -> None:
    kind, lo, hi, lo_open, hi_open = rule
    if value is None:
        return  # optional fields (stop_after, max_episode_steps, radius, ...) keep their meaning of null
    if kind == "ints":
        if not isinstance(value, (list, tuple, ListConfig)) or not value:
            raise OGBenchInputError(f"{where}{key}={value!r}: expected a non-empty list of positive integers")
        for v in value:
            _check(key, v, ("int", lo, hi, lo_open, hi_open), where)
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise OGBenchInputError(f"{where}{key}={value!r}: expected {'an integer' if kind == 'int' else 'a number'}")
    if kind == "int" and (isinstance(value, float) and not value.is_integer()):
        raise OGBenchInputError(f"{where}{key}={value!r}: expected an integer")
    if isinstance(value, float) and not math.isfinite(value):
        raise OGBenchInputError(f"{where}{key}={value!r}: expected a finite number")
    bad_lo = lo is not None and (value <= lo if lo_open else value < lo)
    bad_hi = hi is not None and (value >= hi if hi_open else value > hi)
    if bad_lo or bad_hi:
        left = "" if lo is None else ("(" if lo_open else "[") + f"{lo:g}"
        right = "" if hi is None else f"{hi:g}" + (")" if hi_open else "]")
        allowed = f"{left}, {right}" if lo is not None and hi is not None else (
            f"{'>' if lo_open else '>='} {lo:g}" if lo is not None else f"{'<' if hi_open else '<='} {hi:g}")
        raise OGBenchInputError(f"{where}{key}={value!r}: expected a value in {allowed}")


def check_run_config(cfg: DictConfig) -> None:
    """The training run's own fields (``train.*``, ``eval.*``, ``seed``, ``threads``)."""
    for key, rule in RUN_RULES.items():
        value = OmegaConf.select(cfg, key, default=None)
        _check(key, value, rule, "")


def check_agent_config(config: DictConfig, agent: str) -> None:
    """Every field of an agent's config whose name has a rule (:data:`AGENT_RULES`), at any depth."""
    def walk(node, prefix):
        for k, v in node.items():
            key = f"{prefix}{k}"
            if isinstance(v, (DictConfig, dict)):
                walk(v, key + ".")
            elif str(k) in AGENT_RULES:
                _check(key, v, AGENT_RULES[str(k)], "agent.")

    walk(config, "")
    if "min_steps" in config.get("loss", {}) and "max_steps" in config.get("loss", {}):
        if config.loss.min_steps > config.loss.max_steps:
            raise OGBenchInputError(f"agent.loss.min_steps={config.loss.min_steps} > agent.loss.max_steps="
                                    f"{config.loss.max_steps} ({agent})")
