"""Reading and writing map files (docs/model.md, section 7): the dispatcher over three formats.

Each format has its own module, reads into a validated :class:`torchnav.world.domain.Domain` and is
written back so that ``read(write(d)) == d`` (occupancy, start, goal; see the notes on the heading
below):

* :mod:`~torchnav.world.maps.movingai` Moving AI ``.map``, with the start/goal taken from a scenario
  beside it, ``NAME.map.scen``;
* :mod:`~torchnav.world.maps.ascii`    plain ASCII (``.txt`` / ``.ascii``): ``#`` occupied, ``.`` free,
  ``S`` start, ``G`` goal;
* :mod:`~torchnav.world.maps.ros`      ROS map_server YAML + PGM (``.yaml`` / ``.yml``), classified by
  the map_server trinary rule;
* :mod:`~torchnav.world.maps.common`   what the readers share (text and lines, the default placement).

This module chooses the reader by suffix (:func:`load`), reads files and folders (:func:`load_many`)
and re-exports the formats' public names (``from torchnav.world.maps import read_ros``).

Conventions
-----------
* ``occupied`` is ``[H, W] bool`` with True = obstacle; row 0 is the top line of the file (for PGM, the
  first image row), col 0 the left character / pixel.
* Cells are ``(row, col)``. Moving AI scenarios write ``(x, y) = (col, row)``.
* A map with no start/goal (no scenario, no ``S``/``G``, no ``torchnav_start``/``torchnav_goal`` keys)
  gets :func:`torchnav.world.domain.default_placement`.
* None of the formats stores the start heading except the ROS YAML written here
  (``torchnav_start_heading``); the other readers give the default heading (south).
* Every malformed input raises :class:`torchnav.errors.MapFormatError`, whose message reads
  ``FILE:LINE: what was wrong (expected ...)`` (line 1-based, omitted where no line applies).
* Every domain is built by :func:`torchnav.world.domain.make_domain` with ``source=`` the file, so an
  off-grid, blocked or unreachable start/goal names the file too.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable

from torchnav.errors import MapFormatError
from torchnav.world.domain import Domain
from torchnav.world.maps.ascii import FILE_CHARS, format_ascii, parse_ascii, read_ascii, write_ascii
from torchnav.world.maps.common import PathLike
from torchnav.world.maps.movingai import bfs_length, read_movingai, write_movingai
from torchnav.world.maps.ros import read_pgm, read_ros, ros_classes, write_ros

__all__ = [
    "MAP_SUFFIXES",
    "bfs_length",
    "format_ascii",
    "load",
    "load_many",
    "parse_ascii",
    "read_ascii",
    "read_movingai",
    "read_pgm",
    "read_ros",
    "ros_classes",
    "write_ascii",
    "write_movingai",
    "write_ros",
]

#: Suffix (lower case) -> reader. ``.scen`` and ``.pgm`` are companions, not maps.
MAP_SUFFIXES = (".map", ".txt", ".ascii", ".yaml", ".yml")


_READERS = {
    ".map": read_movingai,
    ".txt": read_ascii,
    ".ascii": read_ascii,
    ".yaml": read_ros,
    ".yml": read_ros,
}


def load(path: PathLike) -> Domain:
    """Read one map file, choosing the reader by suffix.

    ``.map`` -> :func:`read_movingai`, ``.txt`` / ``.ascii`` -> :func:`read_ascii`,
    ``.yaml`` / ``.yml`` -> :func:`read_ros`. Raises :class:`MapFormatError` for any other suffix
    (a ``.scen`` or ``.pgm`` is read through its map, not on its own).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    reader = _READERS.get(suffix)
    if reader is None:
        hint = ""
        if suffix == ".scen":
            hint = "; a scenario is read with its map, load the .map instead"
        elif suffix == ".pgm":
            hint = "; a PGM is read through its ROS YAML, load the .yaml instead"
        raise MapFormatError(str(path), f"unknown map suffix {path.suffix!r} (expected one of "
                                        f"{', '.join(MAP_SUFFIXES)}){hint}")
    if not path.exists():
        raise MapFormatError(str(path), "no such file")
    return reader(path)


def _is_map_file(p: Path) -> bool:
    """A file a folder scan reads: a map suffix, and for the generic ``.txt`` only when the file holds
    nothing but ASCII map characters (so a README or LICENSE.txt beside the maps is not a map)."""
    if not p.is_file() or p.suffix.lower() not in _READERS:
        return False
    if p.suffix.lower() == ".txt":
        try:
            head = p.read_bytes()[:65536].decode("ascii")
        except (OSError, UnicodeDecodeError):
            return False
        return bool(head.strip()) and set(head) <= FILE_CHARS
    return True


def load_many(paths: PathLike | Iterable[PathLike], recursive: bool = False) -> list[Domain]:
    """Read several maps: files and folders, in the order given.

    Parameters
    ----------
    paths : a path or an iterable of paths. A file is read with :func:`load`; a folder contributes
        every map file in it (suffixes :data:`MAP_SUFFIXES`, so ``.scen`` / ``.pgm`` companions and
        anything else are skipped; a ``.txt`` only when it holds nothing but ``#.SG`` and
        whitespace), sorted by name.
    recursive : also scan subfolders (sorted by path relative to the folder).

    A ``NAME.map.scen`` given next to its ``NAME.map`` (as a shell glob ``*`` does) is skipped: the
    scenario is read with its map.

    Returns
    -------
    list[Domain]

    Raises
    ------
    MapFormatError
        For a path that does not exist, a folder with no map file, or any bad map.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    paths = [Path(p) for p in paths]
    given = {p.resolve() for p in paths if p.is_file()}
    out: list[Domain] = []
    for p in paths:
        if p.is_dir():
            found = p.rglob("*") if recursive else p.iterdir()
            files = sorted((f for f in found if _is_map_file(f)), key=lambda f: f.relative_to(p).parts)
            if not files:
                sub = "" if recursive or not any(f.is_dir() for f in p.iterdir()) else \
                    "; it has subfolders: scan them with recursive=True (the CLI's --recursive)"
                raise MapFormatError(str(p), f"folder holds no map file (expected {', '.join(MAP_SUFFIXES)}{sub})")
            out.extend(load(f) for f in files)
        elif p.is_file() and p.name.lower().endswith(".map.scen") and p.with_suffix("").resolve() in given:
            continue  # a scenario handed over next to its map (a shell glob): read with the map
        elif p.exists():
            out.append(load(p))
        else:
            raise MapFormatError(str(p), "no such file or folder")
    return out
