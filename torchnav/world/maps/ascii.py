"""Plain ASCII maps (``.txt`` / ``.ascii``): ``#`` occupied, ``.`` free, ``S`` start, ``G`` goal.

One row per line reads into ``occupied [H, W] bool`` (row 0 = the first line, col 0 the first
character); :func:`parse_ascii` reads a string (the tests' and notebooks' hand-drawn maps). The
conventions of every format are in :mod:`torchnav.world.maps`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from torchnav.errors import MapFormatError
from torchnav.world.domain import Domain, make_domain
from torchnav.world.maps.common import PathLike, placement, read_text, split_lines

#: every character an ASCII map file may hold: a folder scan reads a ``.txt`` only if it has no other
FILE_CHARS = frozenset("#.SG\r\n \t")


def parse_ascii(text: str, name: str = "ascii", source: str | None = None) -> Domain:
    """Parse a plain ASCII map from a string.

    Parameters
    ----------
    text : one row per line; ``#`` occupied, ``.`` free, ``S`` start (free), ``G`` goal (free).
        Trailing whitespace on a line and blank lines at the end are ignored.
    name : the domain's name.
    source : named in error messages (defaults to ``name``).

    Returns
    -------
    Domain
        ``occupied [H, W] bool``. With neither ``S`` nor ``G``,
        :func:`~torchnav.world.domain.default_placement`; otherwise exactly one of each is required.
    """
    src = source if source is not None else name
    lines = [ln.rstrip() for ln in split_lines(text)]
    while lines and not lines[-1]:
        lines.pop()
    if not lines:
        raise MapFormatError(src, "empty map (expected rows of '#', '.', 'S', 'G')", 1)
    W = len(lines[0])
    H = len(lines)
    occ = np.empty((H, W), dtype=bool)
    marks = {"S": [], "G": []}
    for r, row in enumerate(lines):
        if len(row) != W:
            raise MapFormatError(
                src, f"row {r} has {len(row)} characters (expected {W}, the width of the first row)", r + 1
            )
        for c, ch in enumerate(row):
            if ch == "#":
                occ[r, c] = True
            elif ch in ".SG":
                occ[r, c] = False
                if ch != ".":
                    marks[ch].append((r, c))
            else:
                raise MapFormatError(
                    src, f"unknown character {ch!r} at col {c} (expected '#', '.', 'S' or 'G')", r + 1
                )
    ns, ng = len(marks["S"]), len(marks["G"])
    if ns == ng == 0:
        start, goal = placement(occ, src)
    else:
        for ch, what in (("S", "start"), ("G", "goal")):
            cells = marks[ch]
            if len(cells) != 1:
                where = ", ".join(f"line {r + 1} col {c}" for r, c in cells) or "none"
                other = marks["G" if ch == "S" else "S"]
                line = cells[1][0] + 1 if len(cells) > 1 else (other[0][0] + 1 if other else None)
                raise MapFormatError(
                    src, f"{len(cells)} '{ch}' ({what}) cells ({where}); expected exactly one 'S' and one 'G', "
                    "or neither", line,
                )
        start, goal = marks["S"][0], marks["G"][0]
    return make_domain(occ, start, goal, name=name, source=src)


def read_ascii(path: PathLike) -> Domain:
    """Read a plain ASCII map file (see :func:`parse_ascii`); name = the file stem."""
    path = Path(path)
    return parse_ascii(read_text(path), name=path.stem, source=str(path))


def format_ascii(domain: Domain) -> str:
    """The ASCII text of ``domain`` (``#`` / ``.`` rows with ``S`` and ``G``), one row per line."""
    occ = np.asarray(domain.occupied, dtype=bool)
    if tuple(domain.start) == tuple(domain.goal):
        raise ValueError(f"{domain.name}: start == goal {domain.start} cannot be written as ASCII 'S' and 'G'")
    grid = np.where(occ, "#", ".").astype("<U1")
    grid[domain.start] = "S"
    grid[domain.goal] = "G"
    return "".join("".join(row) + "\n" for row in grid)


def write_ascii(domain: Domain, path: PathLike) -> None:
    """Write ``domain`` as plain ASCII (``#`` occupied, ``.`` free, ``S``/``G``); heading not stored.

    Raises ``ValueError`` when start == goal (one cell cannot hold both marks).
    """
    Path(path).write_text(format_ascii(domain))
