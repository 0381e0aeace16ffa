"""Moving AI ``.map`` files and their scenarios ``NAME.map.scen`` (docs/model.md, section 7).

A ``.map`` is ``type octile`` / ``height H`` / ``width W`` / ``map`` then ``H`` rows of ``W``
characters; ``.``, ``G``, ``S`` are passable, every other character blocked. It reads into
``occupied [H, W] bool`` (row 0 = the first map row). The start/goal come from the first scenario line,
which writes cells as ``(x, y) = (col, row)``. :func:`bfs_length` is the ``optimal_length`` written
back. The conventions of every format are in :mod:`torchnav.world.maps`.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np

from torchnav.errors import MapFormatError
from torchnav.world.domain import Domain, make_domain
from torchnav.world.maps.common import PathLike, message_tail, placement, read_text, split_lines

#: Moving AI characters that are passable; every other character is blocked.
MOVINGAI_PASSABLE = frozenset(".GS")


def bfs_length(occupied: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> int:
    """Length of the shortest 4-connected path from ``start`` to ``goal`` (unit steps).

    Parameters
    ----------
    occupied : ``[H, W] bool``, True = obstacle.
    start, goal : ``(row, col)``.

    Returns
    -------
    int
        The number of cell-to-cell moves, or ``-1`` if ``goal`` is unreachable. This is the
        ``optimal_length`` that :func:`write_movingai` writes (the convention of ``shared/maps``).
    """
    occ = np.asarray(occupied, dtype=bool)
    H, W = occ.shape
    (sr, sc), (gr, gc) = start, goal
    if occ[sr, sc] or occ[gr, gc]:
        return -1
    dist = np.full((H, W), -1, dtype=np.int64)
    dist[sr, sc] = 0
    q = deque([(sr, sc)])
    while q:
        r, c = q.popleft()
        if (r, c) == (gr, gc):
            return int(dist[r, c])
        d = dist[r, c] + 1
        for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= nr < H and 0 <= nc < W and not occ[nr, nc] and dist[nr, nc] < 0:
                dist[nr, nc] = d
                q.append((nr, nc))
    return -1


def _scen_path(path: Path) -> Path:
    return path.with_name(path.name + ".scen")

def _header_int(lines, i, key, src) -> int:
    if i >= len(lines):
        raise MapFormatError(src, f"file ends in the header (expected '{key} N')", i + 1)
    parts = lines[i].split()
    if len(parts) != 2 or parts[0] != key:
        raise MapFormatError(src, f"bad header line {lines[i]!r} (expected '{key} N')", i + 1)
    try:
        n = int(parts[1])
    except ValueError:
        n = -1
    if n < 1:
        raise MapFormatError(src, f"bad {key} {parts[1]!r} (expected a positive integer)", i + 1)
    return n


def _parse_movingai_grid(text: str, src: str) -> np.ndarray:
    lines = split_lines(text)
    if not lines or not lines[0].strip():
        raise MapFormatError(src, "empty file or missing header (expected 'type octile')", 1)
    parts = lines[0].split()
    if len(parts) != 2 or parts[0] != "type":
        raise MapFormatError(src, f"bad header line {lines[0]!r} (expected 'type octile')", 1)
    H = _header_int(lines, 1, "height", src)
    W = _header_int(lines, 2, "width", src)
    if len(lines) < 4 or lines[3].strip() != "map":
        got = repr(lines[3]) if len(lines) >= 4 else "end of file"
        raise MapFormatError(src, f"bad header line {got} (expected 'map')", 4)
    rows = lines[4:]
    while rows and not rows[-1].strip():  # blank trailing lines
        rows.pop()
    if len(rows) != H:
        line = 5 + min(len(rows), H)  # the first extra row, or where the first missing row belongs
        raise MapFormatError(src, f"height {H} in the header but the file has {len(rows)} map rows", line)
    occ = np.empty((H, W), dtype=bool)
    for r, row in enumerate(rows):
        if len(row) != W:
            raise MapFormatError(src, f"row {r} has {len(row)} characters (expected width {W})", 5 + r)
        occ[r] = [ch not in MOVINGAI_PASSABLE for ch in row]
    return occ


def _parse_scen(scen: Path, H: int, W: int, occ: np.ndarray):
    """Start/goal and the 1-based line they came from, from the first scenario line."""
    src = str(scen)
    lines = split_lines(read_text(scen))
    i = 0
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines) or lines[i].split()[:1] != ["version"]:
        raise MapFormatError(src, "missing 'version 1' header (expected the first line to be 'version 1')", i + 1)
    i += 1
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines):
        raise MapFormatError(src, "no scenario line after 'version 1'", i + 1)
    line = i + 1
    cols = lines[i].split()
    expected = "9 columns 'bucket map width height start_x start_y goal_x goal_y optimal_length'"
    if len(cols) != 9:
        raise MapFormatError(src, f"scenario line has {len(cols)} columns (expected {expected})", line)
    names = ("bucket", None, "width", "height", "start_x", "start_y", "goal_x", "goal_y")
    vals = {}
    for name, tok in zip(names, cols):
        if name is None:
            continue
        try:
            vals[name] = int(tok)
        except ValueError:
            raise MapFormatError(src, f"{name} {tok!r} is not an integer (expected {expected})", line) from None
    try:
        float(cols[8])  # optimal_length: its metric varies between sources, so it is ignored
    except ValueError:
        raise MapFormatError(src, f"optimal_length {cols[8]!r} is not a number", line) from None
    if (vals["width"], vals["height"]) != (W, H):
        raise MapFormatError(
            src,
            f"scenario says width {vals['width']} height {vals['height']} but the map is {W} wide, {H} high",
            line,
        )
    start = (vals["start_y"], vals["start_x"])
    goal = (vals["goal_y"], vals["goal_x"])
    for what, (r, c) in (("start", start), ("goal", goal)):
        if not (0 <= r < H and 0 <= c < W):
            raise MapFormatError(src, f"{what} (x {c}, y {r}) is off the {W} x {H} (width x height) map", line)
        if occ[r, c]:
            raise MapFormatError(src, f"{what} (x {c}, y {r}) = (row {r}, col {c}) is on an obstacle", line)
    return start, goal, line


def read_movingai(path: PathLike) -> Domain:
    """Read a Moving AI ``.map`` file and, if present, its scenario ``PATH.scen``.

    Parameters
    ----------
    path : the ``.map`` file. Passable characters are ``.``, ``G``, ``S``; every other one is blocked.

    Returns
    -------
    Domain
        ``occupied [H, W] bool``; name = the file stem (``den312d``). Start/goal come from the first
        scenario line after ``version 1`` (columns ``bucket map width height start_x start_y goal_x
        goal_y optimal_length``, x = col, y = row; ``optimal_length`` is ignored), else
        :func:`~torchnav.world.domain.default_placement`.

    Raises
    ------
    MapFormatError
        Bad header, height/width that disagree with the rows, a bad scenario line, a start/goal off
        the grid, blocked or unreachable.
    """
    path = Path(path)
    src = str(path)
    occ = _parse_movingai_grid(read_text(path), src)
    H, W = occ.shape
    scen = _scen_path(path)
    if scen.is_file():
        start, goal, line = _parse_scen(scen, H, W, occ)
        try:
            return make_domain(occ, start, goal, name=path.stem, source=src)
        except MapFormatError as e:  # unreachable: point at the scenario line that chose the pair
            raise MapFormatError(str(scen), f"for map {src}: {message_tail(e)}", line) from e
    start, goal = placement(occ, src)
    return make_domain(occ, start, goal, name=path.stem, source=src)


def write_movingai(domain: Domain, path: PathLike) -> None:
    """Write ``domain`` as a Moving AI ``.map`` plus the scenario ``PATH.scen``.

    Parameters
    ----------
    domain : ``occupied [H, W] bool`` is written as ``@`` (blocked) / ``.`` (free).
    path : the ``.map`` file; the scenario goes to ``PATH.scen``.

    Notes
    -----
    The scenario holds ``version 1`` and one line: bucket ``0``, the map's file name, width, height,
    ``start_x start_y goal_x goal_y`` (x = col, y = row) and as ``optimal_length`` the 4-connected BFS
    length (:func:`bfs_length`), as in ``shared/maps``. The heading is not stored.
    """
    path = Path(path)
    occ = np.asarray(domain.occupied, dtype=bool)
    H, W = occ.shape
    rows = ["".join("@" if o else "." for o in row) for row in occ]
    path.write_text(f"type octile\nheight {H}\nwidth {W}\nmap\n" + "".join(r + "\n" for r in rows))
    (sr, sc), (gr, gc) = domain.start, domain.goal
    opt = bfs_length(occ, domain.start, domain.goal)
    _scen_path(path).write_text(f"version 1\n0\t{path.name}\t{W}\t{H}\t{sc}\t{sr}\t{gc}\t{gr}\t{max(opt, 0)}\n")
