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
