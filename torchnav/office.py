"""Seeded office-like domains: torchnav's built-in default domain set.

The paper trains and tests on "20 office-like domains with size about 100 by 100 cells", start on the
top row and goal on the bottom row, and reports a naive-planner cost ``C(pi_0) ~ 1.8`` (per domain in
``[1.7, 2.0]``). The maps themselves were never published; this module generates a seeded stand-in.
``office(20, seed=0)`` is the default domain set; map ``i`` depends only on ``(seed, i)`` (its
generator is ``np.random.default_rng(np.random.SeedSequence([seed, i]))``), so every machine builds
the same maps and ``office(5)`` is a prefix of ``office(20)``.

How a floor is built
--------------------
The grid starts solid (every cell a wall) and free space is carved out of it, so walls are what is
left between carved rectangles and are ``wall_thickness`` cells thick everywhere.

1. **Floors of rooms and corridors (rows).** The height is cut into horizontal strips separated by
   walls: a row of rooms touching row 0, then ``k`` full-width *corridors* (``corridor_width`` rows),
   each pair of consecutive corridors enclosing a *block* of two rows of rooms back to back, and a last
   row of rooms touching row ``H - 1``. ``k`` and the room depths are drawn so that every room row is
   ``room_depth`` deep (at 100 rows: 3 or 4 corridors).
2. **Block features (columns).** Each block gets, at random columns, ``connectors`` vertical corridors
   that join the corridor above to the one below (at least one: the floor is connected by
   construction), ``dead_ends`` blind vertical corridors that leave one corridor and stop at a wall
   (half of them in the middle of the block, half one wall short of the other corridor; most run
   south, the way the robot wants to go), ``through_rooms`` rooms that span the whole block with a
   door on both corridors, and, with probability ``open_area_share``, an *open area*: a wide hall
   across the block with furniture (desk clusters) and wide openings onto one corridor or, with
   probability ``open_through``, onto both. The top and bottom room rows can hold an open area too.
3. **Rooms.** The wall runs left between the features are cut into rooms ``room_width`` wide. A room of
   the upper row of a block opens with one door onto the corridor above, a room of the lower row onto
   the corridor below; the top row opens south, the bottom row north. A share ``multi_door_share`` of
   the rooms gets a second door: another door onto its corridor, or a side or back door into the
   neighbouring room, corridor or hall.
4. **Start and goal.** The start is a random cell of row 0 in a random room (or hall) of the top row,
   heading south; the goal a random cell of row ``H - 1`` in a room of the bottom row. Free space is
   connected by construction (every room has a door, every block a connector, furniture keeps a free
   ring around it); :func:`torchnav.domain.make_domain` checks it again.

What sets the difficulty
------------------------
The naive planner ``pi_0`` assumes unknown cells are free, so it walks south until a wall stops it and
then along the wall towards the goal. What costs it detours is everything that looks like a way south
but is not: rooms whose far wall has no door (each corridor is lined with them), blind corridors
(``dead_ends``) and open areas that open onto one corridor only. What saves it is every real way
south: ``connectors``, ``through_rooms``, through open areas (``open_through``) and back doors
(``multi_door_share``). With the paper's vision rule (21 cells at r = 5) the defaults give a mean
naive cost of about 1.8 on ``office(20, seed=0)`` (the module test checks the band [1.7, 1.9]); with
the disk vision (81 cells) about 1.45. More ``dead_ends``, fewer ``connectors``, deeper rooms or a
lower ``multi_door_share`` raise the cost; a wider ``corridor_width`` or more through passages lower it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from torchnav.domain import Domain, make_domain
from torchnav.errors import ConfigError

_EXP = {}
_RANGES = ("room_width", "room_depth", "connectors", "dead_ends", "through_rooms", "open_area_width")
_NONNEG = ("furniture", "room_furniture")
_PROBS = ("back_door_share", "multi_door_share", "open_area_share", "open_through", "dead_end_south_share", "start_goal_span")


@dataclass(frozen=True)
class OfficeParams:
    """Knobs of :func:`generate_office`. Ranges are inclusive ``(lo, hi)`` integer pairs.

    Attributes:
        corridor_width: corridor width in cells (horizontal and vertical corridors).
        wall_thickness: thickness of every wall in cells.
        door_width: width of a room door in cells (open areas get openings twice as wide).
        room_width: range of a room's inner width along its corridor.
        room_depth: range of a room row's inner depth (away from its corridor); sets how many
            corridors fit in the height.
        connectors: per block, the number of vertical corridors joining the corridor above to the one
            below (the lower bound must be >= 1: it keeps the floor connected).
        dead_ends: per block, the number of blind vertical corridors (dead ends).
        dead_end_south_share: the share of dead ends that leave the corridor above and run south (the
            rest leave the corridor below and run north).
        through_rooms: per block, the number of rooms spanning the block with a door on both corridors.
        back_door_share: the share of the rooms of a block's upper row that get a back door into the
            room behind them (a suite through the block); the rest are dead-end rooms.
        multi_door_share: the share of ordinary rooms that get a second door: onto their corridor again
            or a side door into the neighbouring room, corridor or open area.
        open_area_share: the probability that a block (or the top or bottom room row) holds an open area.
        open_area_width: range of an open area's inner width.
        open_through: the probability that an open area opens onto both corridors of its block.
        furniture: desk clusters in open areas, roughly the share of the area's cells they cover / 0.1.
    """

    corridor_width: int = 3
    wall_thickness: int = 1
    door_width: int = 2
    room_width: tuple[int, int] = (6, 12)
    room_depth: tuple[int, int] = (7, 12)
    connectors: tuple[int, int] = (1, 2)
    dead_ends: tuple[int, int] = (1, 2)
    dead_end_south_share: float = 0.75
    through_rooms: tuple[int, int] = (0, 1)
    back_door_share: float = 0.7
    multi_door_share: float = 0.2
    open_area_share: float = 0.3
    open_area_width: tuple[int, int] = (12, 24)
    open_through: float = 0.4
    furniture: float = 0.5
    start_goal_span: float = 0.6
    room_furniture: float = 0.0

    def __post_init__(self):
        for name in ("corridor_width", "wall_thickness", "door_width"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ConfigError(name, f"must be an integer >= 1, got {v!r}")
        for name in _RANGES:
            v = getattr(self, name)
            ok = (
                isinstance(v, (tuple, list))
                and len(v) == 2
                and all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in v)
            )
            if not ok:
                raise ConfigError(name, f"must be a pair of integers (lo, hi), got {v!r}")
            lo, hi = v
            least = 1 if name in ("room_width", "room_depth", "open_area_width") else 0
            if lo < least or hi < lo:
                raise ConfigError(name, f"must satisfy {least} <= lo <= hi, got {tuple(v)!r}")
            object.__setattr__(self, name, (int(lo), int(hi)))
        if self.connectors[0] < 1:
            raise ConfigError("connectors", f"lower bound must be >= 1 (keeps the floor connected), got {self.connectors!r}")
        for name in _NONNEG:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0.0 <= float(v) < math.inf):
                raise ConfigError(name, f"must be a finite number >= 0, got {v!r}")
        for name in _PROBS:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0.0 <= float(v) <= 1.0):
                raise ConfigError(name, f"must be a probability in [0, 1], got {v!r}")


# ---------------------------------------------------------------------------------------------- helpers


def _composition(rng, total: int, parts: int) -> np.ndarray:
    """A uniformly random split of ``total >= 0`` into ``parts`` non-negative integers."""
    if parts == 1:
        return np.array([total], dtype=np.int64)
    cuts = np.sort(rng.integers(0, total + 1, size=parts - 1))
    return np.diff(np.concatenate(([0], cuts, [total])))


def _even_composition(rng, total: int, parts: int, alpha: float = 4.0) -> np.ndarray:
    """A random split of ``total`` into ``parts`` non-negative integers, more even than uniform
    (Dirichlet(``alpha``) shares, rounded by largest remainder)."""
    share = rng.dirichlet(np.full(parts, alpha)) * total
    out = np.floor(share).astype(np.int64)
    short = total - int(out.sum())
    if short:
        out[np.argsort(out - share)[:short]] += 1
    return out


def _bounded(rng, total: int, n: int, lo: int, hi: int) -> np.ndarray:
    """``n`` random integers in ``[lo, hi]`` summing to ``total`` (needs ``n lo <= total <= n hi``)."""
    rem = total - n * lo
    for _ in range(16):
        sizes = lo + _composition(rng, rem, n)
        if sizes.max() <= hi:
            return sizes
    return lo + rem // n + (np.arange(n) < rem % n)  # the even split always fits


def _partition(rng, length: int, lo: int, hi: int, sep: int) -> list[tuple[int, int]]:
    """Cut ``[0, length)`` into pieces ``(start, size)`` separated by ``sep``, sizes in ``[lo, hi]``.

    When no count of pieces fits the range exactly, the sizes are made as even as possible (never below 1).
    """
    if length <= 0:
        return []
    ns = [n for n in range(1, length + 2) if n * lo + (n - 1) * sep <= length <= n * hi + (n - 1) * sep]
    if ns:
        n = int(rng.choice(ns))
        sizes = _bounded(rng, length - (n - 1) * sep, n, lo, hi)
    else:
        n = max(1, round((length + sep) / ((lo + hi) / 2 + sep)))
        while n > 1 and n + (n - 1) * sep > length:
            n -= 1
        room = length - (n - 1) * sep
        sizes = room // n + (np.arange(n) < room % n)
    out, x = [], 0
    for s in sizes:
        out.append((x, int(s)))
        x += int(s) + sep
    return out


class _Floor:
    """The grid being carved plus the room records the door pass needs."""

    def __init__(self, H, W, p: OfficeParams, rng):
        self.occ = np.ones((H, W), dtype=bool)
        self.H, self.W, self.p, self.rng = H, W, p, rng
        self.rooms = []  # (r0, r1, c0, c1, door side: "N" | "S") of ordinary rooms

    def carve(self, r0, r1, c0, c1):
        self.occ[max(r0, 0) : min(r1, self.H), max(c0, 0) : min(c1, self.W)] = False

    def door_h(self, wall_r0, c0, c1, width=None):
        """A door through the horizontal wall whose rows start at ``wall_r0``, at random columns of ``[c0, c1)``."""
        t = self.p.wall_thickness
        w = min(width or self.p.door_width, c1 - c0)
        dc = int(self.rng.integers(c0, c1 - w + 1))
        self.carve(wall_r0, wall_r0 + t, dc, dc + w)

    def door_v(self, wall_c0, r0, r1, width=None):
        """A door through the vertical wall whose columns start at ``wall_c0``, at random rows of ``[r0, r1)``."""
        t = self.p.wall_thickness
        w = min(width or self.p.door_width, r1 - r0)
        dr = int(self.rng.integers(r0, r1 - w + 1))
        self.carve(dr, dr + w, wall_c0, wall_c0 + t)

    def furnish(self, r0, r1, c0, c1, density):
        """Desk clusters inside the space ``[r0, r1) x [c0, c1)``; each keeps a free ring, so the
        free space stays connected."""
        area = (r1 - r0) * (c1 - c0)
        tries = int(self.rng.poisson(density * area / 20)) if density > 0 else 0
        rng, occ = self.rng, self.occ
        for _ in range(tries):
            h = int(rng.integers(1, 3))
            w = int(rng.integers(2, 5))
            if rng.random() < 0.5:
                h, w = w, h
            if r1 - r0 < h + 4 or c1 - c0 < w + 4:
                continue
            rr = int(rng.integers(r0 + 2, r1 - h - 1))
            cc = int(rng.integers(c0 + 2, c1 - w - 1))
            if not occ[rr - 1 : rr + h + 1, cc - 1 : cc + w + 1].any():
                occ[rr : rr + h, cc : cc + w] = True

    def _door_into(self, wall, lo, hi, beyond, vertical):
        """Cut a door through a wall into free cells beyond it, if any; returns whether it did.

        ``vertical = False``: a horizontal wall occupying rows ``wall`` (a range), the door at columns in
        ``[lo, hi)`` where row ``beyond`` is free. ``vertical = True``: the same with rows and columns
        swapped. The door is ``door_width`` wide where the free run allows, else as wide as it does.
        """
        free = ~(self.occ[beyond, lo:hi] if not vertical else self.occ[lo:hi, beyond])
        if not free.any():
            return False
        w = min(self.p.door_width, hi - lo)
        while w > 1:
            ok = np.convolve(free, np.ones(w, dtype=int), mode="valid") == w
            if ok.any():
                break
            w -= 1
        ok = np.convolve(free, np.ones(w, dtype=int), mode="valid") == w
        x = lo + int(self.rng.choice(np.flatnonzero(ok)))
        if vertical:
            self.carve(x, x + w, wall.start, wall.stop)
        else:
            self.carve(wall.start, wall.stop, x, x + w)
        return True

    def extra_doors(self):
        """Back doors (suites) and second doors; see :class:`OfficeParams`."""
        p, rng, t = self.p, self.rng, self.p.wall_thickness
        H, W = self.H, self.W
        for r0, r1, c0, c1, side in self.rooms:
            # a back door joins an upper-row room (door "N") to the room behind it
            if side == "N" and r1 + t < H and rng.random() < p.back_door_share:
                self._door_into(range(r1, r1 + t), c0, c1, r1 + t, vertical=False)
            if rng.random() >= p.multi_door_share:
                continue
            options = ["C"]
            if c0 - t - 1 >= 0:
                options.append("W")
            if c1 + t < W:
                options.append("E")
            rng.shuffle(options)
            for o in options:
                if o == "C":  # a second door onto the room's corridor
                    self.door_h(r0 - t if side == "N" else r1, c0, c1)
                    break
                beyond = c0 - t - 1 if o == "W" else c1 + t
                wall = range(c0 - t, c0) if o == "W" else range(c1, c1 + t)
                if self._door_into(wall, r0, r1, beyond, vertical=True):
                    break


def _vertical_layout(rng, H: int, p: OfficeParams):
    """Rows of the strips: ``[("R", r0, r1) | ("C", r0, r1), ...]`` top to bottom, walls between them."""
    t, cw = p.wall_thickness, p.corridor_width
    lo, hi = p.room_depth

    def room_rows(k):
        return H - k * cw - (3 * k - 1) * t

    feasible = [k for k in range(1, H + 1) if 2 * k * lo <= room_rows(k) <= 2 * k * hi]
    if feasible:
        mid = (lo + hi) / 2  # the corridor count whose mean room depth is nearest the middle of the range
        k = min(feasible, key=lambda k: (abs(room_rows(k) / (2 * k) - mid), k))
        depths = _bounded(rng, room_rows(k), 2 * k, lo, hi)
    else:  # too small for the depth range: as many corridors as leave rooms that deep (at least one)
        k = 1
        while room_rows(k + 1) >= 2 * (k + 1) * max(2, min(lo, (lo + hi) // 2)):
            k += 1
        rr = room_rows(k)
        depths = rr // (2 * k) + (np.arange(2 * k) < rr % (2 * k))
    depths = [int(d) for d in depths]
    strips, r, di = [], 0, 0
    kinds = ["R"] + ["C", "R", "R"] * (k - 1) + ["C", "R"]
    for i, kind in enumerate(kinds):
        size = cw if kind == "C" else depths[di]
        if kind == "R":
            di += 1
        strips.append((kind, r, r + size))
        r += size + t
    assert strips[-1][2] == H, (strips, H)
    return strips


def _fit_count(W: int, widths: list[int], gap_lo: int, t: int) -> int:
    """How many of the features (a prefix of ``widths``, at least one) fit across ``W`` with room gaps."""
    m = len(widths)
    while m > 1 and sum(widths[:m]) + 2 * m * t + (m + 1) * gap_lo > W:
        m -= 1
    return m


def _place_features(rng, W: int, widths: list[int], gap_lo: int, t: int):
    """Random columns for features of the given widths, left to right in the given order.

    Returns ``(starts, gaps)``: the features' first columns and the ``(c0, c1)`` wall runs left between
    them (each ``>= gap_lo`` wide where the width allows) for rooms. Walls ``t`` thick separate
    features from gaps.
    """
    m = len(widths)
    g_lo = gap_lo
    while g_lo > 0 and sum(widths) + 2 * m * t + (m + 1) * g_lo > W:
        g_lo -= 1
    rem = max(W - sum(widths) - 2 * m * t - (m + 1) * g_lo, 0)
    gaps_len = g_lo + _even_composition(rng, rem, m + 1)
    starts, gaps, x = [], [], 0
    for i in range(m + 1):
        if i > 0:
            x += t  # the wall right of the feature before
        g = int(gaps_len[i])
        if g > 0:
            gaps.append((x, x + g))
        x += g
        if i < m:
            x += t
            starts.append(x)
            x += widths[i]
    return starts, gaps


def _room_row(fl: _Floor, r0, r1, gaps, door_side):
    """Cut the wall runs ``gaps`` of the room row ``[r0, r1)`` into rooms, each with a door on ``door_side``."""
    p, t = fl.p, fl.p.wall_thickness
    rooms = []
    for g0, g1 in gaps:
        for x, size in _partition(fl.rng, g1 - g0, p.room_width[0], p.room_width[1], t):
            c0, c1 = g0 + x, g0 + x + size
            fl.carve(r0, r1, c0, c1)
            fl.furnish(r0, r1, c0, c1, p.room_furniture)
            fl.door_h(r0 - t if door_side == "N" else r1, c0, c1)
            fl.rooms.append((r0, r1, c0, c1, door_side))
            rooms.append((r0, r1, c0, c1))
    return rooms


def _open_area(fl: _Floor, r0, r1, c0, c1, north: bool, south: bool):
    p, t, rng = fl.p, fl.p.wall_thickness, fl.rng
    fl.carve(r0, r1, c0, c1)
    fl.furnish(r0, r1, c0, c1, p.furniture)
    wide = 2 * p.door_width
    for is_side, wall_r0 in ((north, r0 - t), (south, r1)):
        if not is_side:
            continue
        n_open = 1 + int(rng.integers(0, 2))
        # spread the openings over the width: one per equal share of it
        edges = np.linspace(c0, c1, n_open + 1).astype(int)
        for a, b in zip(edges[:-1], edges[1:]):
            if b - a >= 1:
                fl.door_h(wall_r0, int(a), int(b), wide)


def _edge_row(fl: _Floor, r0, r1, door_side):
    """The top (``door_side = "S"``) or bottom (``"N"``) room row; returns its rooms and open areas."""
    p, rng, t = fl.p, fl.rng, fl.p.wall_thickness
    widths, kinds = [], []
    if rng.random() < p.open_area_share:
        widths.append(int(rng.integers(p.open_area_width[0], p.open_area_width[1] + 1)))
        kinds.append("open")
    if widths and widths[0] + 2 * t + 2 * p.room_width[0] > fl.W:
        widths, kinds = [], []  # no room for an open area on a narrow map
    starts, gaps = _place_features(rng, fl.W, widths, p.room_width[0], t)
    spaces = []
    for s, w in zip(starts, widths):
        _open_area(fl, r0, r1, s, s + w, north=door_side == "N", south=door_side == "S")
        spaces.append((r0, r1, s, s + w))
    spaces += _room_row(fl, r0, r1, gaps, door_side)
    return spaces


def _block(fl: _Floor, ca, up, lo_, cb):
    """A block between corridors ``ca`` (above) and ``cb`` (below) with room rows ``up`` and ``lo_``."""
    p, rng, t, cw = fl.p, fl.rng, fl.p.wall_thickness, fl.p.corridor_width
    n_conn = int(rng.integers(p.connectors[0], p.connectors[1] + 1))
    n_dead = int(rng.integers(p.dead_ends[0], p.dead_ends[1] + 1))
    n_thru = int(rng.integers(p.through_rooms[0], p.through_rooms[1] + 1))
    kinds = ["conn"] * n_conn + ["dead"] * n_dead + ["thru"] * n_thru
    if rng.random() < p.open_area_share:
        kinds.append("open")
    widths = []
    for k in kinds:
        if k in ("conn", "dead"):
            widths.append(cw)
        elif k == "thru":
            widths.append(int(rng.integers(p.room_width[0], p.room_width[1] + 1)))
        else:
            widths.append(int(rng.integers(p.open_area_width[0], p.open_area_width[1] + 1)))
    # a too-narrow map drops optional features (the list is connectors first), never the first connector
    m = _fit_count(fl.W, widths, p.room_width[0], t)
    kept = [(kinds[i], widths[i]) for i in range(m)]
    kept = [kept[i] for i in rng.permutation(m)]  # random order across the floor
    starts, gaps = _place_features(rng, fl.W, [w for _, w in kept], p.room_width[0], t)
    top, bot = up[1], lo_[2]  # rows of the block interior [top, bot)
    for (kind, w), s in zip(kept, starts):
        c0, c1 = s, s + w
        if kind == "conn":
            fl.carve(ca[2], cb[1], c0, c1)
        elif kind == "dead":
            south = rng.random() < p.dead_end_south_share
            deep = rng.random() < 0.5
            if south:
                end = bot if deep else up[2]
                fl.carve(ca[2], end, c0, c1)
                if not deep:  # a closet under the blind corridor, opening onto the corridor below
                    fl.carve(lo_[1], lo_[2], c0, c1)
                    fl.door_h(lo_[2], c0, c1)
            else:
                begin = top if deep else lo_[1]
                fl.carve(begin, cb[1], c0, c1)
                if not deep:
                    fl.carve(up[1], up[2], c0, c1)
                    fl.door_h(up[1] - t, c0, c1)
        elif kind == "thru":
            fl.carve(top, bot, c0, c1)
            fl.door_h(top - t, c0, c1)
            fl.door_h(bot, c0, c1)
        else:
            both = rng.random() < p.open_through
            north = both or rng.random() < 0.5
            _open_area(fl, top, bot, c0, c1, north=north, south=both or not north)
    _room_row(fl, up[1], up[2], gaps, "N")
    _room_row(fl, lo_[1], lo_[2], gaps, "S")


def _min_size(p: OfficeParams) -> tuple[int, int]:
    t = p.wall_thickness
    return p.corridor_width + 2 * t + 4, p.corridor_width + 2 * t + 2


# -------------------------------------------------------------------------------------------- public API


def generate_office(
    rng: np.random.Generator,
    height: int = 100,
    width: int = 100,
    params: OfficeParams = OfficeParams(),
    name: str = "office",
) -> Domain:
    """One office-like domain drawn with ``rng`` (see the module docstring for the construction).

    Start on row 0 heading south, goal on row ``height - 1``; both free and connected.
    Raises :class:`ConfigError` for a non-integer or too small ``height``/``width``.
    """
    if not isinstance(params, OfficeParams):
        raise ConfigError("params", f"must be an OfficeParams, got {type(params).__name__}")
    min_h, min_w = _min_size(params)
    for fname, v, least in (("height", height, min_h), ("width", width, min_w)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < least:
            raise ConfigError(fname, f"must be an integer >= {least} for these OfficeParams, got {v!r}")
    H, W = int(height), int(width)
    fl = _Floor(H, W, params, rng)
    strips = _vertical_layout(rng, H, params)
    for kind, r0, r1 in strips:
        if kind == "C":
            fl.carve(r0, r1, 0, W)
    top_spaces = _edge_row(fl, strips[0][1], strips[0][2], "S")
    bottom_spaces = _edge_row(fl, strips[-1][1], strips[-1][2], "N")
    for i in range(1, len(strips) - 3, 3):
        ca, up, lo_, cb = strips[i : i + 4]
        _block(fl, ca, up, lo_, cb)
    fl.extra_doors()
    occ = fl.occ

    def pick(row):
        """A random free cell of ``row`` in the middle ``start_goal_span`` share of the width."""
        cols = np.flatnonzero(~occ[row])
        half = params.start_goal_span * (W - 1) / 2
        mid = (W - 1) / 2
        inside = cols[(cols >= mid - half - 1e-9) & (cols <= mid + half + 1e-9)]
        if inside.size == 0:  # only on odd, tiny maps: the free cell nearest the middle
            inside = cols[[int(np.argmin(np.abs(cols - mid)))]]
        return row, int(inside[int(rng.integers(inside.size))])

    start = pick(0)
    goal = pick(H - 1)
    return make_domain(occ, start, goal, name=name)


def office(
    n: int = 20,
    seed: int = 0,
    height: int = 100,
    width: int = 100,
    params: OfficeParams = OfficeParams(),
) -> list[Domain]:
    """``n`` office-like domains named ``office-s{seed}-{i:02d}``; map ``i`` depends only on ``(seed, i)``."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ConfigError("n", f"must be an integer >= 0, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError("seed", f"must be an integer >= 0, got {seed!r}")
    return [
        generate_office(
            np.random.default_rng(np.random.SeedSequence([int(seed), i])),
            height,
            width,
            params,
            name=f"office-s{seed}-{i:02d}",
        )
        for i in range(int(n))
    ]


__all__ = ["OfficeParams", "generate_office", "office"]
