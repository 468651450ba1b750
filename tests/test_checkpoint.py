"""The atomic writers: a finished write replaces the file; a failed one leaves the old file and no temporary."""
import pytest
import torch

from torchrl_ebm.checkpoint import atomic_copy, atomic_write, atomic_write_text, load_checkpoint, save_checkpoint


def test_writers_replace_the_file_and_leave_no_temporary(tmp_path):
    atomic_write_text(tmp_path / "a" / "x.json", "{}")  # creates the folder
    atomic_write_text(tmp_path / "a" / "x.json", '{"v": 1}')
    assert (tmp_path / "a" / "x.json").read_text() == '{"v": 1}'
    atomic_copy(tmp_path / "a" / "x.json", tmp_path / "b" / "y.json")
    assert (tmp_path / "b" / "y.json").read_text() == '{"v": 1}'
    save_checkpoint(tmp_path / "c.pt", {"w": torch.arange(3)})
    assert torch.equal(load_checkpoint(tmp_path / "c.pt")["w"], torch.arange(3))
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a", "b", "c.pt", "x.json", "y.json"]


def test_a_failed_write_keeps_the_old_file_and_removes_its_temporary(tmp_path):
    target = tmp_path / "x.json"
    target.write_text("old")

    def half_write(tmp):
        tmp.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(target, half_write)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]
    with pytest.raises(FileNotFoundError):
        atomic_copy(tmp_path / "missing.json", target)
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]


def test_written_files_get_the_permissions_of_a_plain_open(tmp_path):
    import os

    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "a.json", "{}")
        assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o644  # not mkstemp's 0o600
        os.chmod(tmp_path / "a.json", 0o640)
        atomic_write_text(tmp_path / "a.json", "[]")  # a replaced file keeps its permissions
        assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o640
    finally:
        os.umask(old)


_KILLED_WRITER = """
import sys, time
from pathlib import Path
from torchrl_ebm.checkpoint import atomic_write

def slow_write(tmp):
    tmp.write_text("half")
    Path(sys.argv[2]).write_text("writing")  # tells the test the temporary exists
    time.sleep(60)

atomic_write(Path(sys.argv[1]), slow_write)
"""


def test_a_sigterm_during_a_write_keeps_the_old_file_and_removes_its_temporary(tmp_path):
    """``kill`` (SIGTERM) of a process mid-write: its temporary file is removed and it exits with status 143."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "out"
    out.mkdir()
    (out / "x.json").write_text("old")
    ready = tmp_path / "ready"
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_WRITER, str(out / "x.json"), str(ready)])
    try:
        deadline = time.monotonic() + 60
        while not ready.exists():
            assert proc.poll() is None and time.monotonic() < deadline, "the writer did not start"
            time.sleep(0.05)
        assert len(list(out.iterdir())) == 2  # x.json and the temporary
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 128 + signal.SIGTERM
    finally:
        proc.kill()
    assert [p.name for p in out.iterdir()] == ["x.json"]
    assert (out / "x.json").read_text() == "old"


def test_terminate_cleanly_restores_the_default_and_leaves_other_handlers_alone():
    import signal

    from torchrl_ebm.checkpoint import terminate_cleanly

    def mine(signum, frame):
        pass

    previous = signal.signal(signal.SIGTERM, signal.SIG_DFL)  # whatever the test runner installed comes back below
    try:
        with terminate_cleanly():
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
            with pytest.raises(SystemExit) as exc:
                signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None)
            assert exc.value.code == 128 + signal.SIGTERM
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL

        with terminate_cleanly():  # a handler installed inside the block is kept afterwards
            signal.signal(signal.SIGTERM, mine)
        assert signal.getsignal(signal.SIGTERM) is mine

        with terminate_cleanly():
            assert signal.getsignal(signal.SIGTERM) is mine
        assert signal.getsignal(signal.SIGTERM) is mine
    finally:
        signal.signal(signal.SIGTERM, previous)
