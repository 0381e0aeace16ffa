"""What every map reader shares: reading a text file, splitting its lines, the default placement.

Used by :mod:`~torchnav.world.maps.movingai`, :mod:`~torchnav.world.maps.ascii` and
:mod:`~torchnav.world.maps.ros`; every error is a :class:`torchnav.errors.MapFormatError` naming the file.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from torchnav.errors import MapFormatError
from torchnav.world.domain import default_placement

PathLike = str | os.PathLike


def read_text(path: Path) -> str:
    """The UTF-8 text of ``path``; a missing file, a folder or invalid UTF-8 raises MapFormatError."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise MapFormatError(str(path), "no such file") from None
    except IsADirectoryError:
        raise MapFormatError(str(path), "is a folder (expected a map file)") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise MapFormatError(str(path), f"not a text file (invalid UTF-8 at byte {e.start})", line) from None


def split_lines(text: str) -> list[str]:
    """Split on ``\\n`` keeping empty lines, dropping one ``\\r`` per line (Windows files)."""
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    return [ln[:-1] if ln.endswith("\r") else ln for ln in lines]


def message_tail(err: MapFormatError) -> str:
    """The message of ``err`` without its ``FILE:LINE:`` prefix."""
    where = err.source if err.line is None else f"{err.source}:{err.line}"
    s = str(err)
    return s[len(where) + 2 :] if s.startswith(where + ": ") else s


def placement(occupied: np.ndarray, source: str):
    """:func:`~torchnav.world.domain.default_placement` of ``occupied [H, W] bool``; a map with no free
    cell raises MapFormatError naming ``source``."""
    try:
        return default_placement(occupied)
    except ValueError:
        raise MapFormatError(source, "map has no free cell (expected at least one)") from None
