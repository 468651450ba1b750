"""Committed results: a folder of small result files kept with the code (``results/``) that sweeps continue from.

A run's folder under ``outputs/`` holds checkpoints and models and lives on one machine; what a results
table needs is each run's ``results.json``. With ``publish_dir`` set, ``recipes/train.py`` and
``recipes/pipeline.py`` copy a finished run's small files there, and skip a run already there that was
trained with the same settings, so a sweep interrupted on one machine continues on another from what
was committed, and a run that was never finished is the only one redone.
"""
from __future__ import annotations

import copy
import json
import subprocess
from pathlib import Path

from torchrl_ebm.checkpoint import atomic_copy
from torchrl_ebm.errors import OGBenchInputError

__all__ = ["comparable_config", "config_differences", "fill_added_fields", "shown_differences", "check_published",
           "copy_published", "read_json", "code_version"]

# fields that do not change a run's results: where its files are, how many threads it used, how it logs,
# validates (under a forked RNG) and checkpoints, whether it resumed, whether it was one run or a seed of a
# vmapped stack (the same numbers: tested), and the size preset's own fields (every one that matters is
# resolved into train.* / agent.* / eval.*, so a field added to a preset does not make old runs differ)
_MACHINE_FIELDS = ("data.data_dir", "data.cache_dir", "threads", "logger", "train.resume", "train.stop_after",
                   "train.log_interval", "train.val_interval", "train.val_batches", "train.checkpoint_interval",
                   "seeds", "publish_dir")


def comparable_config(config: dict, requires: tuple[str, ...] = ()) -> dict:
    """``config`` less the fields that do not change a run's results (folders, threads, logging, validation
    and checkpoint intervals, resume, seed stacking, ``publish_dir``, the size preset's fields but its
    name) and less the paths of the models it builds on (``agent.<field>`` for each required model: the
    path differs between machines; the trainer compares the models' sha256 instead).

    Examples:
        >>> comparable_config({"seed": 0, "threads": 1, "data": {"data_dir": "/x", "generate_if_missing": True},
        ...                    "agent": {"hilp_checkpoint": "/x/hilp_model.pt", "steps": 3}}, ("hilp_checkpoint",))
        {'seed': 0, 'data': {'generate_if_missing': True}, 'agent': {'steps': 3}}
    """
    out = copy.deepcopy(config)
    if isinstance(out.get("size"), dict):
        out["size"] = {"name": out["size"].get("name")}
    for dotted in _MACHINE_FIELDS + tuple(f"agent.{f}" for f in requires):
        *head, last = dotted.split(".")
        parent = out
        for key in head:
            parent = parent.get(key) if isinstance(parent, dict) else None
        if isinstance(parent, dict):
            parent.pop(last, None)
    return out


def config_differences(a, b, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two nested dicts (``"x: 1 != 2"``), in key order.

    Examples:
        >>> config_differences({"a": 1, "b": {"c": 2}}, {"a": 1, "b": {"c": 3}, "d": 4})
        ['b.c: 2 != 3', 'd: (absent) != 4']
    """
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b), key=str):
            name = f"{prefix}{key}"
            if key not in a or key not in b:
                out.append(f"{name}: {a.get(key, '(absent)')} != {b.get(key, '(absent)')}")
            else:
                out += config_differences(a[key], b[key], name + ".")
        return out
    return [] if a == b else [f"{prefix[:-1] if prefix.endswith('.') else prefix}: {a} != {b}"]


def fill_added_fields(recorded, now):
    """``recorded`` with every field that ``now`` sets to ``None`` and ``recorded`` lacks added as ``None``.

    The convention that lets the configs grow: a field added to an agent or recipe config after runs were
    recorded defaults to ``null``, meaning "as the code behaved before the field existed" (e.g. a separate
    rate that falls back to an existing one). A run recorded before the field existed then compares equal
    to a run now at that default, so committed results stay reusable; a field set to anything else, or a
    field that was removed (in ``recorded``, not in ``now``), is still a difference.

    Examples:
        >>> fill_added_fields({"loss": {"tau": 0.005}}, {"loss": {"tau": 0.005, "skill_tau": None}})
        {'loss': {'tau': 0.005, 'skill_tau': None}}
        >>> fill_added_fields({"loss": {"tau": 0.005}}, {"loss": {"tau": 0.005, "skill_tau": 0.01}})
        {'loss': {'tau': 0.005}}
    """
    if not (isinstance(recorded, dict) and isinstance(now, dict)):
        return recorded
    out = {key: fill_added_fields(value, now.get(key)) for key, value in recorded.items()}
    out.update({key: None for key, value in now.items() if value is None and key not in recorded})
    return out


def shown_differences(diff: list[str], most: int = 5) -> str:
    """The first ``most`` of :func:`config_differences`'s lines, for an error message."""
    return "; ".join(diff[:most]) + (f"; and {len(diff) - most} more" if len(diff) > most else "")


def check_published(path: Path, now: dict, recorded: dict, requires: tuple[str, ...] = ()) -> None:
    """Raises :class:`~torchrl_ebm.errors.OGBenchInputError` when the run published at ``path`` was
    trained with other settings than ``now`` (both compared by :func:`comparable_config`; a field that
    ``recorded`` lacks and ``now`` leaves at ``None`` is not a difference: :func:`fill_added_fields`)."""
    diff = config_differences(comparable_config(fill_added_fields(recorded, now), requires),
                              comparable_config(now, requires))
    if diff:
        shown = shown_differences(diff)
        raise OGBenchInputError(
            f"{path} holds a published run of this task and seed trained with other settings (published != now: "
            f"{shown}; '(absent)': a field the published run's code did not have); run with the published "
            f"values, use another publish_dir, or delete that file to redo the run")


def copy_published(files: dict[str, Path], dst_dir: Path) -> list[Path]:
    """Copies ``{relative name: source file}`` into ``dst_dir`` (each through a temporary file and a
    rename: an interrupted copy leaves no half-written ``results.json``); returns the written paths."""
    written = []
    for name, src in files.items():
        atomic_copy(src, dst_dir / name)
        written.append(dst_dir / name)
    return written


def code_version() -> dict | None:
    """``{"commit": sha, "dirty": bool}`` of the git checkout this package runs from, or None (not a checkout,
    or no git): recorded with each result, and printed when a published run is reused (a result published by
    older code is still reused: delete it to redo it after a change of behaviour)."""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": bool(status.strip())}


def read_json(path: Path) -> dict | None:
    """The JSON object in ``path``, or None when there is no such file; a corrupt one is an error naming it."""
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise OGBenchInputError(f"{path} is not valid JSON ({err}); restore it from git or delete it") from err
