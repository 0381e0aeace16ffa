"""Seeded office-like domains: torchnav's built-in default domain set.

The paper trains and tests on "20 office-like domains with size about 100 by 100 cells", start on the
top row and goal on the bottom row, and reports a naive-planner cost ``C(pi_0) ~ 1.8`` (per domain in
``[1.7, 2.0]``). Its maps were never published; this module generates a seeded stand-in.
``office(20, seed=0)`` is the default domain set. Map ``i`` depends only on ``(seed, i)`` (its generator
is ``np.random.default_rng(np.random.SeedSequence([seed, i]))``, no global RNG), so every machine builds
the same maps and ``office(5)`` is a prefix of ``office(20)``. Twenty 100 x 100 maps take about 0.05 s.

How a floor is built
--------------------
The grid starts solid and free space is carved out of it, so every wall is ``wall_thickness`` thick.

1. **Rows: corridors and room rows.** The height is cut into horizontal strips separated by walls: a row
   of rooms along row 0, then ``k`` full-width *corridors* (``corridor_width`` rows), every two
   consecutive corridors enclosing a *block* of two rows of rooms back to back, and a last row of rooms
   along row ``H - 1``. ``k`` is the count that makes the mean room depth nearest the middle of
   ``room_depth`` (5 corridors at 100 rows with the defaults); the depths vary within the range.
2. **Block features.** Each block gets, at random columns spread across the width: ``connectors``
   vertical corridors joining the corridor above to the one below (at least one, so the floor is
   connected by construction); ``dead_ends`` blind vertical corridors that leave a corridor and stop
   at a wall, in the middle of the block or one wall short of the next corridor (a share
   ``dead_end_south_share`` run south, the way the robot heads); ``through_rooms`` rooms spanning the
   block with a door on each corridor; and, with probability ``open_area_share``, an *open area*, a hall
   across the block with desks and wide openings onto both corridors (probability ``open_through``)
   or onto one. The top and bottom room rows can hold an open area too.
3. **Rooms and doors.** The stretches between the features are cut into rooms ``room_width`` wide. Each
   room has one door onto its corridor: the upper row of a block opens onto the corridor above, the
   lower row onto the corridor below, the top row south, the bottom row north. A share
   ``back_door_share`` of the upper-row rooms also gets a back door into the room behind it, which
   makes a suite through the block; the others are dead-end rooms, and no two dead-end rooms are
   neighbours along a corridor. A share ``multi_door_share`` of all rooms gets one more door: a second
   one onto the corridor, or a side door into the next room, corridor or open area.
4. **Start and goal.** The start is a random free cell of row 0 and the goal one of row ``H - 1``, both
   in the middle ``start_goal_span`` share of the width (rooms or halls of the top and bottom rows);
   the start heading is south. Every room has a door, every block a connector, and desks keep a free
   ring around them, so all free cells are connected; :func:`torchnav.world.domain.make_domain` checks the
   start and goal again.

What sets the difficulty
------------------------
The naive planner ``pi_0`` takes unknown cells as free: it heads south until a wall stops it, then
follows the wall towards the goal and takes the first opening that seems to lead south. It pays for
everything that looks like a way south but is not, and for searching a wall whose door it cannot see
(the paper's vision rule sees only about 2 cells): dead-end rooms (``back_door_share`` below 1),
blind corridors (``dead_ends``), open areas that open onto one corridor (``open_through`` below 1), and
wide rooms (``room_width``), whose far wall takes long to search. The real ways south (``connectors``,
``through_rooms``, back doors and side doors, ``multi_door_share``) make it cheaper. Mean naive cost
(paper's vision) over 200 maps (seeds 0-9): 1.85 with the defaults; ``dead_ends=(0, 1)`` 1.72 and
``(4, 5)`` 1.92; ``back_door_share=1.0`` 1.68 and ``0.7`` 1.98; ``room_width=(12, 18)`` 1.93;
``connectors=(2, 3)`` 1.78; ``multi_door_share``, ``corridor_width`` and ``open_area_share`` move it
by 0.02 or less.

The defaults give, on ``office(20, seed=0)``, a mean naive cost of 1.84 with the paper's vision rule
(21 cells at r = 5; the tests check the band [1.7, 1.9]) and 1.56 with the disk (81 cells). The spread
across maps (std about 0.4) is wider than the paper's [1.7, 2.0]: on one fixed map, moving the start
and goal alone spreads the cost by about 0.3, so that range seems to need hand-picked maps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from torchnav.world.domain import Domain, make_domain
from torchnav.errors import ConfigError

_RANGES = ("room_width", "room_depth", "connectors", "dead_ends", "through_rooms", "open_area_width")
_NONNEG = ("furniture", "room_furniture")
_PROBS = (
    "back_door_share", "multi_door_share", "open_area_share", "open_through", "dead_end_south_share",
    "start_goal_span",
)


@dataclass(frozen=True)
class OfficeParams:
    """Knobs of :func:`generate_office`; ranges are inclusive ``(lo, hi)`` integer pairs, sizes in cells.

    The defaults are calibrated: the naive planner's mean cost on ``office(20, seed=0)`` is about 1.8 with
    the paper's vision rule (see the module docstring). Every field is validated on construction and a bad
    value raises :class:`~torchnav.errors.ConfigError` naming the field.

    Attributes:
        corridor_width: width of the corridors, horizontal and vertical.
        wall_thickness: thickness of every wall.
        door_width: width of a room door (open areas get openings twice as wide).
        room_width: range of a room's inner width along its corridor.
        room_depth: range of the inner depth of a row of rooms; it sets how many corridors fit in the
            height (the count whose mean depth is nearest the middle of the range).
        connectors: per block, how many vertical corridors join the corridor above to the one below
            (lower bound >= 1: the floor is connected by construction).
        dead_ends: per block, how many blind vertical corridors (dead ends) leave a corridor and stop at
            a wall, half in the middle of the block and half one wall short of the next corridor.
        dead_end_south_share: share of the dead ends that leave the corridor above and run south, the way
            the robot wants to go (the others leave the corridor below and run north).
        through_rooms: per block, how many rooms span the whole block with a door on both corridors.
        back_door_share: share of the rooms of a block's upper row that get a back door into the room
            behind them (a suite through the block); the others are dead-end rooms, whose far wall has
            no door. A dead-end room never follows another one along a corridor.
        multi_door_share: share of the rooms that get one more door: a second door onto their corridor
            or a side door into the neighbouring room, corridor or open area.
        open_area_share: probability that a block, and each of the top and bottom room rows, holds an
            open area (an open-plan hall with desks).
        open_area_width: range of an open area's inner width.
        open_through: probability that a block's open area opens onto both of its corridors (else onto
            one, chosen at random: a large dead end from the other side).
        furniture: desk density in open areas: the expected number of desks placed per 20 cells of floor
            (a desk that would touch a wall or another desk is left out).
        room_furniture: the same density for ordinary rooms (default none).
        start_goal_span: the start (goal) is a free cell of row 0 (row ``H - 1``) drawn uniformly from
            those in the middle share ``start_goal_span`` of the width (1 = anywhere, 0 = the free cell
            nearest the middle column).
    """

    corridor_width: int = 3
    wall_thickness: int = 1
    door_width: int = 2
    room_width: tuple[int, int] = (9, 15)
    room_depth: tuple[int, int] = (5, 8)
    connectors: tuple[int, int] = (1, 2)
    dead_ends: tuple[int, int] = (2, 3)
    dead_end_south_share: float = 0.75
    through_rooms: tuple[int, int] = (0, 1)
    back_door_share: float = 0.85
    multi_door_share: float = 0.3
    open_area_share: float = 0.25
    open_area_width: tuple[int, int] = (12, 24)
    open_through: float = 0.75
    furniture: float = 0.5
    room_furniture: float = 0.0
    start_goal_span: float = 0.8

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
            raise ConfigError(
                "connectors", f"lower bound must be >= 1 (keeps the floor connected), got {self.connectors!r}"
            )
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
        self.rooms = []  # (r0, r1, c0, c1, door side "N" | "S", back door?) of ordinary rooms

    def carve(self, r0, r1, c0, c1):
        """Free the rectangle ``[r0, r1) x [c0, c1)`` (clipped to the grid)."""
        self.occ[max(r0, 0) : min(r1, self.H), max(c0, 0) : min(c1, self.W)] = False

    def door_h(self, wall_r0, c0, c1, width=None):
        """A door through the horizontal wall whose rows start at ``wall_r0``, at random columns in
        ``[c0, c1)``."""
        t = self.p.wall_thickness
        w = min(width or self.p.door_width, c1 - c0)
        dc = int(self.rng.integers(c0, c1 - w + 1))
        self.carve(wall_r0, wall_r0 + t, dc, dc + w)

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
        for r0, r1, c0, c1, side, back in self.rooms:
            # a back door joins an upper-row room (door "N") to the room behind it
            if back and r1 + t < H:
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
    """Cut the stretches ``gaps`` of the row ``[r0, r1)`` into rooms, each with a door on ``door_side``."""
    p, t = fl.p, fl.p.wall_thickness
    rooms = []
    for g0, g1 in gaps:
        back_prev = True
        for x, size in _partition(fl.rng, g1 - g0, p.room_width[0], p.room_width[1], t):
            c0, c1 = g0 + x, g0 + x + size
            fl.carve(r0, r1, c0, c1)
            fl.furnish(r0, r1, c0, c1, p.room_furniture)
            fl.door_h(r0 - t if door_side == "N" else r1, c0, c1)
            # back doors (upper rows of blocks only): a dead-end room never follows another one
            back = door_side == "N" and (fl.rng.random() < p.back_door_share or not back_prev)
            back_prev = back
            fl.rooms.append((r0, r1, c0, c1, door_side, back))
            rooms.append((r0, r1, c0, c1))
    return rooms


def _open_area(fl: _Floor, r0, r1, c0, c1, north: bool, south: bool):
    """An open-plan hall ``[r0, r1) x [c0, c1)`` with desks and one or two wide openings in its north
    and/or south wall."""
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
    """The top (``door_side = "S"``) or bottom (``"N"``) room row: rooms and maybe one open area, all
    opening onto the one corridor beside the row. Returns their rectangles ``(r0, r1, c0, c1)``."""
    p, rng, t = fl.p, fl.rng, fl.p.wall_thickness
    widths = []
    if rng.random() < p.open_area_share:
        widths.append(int(rng.integers(p.open_area_width[0], p.open_area_width[1] + 1)))
    if widths and widths[0] + 2 * t + 2 * p.room_width[0] > fl.W:
        widths = []  # no room for an open area on a narrow map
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
    """The smallest ``(height, width)`` these params can lay out: one corridor between two room rows."""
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
    _edge_row(fl, strips[0][1], strips[0][2], "S")
    _edge_row(fl, strips[-1][1], strips[-1][2], "N")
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
        if inside.size == 0:  # e.g. span 0 on an even width: the free cell nearest the middle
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
    start: int = 0,
) -> list[Domain]:
    """``n`` office-like domains named ``office-s{seed}-{i:02d}``; map ``i`` depends only on ``(seed, i)``.

    ``start`` skips the first maps: ``office(n, seed, start=k)`` is maps ``k .. k + n - 1`` of
    ``office(k + n, seed)`` (so a long set can be generated in chunks).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ConfigError("n", f"must be an integer >= 0, got {n!r}")
    if isinstance(start, bool) or not isinstance(start, (int, np.integer)) or start < 0:
        raise ConfigError("start", f"must be an integer >= 0, got {start!r}")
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
        for i in range(int(start), int(start) + int(n))
    ]


__all__ = ["OfficeParams", "generate_office", "office"]
