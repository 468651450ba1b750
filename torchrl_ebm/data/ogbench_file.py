"""Read and validate an OGBench ``.npz`` dataset file.

An OGBench file stores one row per *observation*: episode ``e`` contributes rows
``s_0 .. s_N``, each with an action, and ``terminals`` is 1 on the last row of each episode
("trajectory over", not "goal reached"). Every problem is reported as an
:class:`~torchrl_ebm.errors.OGBenchInputError` naming the file and the field.
"""
from __future__ import annotations

import zipfile
import zlib
from pathlib import Path

import numpy as np

from torchrl_ebm.errors import OGBenchInputError
from torchrl_ebm.tasks import OGBenchTask

__all__ = ["REQUIRED_KEYS", "OPTIONAL_KEYS", "read_ogbench_file"]

REQUIRED_KEYS = ("observations", "actions", "terminals")
OPTIONAL_KEYS = ("qpos", "qvel")


def read_ogbench_file(path: str | Path, task: OGBenchTask | None = None) -> dict[str, np.ndarray]:
    """Load ``path`` and check it is a well-formed OGBench dataset (for ``task``, if given).

    Returns:
        ``observations [R, ob_dim]`` float32, ``actions [R, act_dim]`` float32,
        ``terminals [R]`` bool, and ``qpos``/``qvel [R, *]`` float32 when present.

    Raises:
        OGBenchInputError: missing or unreadable file, missing key, wrong rank, mismatched
            row counts, a size that does not match ``task``, NaN/inf, or trajectories that
            do not end with a terminal row or have no transition.
    """
    path = Path(path)
    if not path.is_file():
        raise OGBenchInputError(f"{path}: dataset file not found")
    with open(path, "rb") as handle:  # we own the handle, so a failed parse never leaks it
        try:
            archive = np.load(handle, allow_pickle=False)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
            raise OGBenchInputError(f"{path}: not a readable .npz archive ({type(err).__name__}: {err})") from err
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise OGBenchInputError(
                f"{path}: expected an .npz archive of arrays, got a single {type(archive).__name__}"
            )
        with archive:
            present = set(archive.files)
            missing = [k for k in REQUIRED_KEYS if k not in present]
            if missing:
                raise OGBenchInputError(
                    f"{path}: missing required key(s) {missing}; found {sorted(present)} "
                    f"(an OGBench dataset has {list(REQUIRED_KEYS)}, optionally {list(OPTIONAL_KEYS)})"
                )
            arrays = {}
            for key in REQUIRED_KEYS + tuple(k for k in OPTIONAL_KEYS if k in present):
                try:
                    arrays[key] = archive[key]
                except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as err:
                    raise OGBenchInputError(
                        f"{path}: field {key!r} is corrupt or truncated ({type(err).__name__}: {err})"
                    ) from err

    _check_shapes(path, arrays, task)
    out = {
        "observations": arrays["observations"].astype(np.float32, copy=False),
        "actions": arrays["actions"].astype(np.float32, copy=False),
        "terminals": arrays["terminals"].astype(bool, copy=False),
    }
    for key in OPTIONAL_KEYS:
        if key in arrays:
            out[key] = arrays[key].astype(np.float32, copy=False)
    for key in ("observations", "actions", *(k for k in OPTIONAL_KEYS if k in out)):
        _check_finite(path, key, out[key])
    _check_action_bounds(path, out["actions"])
    _check_trajectories(path, out["terminals"])
    return out


def _check_shapes(path: Path, arrays: dict, task: OGBenchTask | None) -> None:
    for key, value in arrays.items():
        expected_ndim = 1 if key == "terminals" else 2
        if value.ndim != expected_ndim:
            raise OGBenchInputError(
                f"{path}: field {key!r} has shape {tuple(value.shape)}, expected a {expected_ndim}-D array"
            )
        if value.dtype.kind not in "biuf":
            raise OGBenchInputError(f"{path}: field {key!r} has non-numeric dtype {value.dtype}")
    rows = arrays["observations"].shape[0]
    for key, value in arrays.items():
        if value.shape[0] != rows:
            raise OGBenchInputError(
                f"{path}: field {key!r} has {value.shape[0]} rows but 'observations' has {rows}; "
                "all fields must have one row per observation"
            )
    if rows < 2:
        raise OGBenchInputError(f"{path}: dataset has {rows} row(s); need at least one transition (2 rows)")
    if task is not None:
        ob_dim, act_dim = arrays["observations"].shape[1], arrays["actions"].shape[1]
        if ob_dim != task.observation_dim:
            raise OGBenchInputError(
                f"{path}: 'observations' have size {ob_dim}, but task {task.name!r} has "
                f"{task.observation_dim}-D observations"
            )
        if act_dim != task.action_dim:
            raise OGBenchInputError(
                f"{path}: 'actions' have size {act_dim}, but task {task.name!r} has {task.action_dim}-D actions"
            )


def _check_finite(path: Path, key: str, value: np.ndarray) -> None:
    finite = np.isfinite(value)
    if not finite.all():
        bad_rows = np.nonzero(~finite.all(axis=-1))[0]
        raise OGBenchInputError(
            f"{path}: field {key!r} contains NaN/inf in {bad_rows.size} row(s), first at row {int(bad_rows[0])}"
        )


#: OGBench's locomaze action space is the box [-1, 1]^d (its collection scripts clip every action to it)
ACTION_BOUND = 1.0


def _check_action_bounds(path: Path, actions: np.ndarray, bound: float = ACTION_BOUND, tol: float = 1e-4) -> None:
    """Every action within the env's ``[-bound, bound]`` box (a scaled or foreign file is refused:
    the actors' targets and the DDPG+BC clip assume it)."""
    worst = float(np.abs(actions).max(initial=0.0))
    if worst > bound + tol:
        bad = np.nonzero((np.abs(actions) > bound + tol).any(axis=-1))[0]
        raise OGBenchInputError(
            f"{path}: field 'actions' leaves the action bounds [-{bound:g}, {bound:g}] in {bad.size} row(s) "
            f"(first at row {int(bad[0])}, largest |action| {worst:.4g}); OGBench's actions are clipped to them"
        )


def _check_trajectories(path: Path, terminals: np.ndarray) -> None:
    if not terminals[-1]:
        raise OGBenchInputError(
            f"{path}: field 'terminals' is 0 on the last row; the file ends in the middle of a trajectory "
            "(truncated file?)"
        )
    ends = np.flatnonzero(terminals)
    lengths = np.diff(np.concatenate([[-1], ends]))
    if (lengths < 2).any():
        first = int(np.argmax(lengths < 2))
        raise OGBenchInputError(
            f"{path}: trajectory {first} (ending at row {int(ends[first])}) has a single row and no transition"
        )
