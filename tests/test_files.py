"""torchnav.files: atomic writes leave the whole new file or the old one, reads fail with one clear line."""

from __future__ import annotations

import json
import os
import re
import stat

import pytest
import torch

from torchnav.errors import ConfigError
from torchnav.files import (
    atomic_save, atomic_write_json, atomic_write_text, builtin_configs, check_out, config_file, read_torch_file,
)


def test_round_trips_and_no_temporary_files_left(tmp_path):
    atomic_save({"format": "torchnav-x", "t": torch.arange(3)}, tmp_path / "sub" / "a.pt")
    assert read_torch_file(tmp_path / "sub" / "a.pt", "x", "torchnav-x")["t"].tolist() == [0, 1, 2]
    assert read_torch_file(tmp_path / "sub" / "a.pt", "x", ("torchnav-y", "torchnav-x"))["format"] == "torchnav-x"
    atomic_write_text("one\n", tmp_path / "b.txt")
    atomic_write_text("two\n", tmp_path / "b.txt")  # replaces
    atomic_write_json({"k": [1, 2]}, tmp_path / "c.json")
    assert (tmp_path / "b.txt").read_text() == "two\n"
    assert (tmp_path / "c.json").read_text() == json.dumps({"k": [1, 2]}, indent=2)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a.pt", "b.txt", "c.json", "sub"]


def test_a_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    atomic_write_text("old", tmp_path / "a.json")
    with pytest.raises(TypeError):
        atomic_write_json({"bad": object()}, tmp_path / "a.json")
    # a write that fails after the text went out (the disk fills at the flush to disk): the old file stays
    import torchnav.files

    def full_disk(fd):
        raise OSError("No space left on device")

    monkeypatch.setattr(torchnav.files.os, "fsync", full_disk)
    with pytest.raises(OSError, match="No space"):
        atomic_write_json({"new": list(range(100))}, tmp_path / "a.json")
    monkeypatch.undo()
    with pytest.raises(Exception):
        atomic_save(lambda: 0, tmp_path / "a.json")  # a lambda cannot be pickled
    assert (tmp_path / "a.json").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


@pytest.mark.parametrize("make, message", [
    (lambda p: None, "no such thing file"),
    (lambda p: p.mkdir(), "is not a file"),
    (lambda p: p.write_text("hello"), "not a torchnav thing file (truncated"),
    (lambda p: torch.save({"format": "other"}, p), "is not a torchnav thing file"),
])
def test_reading_anything_else_names_the_file(tmp_path, make, message):
    path = tmp_path / "f.pt"
    make(path)
    with pytest.raises(ConfigError, match=re.escape(message)) as e:
        read_torch_file(path, "thing", "torchnav-thing")
    assert str(path) in str(e.value) and len(str(e.value).splitlines()) == 1


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_written_files_follow_the_umask(tmp_path, umask):
    """Every atomic write gets ``0o666 & ~umask``, as a plain ``open()`` (and TensorBoard's event files) do,
    not the ``0o600`` of a temporary file; a file replaced keeps that mode."""
    old = os.umask(umask)
    try:
        atomic_save({"format": "torchnav-x"}, tmp_path / "a.pt")
        atomic_write_text("x", tmp_path / "b.txt")
        atomic_write_json({}, tmp_path / "c.json")
        atomic_write_json({"again": 1}, tmp_path / "c.json")
        with open(tmp_path / "plain", "w"):
            pass
    finally:
        os.umask(old)
    for name in ("a.pt", "b.txt", "c.json", "plain"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o666 & ~umask, name


def test_check_out_refuses_what_cannot_be_written(tmp_path):
    (tmp_path / "file").write_text("")
    (tmp_path / "dir").mkdir()
    assert check_out(tmp_path / "new" / "deeper", "--out", folder=True) == tmp_path / "new" / "deeper"  # made later
    assert check_out(tmp_path / "x.png", "--out", folder=False) == tmp_path / "x.png"
    for path, folder, needle in ((tmp_path / "file", True, "exists and is not a folder"),
                                 (tmp_path / "dir", False, "is a folder (expected a file name)"),
                                 (tmp_path / "no" / "x.png", False, f"{tmp_path / 'no'} does not exist"),
                                 (tmp_path / "file" / "x.png", False, f"{tmp_path / 'file'} is not a folder"),
                                 (tmp_path / "file" / "sub", True, f"{tmp_path / 'file'} is not a folder")):
        with pytest.raises(ConfigError, match=re.escape(needle)) as e:
            check_out(path, "--out", folder=folder)
        assert str(e.value).startswith("--out: ") and len(str(e.value).splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir", "file"]  # nothing made


def test_config_file_finds_builtin_names_and_paths(tmp_path):
    runs, sweeps = builtin_configs(), builtin_configs("sweep")
    assert "paper" in runs and "quick" in runs and all(n.startswith("sweep") for n in sweeps)
    assert config_file(None, "paper") == runs["paper"] and config_file("quick", "paper") == runs["quick"]
    assert config_file("sweep-tiny", "sweep", kind="sweep") == sweeps["sweep-tiny"]
    assert config_file(str(tmp_path / "mine.toml"), "paper") == tmp_path / "mine.toml"  # a path, read later
    with pytest.raises(ConfigError, match="unknown config 'nosuch'.*built-in name: .*paper"):
        config_file("nosuch", "paper")
