"""ROS map_server maps: a flat YAML file (``.yaml`` / ``.yml``) and the PGM image it names.

Pixels are classified by the map_server trinary rule (:func:`ros_classes`, ``[H, W] int8``
``-1 free / 0 unknown / +1 occupied``) and read into ``occupied [H, W] bool`` with unknown counted as
occupied (row 0 = the top image row). The YAML written here also stores the start, goal and start
heading (``torchnav_start``, ``torchnav_goal``, ``torchnav_start_heading``). The YAML and PGM parsers
are small and local (no PyYAML or image library). The conventions of every format are in
:mod:`torchnav.world.maps`.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from torchnav.errors import MapFormatError
from torchnav.world.domain import SOUTH, Domain, make_domain
from torchnav.world.maps.common import PathLike, message_tail, placement, read_text, split_lines

# map_saver's conventions for written PGMs and YAMLs
ROS_FREE_VALUE = 254
ROS_OCCUPIED_VALUE = 0
ROS_DEFAULT_OCCUPIED_THRESH = 0.65
ROS_DEFAULT_FREE_THRESH = 0.196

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
    for i, raw in enumerate(split_lines(text), start=1):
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
    meta = _parse_flat_yaml(read_text(yaml_path), src)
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
            raise MapFormatError(src, message_tail(e), gline) from e
    start, goal = placement(occ, src)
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
