"""torchnav.files: atomic writes leave the whole new file or the old one, reads fail with one clear line."""

from __future__ import annotations

import json
import re

import pytest
import torch

from torchnav.errors import ConfigError
from torchnav.files import atomic_save, atomic_write_json, atomic_write_text, read_torch_file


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
