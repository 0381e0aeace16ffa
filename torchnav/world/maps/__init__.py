"""Reading and writing map files (docs/model.md, section 7).

Three formats, each read into a validated :class:`torchnav.world.domain.Domain` and written back so that
``read(write(d)) == d`` (occupancy, start, goal; see the notes on the heading below):

* **Moving AI** ``.map`` (``type octile`` / ``height H`` / ``width W`` / ``map`` then ``H`` rows of ``W``
  characters), with the start/goal taken from a scenario beside it, ``NAME.map.scen``.
* **Plain ASCII** (``.txt`` / ``.ascii``): ``#`` occupied, ``.`` free, ``S`` start, ``G`` goal.
* **ROS map_server** YAML + PGM (``.yaml`` / ``.yml``), classified by the map_server trinary rule.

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
import re
from collections import deque
from pathlib import Path
from typing import Iterable

import numpy as np

from torchnav.world.domain import SOUTH, Domain, default_placement, make_domain
from torchnav.errors import MapFormatError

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

PathLike = str | os.PathLike

#: Moving AI characters that are passable; every other character is blocked.
MOVINGAI_PASSABLE = frozenset(".GS")
#: Suffix (lower case) -> reader. ``.scen`` and ``.pgm`` are companions, not maps.
MAP_SUFFIXES = (".map", ".txt", ".ascii", ".yaml", ".yml")

# map_saver's conventions for written PGMs and YAMLs
ROS_FREE_VALUE = 254
ROS_OCCUPIED_VALUE = 0
ROS_DEFAULT_OCCUPIED_THRESH = 0.65
ROS_DEFAULT_FREE_THRESH = 0.196


# --------------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------------


def _read_text(path: Path) -> str:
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


def _lines(text: str) -> list[str]:
    """Split on ``\\n`` keeping empty lines, dropping one ``\\r`` per line (Windows files)."""
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    return [ln[:-1] if ln.endswith("\r") else ln for ln in lines]


def _tail(err: MapFormatError) -> str:
    """The message of ``err`` without its ``FILE:LINE:`` prefix."""
    where = err.source if err.line is None else f"{err.source}:{err.line}"
    s = str(err)
    return s[len(where) + 2 :] if s.startswith(where + ": ") else s


def _placement(occupied: np.ndarray, source: str):
    try:
        return default_placement(occupied)
    except ValueError:
        raise MapFormatError(source, "map has no free cell (expected at least one)") from None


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


# --------------------------------------------------------------------------------------------------
# Moving AI
# --------------------------------------------------------------------------------------------------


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
    lines = _lines(text)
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
    lines = _lines(_read_text(scen))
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
    occ = _parse_movingai_grid(_read_text(path), src)
    H, W = occ.shape
    scen = _scen_path(path)
    if scen.is_file():
        start, goal, line = _parse_scen(scen, H, W, occ)
        try:
            return make_domain(occ, start, goal, name=path.stem, source=src)
        except MapFormatError as e:  # unreachable: point at the scenario line that chose the pair
            raise MapFormatError(str(scen), f"for map {src}: {_tail(e)}", line) from e
    start, goal = _placement(occ, src)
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


# --------------------------------------------------------------------------------------------------
# plain ASCII
# --------------------------------------------------------------------------------------------------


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
    lines = [ln.rstrip() for ln in _lines(text)]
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
        start, goal = _placement(occ, src)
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
    return parse_ascii(_read_text(path), name=path.stem, source=str(path))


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


# --------------------------------------------------------------------------------------------------
# ROS map_server YAML + PGM
# --------------------------------------------------------------------------------------------------

_NUM = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def _yaml_scalar(tok: str):
    tok = tok.strip()
    if len(tok) >= 2 and tok[0] == tok[-1] and tok[0] in "'\"":
        return tok[1:-1]
    if _NUM.match(tok):
        return float(tok) if any(ch in tok for ch in ".eE") else int(tok)
    low = tok.lower()
    if low in ("true", "false"):
        return low == "true"
    return tok


def _strip_comment(line: str) -> str:
    quote = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1] in " \t"):
            return line[:i]
    return line


def _parse_flat_yaml(text: str, src: str) -> dict[str, tuple[object, int]]:
    """``key -> (value, line)`` of a flat YAML file (``key: value`` lines, ``[a, b]`` lists, comments)."""
    out: dict[str, tuple[object, int]] = {}
    for i, raw in enumerate(_lines(text), start=1):
        line = _strip_comment(raw).rstrip()
        if not line.strip() or line.strip() in ("---", "..."):
            continue
        if line[0] in " \t":
            raise MapFormatError(src, f"indented line {raw.strip()!r} (expected flat 'key: value' lines)", i)
        key, sep, val = line.partition(":")
        key = key.strip()
        if not sep or not key:
            raise MapFormatError(src, f"bad line {raw.strip()!r} (expected 'key: value')", i)
        if key in out:
            raise MapFormatError(src, f"duplicate key {key!r} (first on line {out[key][1]})", i)
        val = val.strip()
        if val.startswith("["):
            if not val.endswith("]"):
                raise MapFormatError(src, f"{key}: unterminated list {val!r} (expected '[a, b, ...]')", i)
            inner = val[1:-1].strip()
            value = [_yaml_scalar(t) for t in inner.split(",")] if inner else []
        else:
            value = _yaml_scalar(val)
        out[key] = (value, i)
    return out


def _pgm_tokens(data: bytes, count: int, pos: int = 0):
    """Read ``count`` whitespace-separated ASCII tokens from ``data`` (``#`` comments to end of line).

    Returns ``(tokens, lines, pos)``: the tokens, their 1-based lines and the position just past the
    last token.
    """
    toks, lines = [], []
    n = len(data)
    while len(toks) < count:
        while pos < n and data[pos : pos + 1].isspace():
            pos += 1
        if pos < n and data[pos : pos + 1] == b"#":
            while pos < n and data[pos : pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        if pos >= n:
            break
        start = pos
        while pos < n and not data[pos : pos + 1].isspace() and data[pos : pos + 1] != b"#":
            pos += 1
        toks.append(data[start:pos])
        lines.append(data[:start].count(b"\n") + 1)
    return toks, lines, pos


def read_pgm(path: PathLike) -> tuple[np.ndarray, int]:
    """Read a binary (``P5``) or ASCII (``P2``) PGM image.

    Parameters
    ----------
    path : the ``.pgm`` file.

    Returns
    -------
    values : ``[H, W] uint16`` pixel values, row 0 = the top image row.
    maxval : the image's maximum value (255 for 8-bit images).

    Raises
    ------
    MapFormatError
        Bad magic, bad or missing width/height/maxval, too few pixel values, values above maxval.
        Bytes after the last pixel of a ``P5`` image are ignored.
    """
    path = Path(path)
    src = str(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise MapFormatError(src, "no such file") from None
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise MapFormatError(src, f"bad PGM magic {magic!r} (expected b'P5' binary or b'P2' ASCII PGM)", 1)
    toks, lines, pos = _pgm_tokens(data, 3, 2)
    names = ("width", "height", "maxval")
    if len(toks) < 3:
        raise MapFormatError(src, f"PGM header ends early (expected {', '.join(names)})", data.count(b"\n") + 1)
    dims = []
    for name, tok, line in zip(names, toks, lines):
        try:
            v = int(tok)
        except ValueError:
            v = -1
        if v < 1 or (name == "maxval" and v > 65535):
            raise MapFormatError(src, f"bad PGM {name} {tok!r} (expected a positive integer)", line)
        dims.append(v)
    W, H, maxval = dims
    if magic == b"P5":
        if pos >= len(data) or not data[pos : pos + 1].isspace():
            raise MapFormatError(src, "no whitespace after the PGM maxval", lines[2])
        pos += 1
        nbytes = 1 if maxval < 256 else 2
        need = W * H * nbytes
        have = len(data) - pos
        if have < need:
            raise MapFormatError(
                src, f"PGM data has {have} bytes (expected {need} = {W} x {H} x {nbytes} for the header's size)",
                lines[2],
            )
        dt = np.uint8 if nbytes == 1 else np.dtype(">u2")
        values = np.frombuffer(data, dtype=dt, count=W * H, offset=pos).reshape(H, W).astype(np.uint16)
    else:
        body = data[pos:]
        body = re.sub(rb"#[^\n\r]*", b"", body)
        toks = body.split()
        if len(toks) != W * H:
            raise MapFormatError(
                src, f"PGM has {len(toks)} pixel values (expected {W * H} = {W} x {H} from the header)", lines[2]
            )
        bad = next((t for t in toks if not t.isdigit()), None)
        if bad is not None:
            at = data.find(bad, pos)
            raise MapFormatError(src, f"bad PGM pixel value {bad!r} (expected an integer in 0..maxval)",
                                 data[:at].count(b"\n") + 1 if at >= 0 else None)
        values = np.array([int(t) for t in toks], dtype=np.int64).reshape(H, W)
    if int(values.max(initial=0)) > maxval:
        raise MapFormatError(src, f"PGM pixel value {int(values.max())} exceeds maxval {maxval}", lines[2])
    return values.astype(np.uint16), maxval


def ros_classes(values: np.ndarray, maxval: int = 255, negate: int = 0, occupied_thresh: float = 0.65,
                free_thresh: float = 0.196) -> np.ndarray:
    """Classify PGM pixels by the ROS map_server trinary rule.

    ``p = (maxval - value) / maxval`` when ``negate == 0``, else ``value / maxval``; occupied if
    ``p > occupied_thresh``, free if ``p < free_thresh``, else unknown.

    Parameters
    ----------
    values : ``[H, W]`` integer pixel values.

    Returns
    -------
    ``[H, W] int8``: ``-1`` free, ``0`` unknown, ``+1`` occupied (the package's memory-map code).
    """
    v = np.asarray(values, dtype=np.float64)
    p = v / maxval if negate else (maxval - v) / maxval
    out = np.zeros(v.shape, dtype=np.int8)
    out[p > occupied_thresh] = 1
    out[p < free_thresh] = -1
    return out


_ROS_REQUIRED = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")


def _yaml_cell(meta, key, src, H, W):
    value, line = meta[key]
    if not (isinstance(value, list) and len(value) == 2 and all(isinstance(x, int) for x in value)):
        raise MapFormatError(src, f"{key}: {value!r} (expected [row, col], two integers)", line)
    r, c = value
    if not (0 <= r < H and 0 <= c < W):
        raise MapFormatError(src, f"{key}: (row {r}, col {c}) is off the {H} x {W} grid", line)
    return (r, c), line


def read_ros(yaml_path: PathLike) -> Domain:
    """Read a ROS map_server map: the YAML file and the PGM image it names.

    Parameters
    ----------
    yaml_path : the ``.yaml`` / ``.yml`` file with keys ``image`` (relative to the YAML's folder),
        ``resolution``, ``origin`` (``[x, y, yaw]``), ``negate``, ``occupied_thresh``, ``free_thresh``,
        optional ``mode`` (``trinary`` or ``scale``: the same occupancy once unknown counts as
        occupied; ``raw`` is refused), and the optional torchnav keys ``torchnav_start: [row, col]``,
        ``torchnav_goal: [row, col]``, ``torchnav_start_heading: 0..3`` that :func:`write_ros` writes.

    Returns
    -------
    Domain
        ``occupied [H, W] bool`` = occupied or unknown pixels (:func:`ros_classes`), row 0 = the top
        image row; name = the YAML's stem. Without the torchnav keys the start/goal come from
        :func:`~torchnav.world.domain.default_placement` and the heading is south. Resolution and origin are
        checked but not kept (a :class:`Domain` has cells, not metres).
    """
    yaml_path = Path(yaml_path)
    src = str(yaml_path)
    meta = _parse_flat_yaml(_read_text(yaml_path), src)
    missing = [k for k in _ROS_REQUIRED if k not in meta]
    if missing:
        raise MapFormatError(src, f"missing key(s) {', '.join(missing)} (expected all of {', '.join(_ROS_REQUIRED)})")

    def number(key, lo=None, hi=None):
        value, line = meta[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise MapFormatError(src, f"{key}: {value!r} (expected a number)", line)
        if lo is not None and not lo <= value <= hi:
            raise MapFormatError(src, f"{key}: {value} (expected a number in [{lo}, {hi}])", line)
        return float(value)

    if number("resolution") <= 0:
        raise MapFormatError(src, f"resolution: {meta['resolution'][0]} (expected > 0)", meta["resolution"][1])
    origin, line = meta["origin"]
    if not (isinstance(origin, list) and len(origin) == 3 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in origin)):
        raise MapFormatError(src, f"origin: {origin!r} (expected [x, y, yaw], three numbers)", line)
    negate, line = meta["negate"]
    if negate not in (0, 1) or isinstance(negate, float):
        raise MapFormatError(src, f"negate: {negate!r} (expected 0 or 1)", line)
    occ_th = number("occupied_thresh", 0.0, 1.0)
    free_th = number("free_thresh", 0.0, 1.0)
    if free_th > occ_th:
        raise MapFormatError(src, f"free_thresh {free_th} > occupied_thresh {occ_th} (expected free <= occupied)",
                             meta["free_thresh"][1])
    if "mode" in meta:
        mode, line = meta["mode"]
        if mode not in ("trinary", "scale"):
            raise MapFormatError(src, f"mode: {mode!r} (expected trinary or scale)", line)
    image, line = meta["image"]
    if not isinstance(image, str) or not image:
        raise MapFormatError(src, f"image: {image!r} (expected a PGM file name)", line)
    img = Path(image)
    if not img.is_absolute():
        img = yaml_path.parent / img
    if not img.is_file():
        raise MapFormatError(src, f"image file {str(img)!r} not found (named by the 'image' key)", line)
    values, maxval = read_pgm(img)
    occ = ros_classes(values, maxval, int(negate), occ_th, free_th) >= 0  # unknown counts as occupied
    H, W = occ.shape
    heading = SOUTH
    if "torchnav_start_heading" in meta:
        heading, line = meta["torchnav_start_heading"]
        if heading not in (0, 1, 2, 3) or isinstance(heading, (bool, float)):
            raise MapFormatError(src, f"torchnav_start_heading: {heading!r} (expected 0..3 = N, E, S, W)", line)
    has = ("torchnav_start" in meta, "torchnav_goal" in meta)
    if any(has):
        if not all(has):
            which = "torchnav_goal" if has[0] else "torchnav_start"
            raise MapFormatError(src, f"missing key {which} (expected torchnav_start and torchnav_goal together)")
        start, sline = _yaml_cell(meta, "torchnav_start", src, H, W)
        goal, gline = _yaml_cell(meta, "torchnav_goal", src, H, W)
        for key, cell, line in (("torchnav_start", start, sline), ("torchnav_goal", goal, gline)):
            if occ[cell]:
                raise MapFormatError(src, f"{key}: (row {cell[0]}, col {cell[1]}) is on an obstacle "
                                          "(expected a free pixel)", line)
        try:
            return make_domain(occ, start, goal, name=yaml_path.stem, start_heading=heading, source=src)
        except MapFormatError as e:
            raise MapFormatError(src, _tail(e), gline) from e
    start, goal = _placement(occ, src)
    return make_domain(occ, start, goal, name=yaml_path.stem, start_heading=heading, source=src)


def write_ros(domain: Domain, yaml_path: PathLike, resolution: float = 0.05,
              origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
    """Write ``domain`` as a ROS map_server map: ``yaml_path`` and a P5 PGM beside it.

    Parameters
    ----------
    domain : ``occupied [H, W] bool``, written as pixel 0 (occupied) / 254 (free), map_saver's values.
    yaml_path : the YAML file; the image is ``yaml_path`` with suffix ``.pgm`` (named relatively).
    resolution, origin : metres per cell and the ``[x, y, yaw]`` pose of the lower-left pixel.

    Notes
    -----
    The YAML carries ``negate: 0``, ``occupied_thresh: 0.65``, ``free_thresh: 0.196``, ``mode: trinary``,
    and ``torchnav_start: [row, col]``, ``torchnav_goal: [row, col]``, ``torchnav_start_heading: h``
    so that :func:`read_ros` gives back the same domain.
    """
    yaml_path = Path(yaml_path)
    pgm = yaml_path.with_suffix(".pgm")
    occ = np.asarray(domain.occupied, dtype=bool)
    H, W = occ.shape
    pixels = np.where(occ, ROS_OCCUPIED_VALUE, ROS_FREE_VALUE).astype(np.uint8)
    pgm.write_bytes(f"P5\n# torchnav {domain.name}\n{W} {H}\n255\n".encode() + pixels.tobytes())
    (sr, sc), (gr, gc) = domain.start, domain.goal
    ox, oy, oyaw = (float(x) for x in origin)
    yaml_path.write_text(
        f"image: {pgm.name}\n"
        f"resolution: {float(resolution)!r}\n"
        f"origin: [{ox!r}, {oy!r}, {oyaw!r}]\n"
        "negate: 0\n"
        f"occupied_thresh: {ROS_DEFAULT_OCCUPIED_THRESH}\n"
        f"free_thresh: {ROS_DEFAULT_FREE_THRESH}\n"
        "mode: trinary\n"
        "# torchnav extras: cells as [row, col], row 0 = top image row; heading 0 = N, 1 = E, 2 = S, 3 = W\n"
        f"torchnav_start: [{sr}, {sc}]\n"
        f"torchnav_goal: [{gr}, {gc}]\n"
        f"torchnav_start_heading: {int(domain.start_heading)}\n"
    )


# --------------------------------------------------------------------------------------------------
# dispatch
# --------------------------------------------------------------------------------------------------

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


_ASCII_MAP_CHARS = frozenset("#.SG\r\n \t")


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
        return bool(head.strip()) and set(head) <= _ASCII_MAP_CHARS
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