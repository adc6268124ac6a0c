"""Atomic writes: whole files only, nothing left behind, and the mode ``open`` would give (not mkstemp's 0600)."""

import os
import stat

import pytest

from sb3_polco.utils import atomic_write_bytes


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def test_atomic_write_gives_the_default_mode(tmp_path, umask_022):
    path = tmp_path / "sub" / "results.json"
    atomic_write_bytes(path, b"{}\n")
    assert path.read_bytes() == b"{}\n"
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert [p.name for p in path.parent.iterdir()] == ["results.json"]  # no temporary file left


def test_failed_atomic_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "model.json"
    path.write_bytes(b"old")
    with pytest.raises(TypeError):
        atomic_write_bytes(path, "not bytes")  # type: ignore[arg-type]
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["model.json"]
