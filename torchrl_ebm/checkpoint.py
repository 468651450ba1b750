"""Atomic checkpoints and RNG state, so a killed run resumes with the same numbers."""
from __future__ import annotations

import contextlib
import os
import random
import shutil
import signal
import tempfile
import threading
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["save_checkpoint", "load_checkpoint", "rng_state", "set_rng_state", "atomic_write", "atomic_write_text", "atomic_copy",
           "terminate_cleanly"]


def rng_state() -> dict:
    """Python, NumPy and torch (CPU, and CUDA when present) RNG states."""
    state = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def terminate_cleanly():
    """Within the block, SIGTERM raises ``SystemExit(128 + SIGTERM)`` instead of ending the process at once.

    Python's default SIGTERM action ends the process without running ``finally`` clauses, so a ``kill`` (or a
    scheduler's time limit) during a write left its temporary file behind. Inside this block the write's own
    clean-up runs, then the process exits with the status a SIGTERM gives a shell (143). A handler someone else
    installed is left alone (before the block, or inside it: it is not reset afterwards), as is everything off the
    main thread (where ``signal.signal`` cannot be called). Unlike the default action, the exit unwinds: ``finally``
    clauses and ``atexit`` handlers run, and a SIGTERM handled inside a ``__del__`` is reported and lost, as any
    exception there."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return

    def _raise(signum, frame):
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        if signal.getsignal(signal.SIGTERM) is _raise:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _block_sigterm():
    """Blocks SIGTERM (it stays pending) and returns the undo, where that is possible: POSIX, the main thread."""
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    return lambda: signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def atomic_write(path: str | Path, write) -> None:
    """Calls ``write(tmp)`` on a unique temporary file beside ``path`` (``tempfile.mkstemp``: two writers of one
    folder never share it), then renames it onto ``path``; an interrupted or failed write leaves no file.

    ``mkstemp`` creates its file readable by its owner only; the result gets the permissions a plain ``open``
    would have given it (those of the file it replaces, else ``0o666`` less the umask), so datasets and
    results stay readable by the group and others as before. A SIGTERM during the write removes the temporary
    file too (:func:`terminate_cleanly`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with terminate_cleanly():
        tmp, unblock = None, _block_sigterm()  # a SIGTERM while the file is created waits until its name is known
        try:
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            os.close(fd)
            unblock()
            write(Path(tmp))
            os.chmod(tmp, path.stat().st_mode & 0o7777 if path.exists() else 0o666 & ~_umask())
            os.replace(tmp, path)
        finally:
            unblock()  # (again: a no-op once done)
            if tmp is not None:
                Path(tmp).unlink(missing_ok=True)


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> None:
    """``torch.save`` to a temporary file in the same folder, then rename (never half-written)."""
    atomic_write(path, lambda tmp: torch.save(payload, tmp))


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    return torch.load(Path(path), map_location="cpu", weights_only=False)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Writes ``text`` to ``path`` through a temporary file and a rename (never half-written)."""
    atomic_write(path, lambda tmp: tmp.write_text(text))


def atomic_copy(src: str | Path, dst: str | Path) -> None:
    """Copies the file ``src`` to ``dst`` through a temporary file and a rename (never half-written)."""
    atomic_write(dst, lambda tmp: shutil.copyfile(src, tmp))
