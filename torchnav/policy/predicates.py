"""Predicates: tensor feature extractors ``O -> [-1, 1]`` (docs/model.md, section 4; the paper's "Policy model").

A predicate *family* is a :class:`torch.nn.Module` with ``names: list[str]`` (one stable, printable
name per predicate) and ``forward(obs: Observation) -> [B, n_i] float32``, every value in ``[-1, 1]``
(the :class:`~torchnav.policy.observation.Observation` record and :func:`make_observation
<torchnav.policy.observation.make_observation>` are in :mod:`torchnav.policy.observation`).
A :class:`PredicateSet` concatenates families in a fixed order into ``b [B, n]``; genes are
``alpha [G, n]`` vectors over that layout. :func:`predicate_set` builds the configured presets.

A family declares what it needs, and the set and the rollout provide it without knowing the family
(:class:`Family`): :meth:`Family.build` makes it for ``H x W`` maps and a vision radius from its own
settings (:attr:`Family.SETTINGS`, given to :func:`predicate_set` by family name), and
:meth:`Family.inputs` names the *sources* it reads beyond the observation proper (the ``prior``
family's learned planner): :class:`~torchnav.policy.rollout.Rollout` builds them from
:meth:`PredicateSet.inputs` at each episode's start and the observation carries their views
(``obs.inputs[name]``).

Conventions (see :mod:`torchnav`): the memory map is ``[B, H, W] int8`` with ``-1 free / 0 unknown /
+1 occupied``; positions are ``(row, col)``, the paper's ``(x, y)`` is ``(col, row)``; headings
``0 = N (row - 1), 1 = E, 2 = S, 3 = W``; actions ``0 forward, 1 left, 2 right``. Off the grid counts
as occupied.

Families and names, in the order of the presets:

=============  =========================================  =========================================
family         names (``n``)                              value
=============  =========================================  =========================================
``vision``     ``vision[r,c]``, row-major (``H * W``)     ``m[r, c]``
``position``   ``position.x[x]`` (``W``) then             ``(p_x - x) / W``, ``(p_y - y) / H``
               ``position.y[y]`` (``H``)
``heading``    ``heading[north|east|south|west]`` (4)     ``d . d'``
``goal``       ``goal.x[x]`` then ``goal.y[y]`` (W + H)   as position with the goal
``distance``   ``distance`` (1)                           ``1 - 2 ||p - g||_2 / sqrt(H^2 + W^2)``
``naive``      ``naive[forward|left|right]`` (3)          ``2 [pi_0 = a] - 1``
``predictive`` ``predictive[forward]`` (1)                see :class:`Predictive`
``deadend``    ``deadend[ahead]`` (1)                     see :class:`DeadEnd`
``obstacle``   ``obstacle[ahead|left|right]`` (3)         ``1 - 2 (k - 1) / r``, or -1
``ego``        ``ego[dr,dc]``, row-major ((2w+1)^2)       see :class:`Egocentric`
``prior``      ``prior[forward|left|right]`` then         ``2 [pi_L = a] - 1``; ``2 qbar - 1``
               ``prior.occupied[ahead|left|right]`` (6)   (learned: see :class:`Prior`; input
                                                          ``obs.inputs["prior"]``)
=============  =========================================  =========================================

Presets (:data:`PRESETS`, preset name -> family classes; the family order is part of the gene layout
and never changes):

* ``"B0"``: vision, position, heading, goal (the paper's base model ``G_0``);
* ``"heuristic"``: distance, naive, predictive, deadend, obstacle (every heuristic predicate);
* ``"paper"``: vision, position, heading, goal, naive, deadend, distance, obstacle (the paper's
  experiment model: ``G_0`` + naive + dead end + distance + obstacles ahead/left/right, no predictive);
* ``"paper+predictive"``: ``"paper"`` then predictive (so ``"paper"`` is a prefix of it);
* ``"ego"``: ego (window ``w = floor(radius)``), heading, naive, deadend, distance, obstacle: the
  experiment model with the allocentric vision/position/goal blocks replaced by an egocentric window
  (its size does not depend on the map size).
* ``"transfer"``: heading, naive, prior, deadend, distance, obstacle: only predicates that mean the
  same on any floor (no absolute cells), with the learned family (rules that transfer to unseen floors).

``radius`` (default 5, the paper's vision radius) is the ``r`` of the obstacle and dead-end
predicates and sets the egocentric window, unless a family's own settings give another (:attr:`Family.SETTINGS`).

Devices: the memory, pose and goal tensors of an :class:`Observation` live on ``world.device``; the
distance fields ``lower``/``upper`` stay where the :class:`~torchnav.world.planning.MemoryField` keeps them
(CPU, shared with the numba kernels, not copied), and :class:`Predictive` gathers its four numbers
per robot there. :class:`DeadEnd` runs its numba flood fill on a CPU copy of the memory when the world
is on an accelerator. Every output is on ``obs.memory.device``.
"""

from __future__ import annotations

import math
import numba
from typing import Sequence

import numpy as np
import torch
from torch import nn

from torchnav.errors import ConfigError
from torchnav.policy import predicate_kernels
from torchnav.policy.observation import Observation
from torchnav.policy.occupancy import OccupancyPrior
from torchnav.policy.planner import prior_rollout
from torchnav.world.dial import SKILL_RANGE, PriorPlanner, check_planner, planner_settings
from torchnav.world.portfolio import Portfolio, check_portfolio
from torchnav.world.headings import ACTIONS, DC, DR, HEADINGS, heading_steps, left_of, right_of

__all__ = [
    "DEFAULT_GENE_FAMILIES",
    "DeadEnd",
    "Distance",
    "Egocentric",
    "FAMILY_CLASSES",
    "Family",
    "Goal",
    "Heading",
    "Naive",
    "Obstacles",
    "Position",
    "PRESETS",
    "PredicateSet",
    "Predictive",
    "Prior",
    "Vision",
    "family_settings",
    "predicate_set",
]

DEADEND_SERIAL_MAX = 256  # batches up to this size search dead ends on one thread (see world.planning.SERIAL_MAX)


# --------------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------------


def _check_hw(H, W):
    for field, v in (("H", H), ("W", W)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v <= 0:
            raise ConfigError(field, f"must be a positive integer, got {v!r}")
    return int(H), int(W)


def _check_radius(radius, field="radius"):
    if isinstance(radius, bool) or not isinstance(radius, (int, float, np.integer, np.floating)):
        raise ConfigError(field, f"must be a positive number, got {radius!r}")
    if not math.isfinite(float(radius)) or radius <= 0:
        raise ConfigError(field, f"must be a positive number, got {radius!r}")
    return float(radius)


def action_signs(a: torch.Tensor) -> torch.Tensor:
    """``[B, 3] float32``: +1 at each row's action of ``a [B] int64`` (0 forward, 1 left, 2 right), -1
    elsewhere; all -1 where ``a`` is -1 (no action)."""
    return 2.0 * torch.nn.functional.one_hot(a.clamp(min=0), 3).to(torch.float32) * (a >= 0)[:, None] - 1.0


def _check_obs(obs: Observation, H: int, W: int, family: str):
    if tuple(obs.memory.shape[1:]) != (H, W):
        raise ConfigError(
            "predicates", f"{family} was built for {H} x {W} maps, got memory of shape {tuple(obs.memory.shape)}"
        )


class Family(nn.Module):
    """Base class of a predicate family: ``names`` and ``forward(obs) -> [B, n] float32``.

    A family declares what it is built from and what it reads, so that :func:`predicate_set`,
    :meth:`PredicateSet.resized` and the rollout provide it without knowing the family (a new family
    with inputs of its own edits no generic code; ``tests/policy/test_predicates.py`` builds one):

    * :meth:`build` makes it for a set of ``H x W`` maps with vision radius ``radius`` from its own
      settings, the keyword arguments named in :attr:`SETTINGS` (read back by :meth:`settings`, so
      ``type(f).build(H, W, radius, **f.settings())`` is ``f`` for other maps);
    * :meth:`inputs` names the sources it reads beyond the observation's own fields (a planner, a
      model's output, anything built from the world): each is built for the robots of a world at an
      episode's start, and its ``view(state)``, asked once per state, is ``obs.inputs[name]``
      (:func:`~torchnav.policy.observation.make_observation`);
    * ``needs_upper``: it reads ``obs.upper``, the upper-bound field of the observation proper;
    * ``learned``: it owns trained weights (in the set's ``state_dict``), which a run trains or loads.

    ``family_name`` is the key in :attr:`PredicateSet.slices` and in :data:`FAMILY_CLASSES`.
    """

    family_name = "family"
    #: the keyword arguments of :meth:`build` that are this family's own settings
    SETTINGS: tuple[str, ...] = ()
    needs_upper = False
    learned = False

    def __init__(self):
        super().__init__()
        self.names: list[str] = []

    @classmethod
    def build(cls, H: int, W: int, radius: float, /, **settings) -> "Family":
        """This family for a set of ``H x W`` maps with vision radius ``radius`` and ``settings`` (names
        from :attr:`SETTINGS`; the set's arguments are positional, so a family may have a setting
        called ``radius`` of its own); a family that depends on the map size or the radius overrides it."""
        return cls(**settings)

    def settings(self) -> dict:
        """This family's own settings (:attr:`SETTINGS`), as :meth:`build` takes them."""
        return {k: getattr(self, k) for k in self.SETTINGS}

    def inputs(self, world) -> dict[str, object]:
        """The sources this family reads for the robots of ``world`` (a
        :class:`~torchnav.world.env.World`), by name; none by default. A source has ``view(state)``,
        whose value (a ``[B, ...]`` tensor, or an object with ``take(idx)``) the observation carries as
        ``obs.inputs[name]``; it is asked once per state, in the episode's order."""
        return {}

    @property
    def n(self) -> int:
        return len(self.names)

    def write(self, obs: Observation, out: torch.Tensor) -> None:
        """Write ``forward(obs)`` into ``out [B, n] float32`` (a view, e.g. a column slice of a set's
        output); families override it to skip the intermediate tensor."""
        out.copy_(self.forward(obs))

    def spec(self) -> dict:
        """The settings that fix this family's layout and values."""
        return {"family": self.family_name}

    def extra_repr(self) -> str:
        return f"n={self.n}"


# --------------------------------------------------------------------------------------------------
# the base set B0
# --------------------------------------------------------------------------------------------------


class Vision(Family):
    """``vision[r,c] = m[r, c]`` for every cell, row-major: ``[B, H, W] -> [B, H * W]``.

    Predicate ``r * W + c`` is cell ``(r, c)``.
    """

    family_name = "vision"

    def __init__(self, H: int, W: int):
        super().__init__()
        self.H, self.W = _check_hw(H, W)
        self.names = [f"vision[{r},{c}]" for r in range(self.H) for c in range(self.W)]

    @classmethod
    def build(cls, H, W, radius, /, **settings):
        return cls(H, W, **settings)

    def forward(self, obs: Observation) -> torch.Tensor:
        """``[B, H * W] float32``."""
        _check_obs(obs, self.H, self.W, "vision")
        return obs.memory.reshape(obs.memory.shape[0], -1).to(torch.float32)

    def write(self, obs: Observation, out: torch.Tensor) -> None:
        _check_obs(obs, self.H, self.W, "vision")
        out.copy_(obs.memory.reshape(obs.memory.shape[0], -1))  # int8 -> float32 in one pass

    def spec(self):
        return {"family": self.family_name, "H": self.H, "W": self.W}


class _Coords(Family):
    """``prefix.x[x] = (q_x - x) / W`` for ``x = 0..W-1`` then ``prefix.y[y] = (q_y - y) / H``, with
    ``H, W`` the robot's own domain size (:meth:`Observation.sizes`)."""

    def __init__(self, H: int, W: int):
        super().__init__()
        self.H, self.W = _check_hw(H, W)
        p = self.family_name
        self.names = [f"{p}.x[{x}]" for x in range(self.W)] + [f"{p}.y[{y}]" for y in range(self.H)]
        self.register_buffer("xs", torch.arange(self.W, dtype=torch.float32), persistent=False)
        self.register_buffer("ys", torch.arange(self.H, dtype=torch.float32), persistent=False)

    @classmethod
    def build(cls, H, W, radius, /, **settings):
        return cls(H, W, **settings)

    def _point(self, obs: Observation) -> torch.Tensor:
        raise NotImplementedError

    def forward(self, obs: Observation) -> torch.Tensor:
        """``[B, W + H] float32``."""
        _check_obs(obs, self.H, self.W, self.family_name)
        q = self._point(obs).to(torch.float32)  # [B, 2] (row, col)
        xs, ys = self.xs.to(q.device), self.ys.to(q.device)
        hw = obs.sizes()
        bx = (q[:, 1:2] - xs[None, :]) / hw[:, 1:2]
        by = (q[:, 0:1] - ys[None, :]) / hw[:, 0:1]
        return torch.cat([bx, by], dim=1)

    def spec(self):
        return {"family": self.family_name, "H": self.H, "W": self.W}


class Position(_Coords):
    """``position.x[x] = (p_x - x) / W`` (``x = 0..W-1``), then ``position.y[y] = (p_y - y) / H``.

    ``p_x`` is the robot's column, ``p_y`` its row. ``[B, W + H]``; values in ``(-1, 1)``.
    """

    family_name = "position"

    def _point(self, obs):
        return obs.pos


class Goal(_Coords):
    """``goal.x[x] = (g_x - x) / W`` then ``goal.y[y] = (g_y - y) / H``: :class:`Position` with the goal."""

    family_name = "goal"

    def _point(self, obs):
        return obs.goal


class Heading(Family):
    """``heading[d'] = d . d'`` for ``d' = north, east, south, west`` (unit vectors): ``[B, 4]``.

    Facing north gives ``(1, 0, -1, 0)``; in general predicate ``j`` is ``cos(90 deg * (h - j))``.
    """

    family_name = "heading"

    def __init__(self):
        super().__init__()
        self.names = [f"heading[{d}]" for d in HEADINGS]
        table = torch.tensor([[DR[h] * DR[j] + DC[h] * DC[j] for j in range(4)] for h in range(4)],
                             dtype=torch.float32)
        self.register_buffer("table", table, persistent=False)

    def forward(self, obs: Observation) -> torch.Tensor:
        """``[B, 4] float32``."""
        return self.table.to(obs.heading.device)[obs.heading]


# --------------------------------------------------------------------------------------------------
# heuristic predicates
# --------------------------------------------------------------------------------------------------


class Distance(Family):
    """``distance = 1 - 2 ||p - g||_2 / sqrt(H^2 + W^2)``: ``[B, 1]``, in ``(-1, 1]`` (1 on the goal);
    ``H, W`` are the robot's own domain size (:meth:`Observation.sizes`)."""

    family_name = "distance"

    def __init__(self, H: int, W: int):
        super().__init__()
        self.H, self.W = _check_hw(H, W)
        self.names = ["distance"]

    @classmethod
    def build(cls, H, W, radius, /, **settings):
        return cls(H, W, **settings)

    def forward(self, obs: Observation) -> torch.Tensor:
        """``[B, 1] float32``."""
        d = (obs.pos - obs.goal).to(torch.float32)
        dist = torch.sqrt((d * d).sum(dim=1, keepdim=True))
        diag = torch.sqrt((obs.sizes() ** 2).sum(dim=1, keepdim=True))
        return 1.0 - 2.0 * dist / diag

    def spec(self):
        return {"family": self.family_name, "H": self.H, "W": self.W}


class Naive(Family):
    """``naive[a] = 2 [pi_0 = a] - 1`` for ``a = forward, left, right``: ``[B, 3]``, one +1 per row."""

    family_name = "naive"

    def __init__(self):
        super().__init__()
        self.names = [f"naive[{a}]" for a in ACTIONS]

    def forward(self, obs: Observation) -> torch.Tensor:
        """``[B, 3] float32``."""
        a = obs.naive.to(torch.int64)
        return action_signs(a)


def _ahead(obs: Observation):
    """Cell ahead ``(ar, ac) [B]`` (unclamped) and its in-grid mask ``[B] bool``."""
    H, W = obs.memory.shape[1:]
    dev = obs.heading.device
    DR_T, DC_T = heading_steps(dev)
    dr, dc = DR_T[obs.heading], DC_T[obs.heading]
    ar = obs.pos[:, 0] + dr
    ac = obs.pos[:, 1] + dc
    inb = (ar >= 0) & (ar < H) & (ac >= 0) & (ac < W)
    return ar, ac, inb


class Predictive(Family):
    """``predictive[forward]``: "forward surely increases (+1) / surely decreases (-1) the true distance".

    With ``L`` the lower-bound field (unknown as free), ``U`` the upper-bound field (unknown as
    occupied; both :class:`~torchnav.world.planning.MemoryField` distances, so ``L <= true <= U``), ``s`` the
    robot's state and ``s'`` the state after forward:

    * ``+1`` if ``L(s') > U(s)``, ``-1`` if ``U(s') < L(s)``, else ``0``;
    * :data:`torchnav.world.kernels.INF` is +infinity: ``U(s) = INF`` (no known-free path to the goal yet)
      never gives +1, ``L(s') = INF`` with a finite ``U(s)`` gives +1;
    * cell ahead known occupied or off the grid: ``s' = s``, which gives 0 (``L <= U``);
    * cell ahead unknown (only with a vision stencil that misses the adjacent cells): 0, since forward
      may either move or be blocked (a blocked forward leaves the distance unchanged, so neither claim
      is sure). The goal cell counts as known free, as in the fields.

    ``[B, 1]``; reads ``obs.lower`` and ``obs.upper`` (required) on their own device.
    """

    family_name = "predictive"
    needs_upper = True

    def __init__(self):
        super().__init__()
        self.names = ["predictive[forward]"]

    def forward(self, obs: Observation) -> torch.Tensor:
        """``[B, 1] float32``."""
        if obs.upper is None:
            raise ConfigError("upper_field", "the predictive predicate needs the upper-bound field U "
                              "(make_observation(..., upper_field=MemoryField(world, state, 'occupied')))")
        B, H, W = obs.memory.shape
        dev = obs.memory.device
        ar, ac, inb = _ahead(obs)
        arc, acc = ar.clamp(0, H - 1), ac.clamp(0, W - 1)
        b = torch.arange(B, device=dev)
        ahead_mem = obs.memory[b, arc, acc]
        at_goal = (ar == obs.goal[:, 0]) & (ac == obs.goal[:, 1])
        moves = inb & ((ahead_mem < 0) | at_goal)
        fdev = obs.lower.device
        L, U = obs.lower, obs.upper.to(fdev)
        bf = b.to(fdev)
        r, c, h = obs.pos[:, 0].to(fdev), obs.pos[:, 1].to(fdev), obs.heading.to(fdev)
        rp, cp = arc.to(fdev), acc.to(fdev)
        Ls, Us = L[bf, r, c, h], U[bf, r, c, h]
        Lp, Up = L[bf, rp, cp, h], U[bf, rp, cp, h]
        val = (Lp > Us).to(torch.float32) - (Up < Ls).to(torch.float32)
        val = val.to(dev)
        return torch.where(moves, val, torch.zeros_like(val))[:, None]


class DeadEnd(Family):
    """``deadend[ahead]``: is the region behind the cell ahead a closed pocket? ``[B, 1]`` in ``{-1, 0, 1}``.

    Definition (docs/model.md, section 4, made precise). Let ``a`` be the cell ahead and ``R`` the *known region through
    a*: the cells reached by a 4-connected breadth-first flood fill from ``a`` over known-free cells
    (memory ``-1``; the goal cell always counts as known free), never entering the robot's own cell.
    The fill distance of a cell is its number of steps from the robot (the robot 0, ``a`` 1). A cell
    that is not known free but unknown (memory ``0``) and adjacent to ``R`` (or ``a`` itself) is
    *reached* at fill distance one more than its neighbour in ``R``, but the fill does not go through it.

    * ``+1`` (dead end): ``a`` is off the grid or known occupied (forward cannot enter anything; the
      empty region is vacuously a closed pocket), or the fill ends without reaching the goal or any
      unknown cell: ``R`` is fully known, bounded by known obstacles, the grid edge and the robot,
      and holds no goal.
    * ``-1`` (open): the fill reaches the goal cell (anywhere), or reaches an unknown cell at fill
      distance ``<= radius`` (the unknown space opens within ``radius`` steps of walking).
    * ``0`` otherwise: the only unknown cells reached are farther than ``radius`` steps, or ``R`` has
      more than ``max_cells`` cells before either answer is decided (a very large region is not
      called a pocket).

    "Within the vision radius" is measured by fill (walking) distance, not Euclidean distance: an
    unknown cell behind a wall right beside the robot does not make the way ahead open. Breadth-first
    order makes the -1 by a near unknown cell exact under the cap (``max_cells`` must hold the
    ``2 r (r + 1) + 1`` cells within walking distance ``r``); only the goal test and the +1 are
    affected by the cap.

    Cost: at most ``max_cells`` cells per robot per step (default 2048, about a 45 x 45 room), usually
    a few dozen: the fill stops at the first near unknown cell. A numba kernel
    (:func:`torchnav.policy.predicate_kernels.deadend_batch`) over robot chunks in parallel; its scratch is
    allocated on the first call and reused while ``(H, W)`` and the thread count stay the same.
    """

    family_name = "deadend"
    SETTINGS = ("radius", "max_cells")

    @classmethod
    def build(cls, H, W, radius, /, **settings):
        """The set's ``radius`` unless ``settings`` gives one."""
        return cls(**{"radius": radius, **settings})

    def __init__(self, radius: float = 5, max_cells: int = 2048):
        super().__init__()
        self.radius = _check_radius(radius)
        need = 2 * int(math.floor(self.radius)) * (int(math.floor(self.radius)) + 1) + 1
        if isinstance(max_cells, bool) or not isinstance(max_cells, (int, np.integer)) or max_cells < need:
            raise ConfigError("max_cells", f"must be an integer >= {need} (the cells within walking distance "
                              f"{self.radius:g}), got {max_cells!r}")
        self.max_cells = int(max_cells)
        self.names = ["deadend[ahead]"]
        self._scratch = None
        self._scratch_key = None

    def _get_scratch(self, H, W):
        n_chunks = 4 * numba.get_num_threads()
        key = (n_chunks, H, W)
        if self._scratch_key != key:
            self._scratch = predicate_kernels.make_deadend_scratch(n_chunks, H, W, self.max_cells)
            self._scratch_key = key
        return self._scratch

    def forward(self, obs: Observation) -> torch.Tensor:
        """``[B, 1] float32``."""
        B, H, W = obs.memory.shape
        dev = obs.memory.device
        cpu = lambda t: np.ascontiguousarray(t.detach().cpu().numpy())  # noqa: E731
        mem = cpu(obs.memory)
        if mem.dtype != np.int8:
            mem = mem.astype(np.int8)
        out = np.empty(B, dtype=np.float32)
        mark, queue, qdist, stamps = self._get_scratch(H, W)
        fn = predicate_kernels.deadend_batch if B > DEADEND_SERIAL_MAX else predicate_kernels.deadend_batch_serial
        fn(
            mem, cpu(obs.pos).astype(np.int64, copy=False), cpu(obs.heading).astype(np.int64, copy=False),
            cpu(obs.goal).astype(np.int64, copy=False), self.radius, self.max_cells,
            mark, queue, qdist, stamps, out,
        )
        return torch.from_numpy(out).to(dev)[:, None]

    def spec(self):
        return {"family": self.family_name, "radius": self.radius, "max_cells": self.max_cells}

    def __getstate__(self):  # scratch is a cache, not state
        d = self.__dict__.copy()
        d["_scratch"] = None
        d["_scratch_key"] = None
        return d


class Obstacles(Family):
    """``obstacle[ahead|left|right]``: nearest known obstacle along a ray, ``[B, 3]``.

    The rays point along the heading (ahead), ``(h + 3) % 4`` (left) and ``(h + 1) % 4`` (right). With
    ``k >= 1`` the number of steps from the robot to the first cell on the ray that is known occupied
    (memory ``+1``) or off the grid: ``1 - 2 (k - 1) / r`` for ``k <= r`` (``k = 1``, adjacent: +1),
    ``-1`` when there is none within ``r`` steps. Unknown cells do not stop the ray.
    """

    family_name = "obstacle"
    SETTINGS = ("radius",)

    @classmethod
    def build(cls, H, W, radius, /, **settings):
        """The set's ``radius`` unless ``settings`` gives one."""
        return cls(**{"radius": radius, **settings})

    def __init__(self, radius: float = 5):
        super().__init__()
        self.radius = _check_radius(radius)
        self.kmax = int(math.floor(self.radius))
        self.names = ["obstacle[ahead]", "obstacle[left]", "obstacle[right]"]
        ks = torch.arange(1, self.kmax + 1, dtype=torch.int64)
        self.register_buffer("ks", ks, persistent=False)
        vals = torch.cat([1.0 - 2.0 * (ks.to(torch.float64) - 1) / self.radius, torch.tensor([-1.0], dtype=torch.float64)])
        self.register_buffer("vals", vals.to(torch.float32), persistent=False)

    def forward(self, obs: Observation) -> torch.Tensor:
        """``[B, 3] float32``."""
        B, H, W = obs.memory.shape
        dev = obs.memory.device
        if self.kmax == 0:
            return torch.full((B, 3), -1.0, device=dev)
        dr, dc = heading_steps(dev)
        h = obs.heading
        dirs = torch.stack([h, left_of(h), right_of(h)], dim=1)  # [B, 3]
        ks = self.ks.to(dev)
        r = obs.pos[:, 0, None, None] + dr[dirs][:, :, None] * ks  # [B, 3, k]
        c = obs.pos[:, 1, None, None] + dc[dirs][:, :, None] * ks
        inb = (r >= 0) & (r < H) & (c >= 0) & (c < W)
        flat = (torch.arange(B, device=dev)[:, None, None] * H + r.clamp(0, H - 1)) * W + c.clamp(0, W - 1)
        occ = (obs.memory.reshape(-1)[flat] > 0) | ~inb  # [B, 3, k]
        any_ = occ.any(dim=2)
        first = torch.where(any_, occ.to(torch.int8).argmax(dim=2), torch.full_like(any_, self.kmax, dtype=torch.int64))
        return self.vals.to(dev)[first]

    def spec(self):
        return {"family": self.family_name, "radius": self.radius}


class Egocentric(Family):
    """``ego[dr,dc]``: a ``(2w+1) x (2w+1)`` window of the memory around the robot, heading up.

    ``dr, dc`` in ``-w..w`` (row-major names) are egocentric: ``dr < 0`` is ahead, ``dc > 0`` to the
    robot's right. ``ego[dr,dc] = m[p + (-dr) * f + dc * q]`` with ``f`` the heading's unit step and
    ``q`` the right-hand one (``(h + 1) % 4``); facing north this is ``m[p_r + dr, p_c + dc]``.
    Off-grid cells read +1 (occupied). ``[B, (2w+1)^2]``; ``ego[0,0]`` is the robot's cell (-1).
    """

    family_name = "ego"
    SETTINGS = ("window",)

    @classmethod
    def build(cls, H, W, radius, /, **settings):
        """The window ``w = floor(radius)`` (the vision radius's reach) unless ``settings`` gives one."""
        return cls(**{"window": int(math.floor(radius)), **settings})

    def __init__(self, window: int = 5):
        super().__init__()
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 0:
            raise ConfigError("window", f"must be a non-negative integer, got {window!r}")
        self.window = w = int(window)
        offs = [(dr, dc) for dr in range(-w, w + 1) for dc in range(-w, w + 1)]
        self.names = [f"ego[{dr},{dc}]" for dr, dc in offs]
        o = torch.tensor(offs, dtype=torch.int64)  # [(2w+1)^2, 2]
        world = []
        for h in range(4):
            f = torch.tensor([DR[h], DC[h]])
            q = torch.tensor([DR[right_of(h)], DC[right_of(h)]])
            world.append(-o[:, 0:1] * f + o[:, 1:2] * q)
        self.register_buffer("world_offsets", torch.stack(world), persistent=False)  # [4, (2w+1)^2, 2]

    def forward(self, obs: Observation) -> torch.Tensor:
        """``[B, (2w+1)^2] float32``."""
        B, H, W = obs.memory.shape
        dev = obs.memory.device
        off = self.world_offsets.to(dev)[obs.heading]  # [B, (2w+1)^2, 2]
        r = obs.pos[:, 0, None] + off[..., 0]
        c = obs.pos[:, 1, None] + off[..., 1]
        inb = (r >= 0) & (r < H) & (c >= 0) & (c < W)
        flat = (torch.arange(B, device=dev)[:, None] * H + r.clamp(0, H - 1)) * W + c.clamp(0, W - 1)
        v = obs.memory.reshape(-1)[flat].to(torch.float32)
        return torch.where(inb, v, torch.ones_like(v))

    def spec(self):
        return {"family": self.family_name, "window": self.window}


# --------------------------------------------------------------------------------------------------
# learned predicates
# --------------------------------------------------------------------------------------------------


class Prior(Family):
    """The learned family (docs/model.md, section 4b): the learned planner ``pi_L`` as a heuristic
    action predicate and the occupancy prior's view around the robot as fuzzy predicates.

    * ``prior[a] = 2 [pi_L = a] - 1`` for ``a = forward, left, right`` (like ``naive[a]`` for ``pi_0``);
    * ``prior.occupied[d] = 2 qbar - 1`` for ``d = ahead, left, right``: ``qbar`` is the predicted
      occupancy ``q`` (exact on known cells) averaged over the ``reach`` cells in that direction from
      the robot; off the grid counts as occupied.

    The module owns the network (:class:`~torchnav.policy.occupancy.OccupancyPrior`, ``self.model``), so
    its weights are in the predicate set's ``state_dict`` and a run's checkpoint. ``lam``, ``refresh``,
    ``price``, ``trust``, ``skill_range`` and ``skill_cells`` configure the planner (:class:`~torchnav.world.dial.PriorPlanner`): the
    family's one input (:meth:`inputs`), which the rollout builds at each episode's start and whose
    view (a :class:`~torchnav.world.dial.PriorView`) the family reads in ``obs.inputs["prior"]``.
    ``[B, 6]``; with a ``portfolio`` of ``P`` plan strings (:mod:`torchnav.world.portfolio`) ``[B, 6 + 3P +
    3 + 1 + P]``, after the six:

    * ``prior.plan[PLAN][a] = 2 [plan = a] - 1``, three per plan (its action, as ``prior[a]`` for ``pi_L``);
    * ``prior.last[a]``: +1 for the action that led to this state, all -1 at an episode's start;
    * ``prior.off[pi_L]``, ``prior.off[PLAN]``: +1 where that action was not the planner's choice at the
      state before (the robot just left it), else -1.
    """

    family_name = "prior"
    SETTINGS = ("channels", "dilations", "lines", "lam", "refresh", "reach", "price", "trust", "skill_range",
                "skill_cells", "portfolio")
    learned = True

    def __init__(self, channels: int = 24, lam: float = 10.0, refresh: int = 8, reach: int = 5, price: str = "absolute",
                 trust: str = "always", dilations: tuple[int, ...] = (1, 2, 4, 8), lines: bool = False,
                 skill_range: tuple[float, float] = SKILL_RANGE, skill_cells: float = 0.0,
                 portfolio: tuple[str, ...] = ()):
        super().__init__()
        check_planner(lam, refresh, price, trust, skill_range, skill_cells)
        self.price, self.trust = price, trust
        self.skill_range = (float(skill_range[0]), float(skill_range[1]))
        self.skill_cells = float(skill_cells)
        if isinstance(reach, bool) or not isinstance(reach, int) or reach < 1:
            raise ConfigError("prior.reach", f"must be an integer >= 1, got {reach!r}")
        self.model = OccupancyPrior(channels, dilations, lines)
        self.lam, self.refresh, self.reach = float(lam), int(refresh), int(reach)
        self.portfolio = check_portfolio(portfolio, self.planner_settings)
        self.names = [f"prior[{a}]" for a in ACTIONS] + [f"prior.occupied[{d}]" for d in ("ahead", "left", "right")]
        if self.portfolio:
            self.names += [f"prior.plan[{p}][{a}]" for p in self.portfolio for a in ACTIONS]
            self.names += [f"prior.last[{a}]" for a in ACTIONS]
            self.names += [f"prior.off[{p}]" for p in ("pi_L", *self.portfolio)]

    @property
    def channels(self) -> int:
        return self.model.channels

    @property
    def dilations(self) -> tuple[int, ...]:
        return self.model.dilations

    @property
    def lines(self) -> bool:
        return self.model.lines

    @property
    def planner_settings(self) -> dict:
        """``lam``, ``refresh``, ``price``, ``trust``, ``skill_range`` and ``skill_cells``: the keyword arguments of this
        family's planner (:class:`~torchnav.world.dial.PriorPlanner`, :func:`~torchnav.policy.planner.prior_rollout`)."""
        return planner_settings(self)

    def planner(self, world) -> PriorPlanner:
        """A :class:`~torchnav.world.dial.PriorPlanner` for the robots of ``world``."""
        return PriorPlanner(self.model, world, **self.planner_settings)

    def inputs(self, world) -> dict[str, object]:
        """``{"prior": self.planner(world)}``, or with a ``portfolio`` its
        :class:`~torchnav.world.portfolio.Portfolio` (the planner and the plans, one network pass a refresh)."""
        if self.portfolio:
            return {"prior": Portfolio(self.model, world, self.planner_settings, self.portfolio)}
        return {"prior": self.planner(world)}

    def rollout(self, world, record: bool = False, guard: bool = True, stats: dict | None = None):
        """The learned planner alone on every robot of ``world``, with this family's settings
        (:func:`~torchnav.policy.planner.prior_rollout`): ``(state, trajectory [T + 1, B, 3] or None)``."""
        return prior_rollout(world, self.model, record=record, guard=guard, stats=stats, **self.planner_settings)

    def forward(self, obs: Observation) -> torch.Tensor:
        """``[B, n] float32`` (``n = 6`` without a portfolio; see the class doc)."""
        view = obs.inputs.get("prior")
        if view is None:
            raise ConfigError("predicates", "the prior family needs obs.inputs['prior'] (build the observation "
                              "with the set's inputs, make_observation(..., inputs=pset.inputs(world)): "
                              "torchnav.policy.rollout.Rollout does)")
        a = view.action.to(obs.memory.device, torch.int64)
        act = action_signs(a)
        q = view.q.to(obs.memory.device, torch.float32)
        B, H, W = q.shape
        DR_T, DC_T = heading_steps(obs.memory.device)
        k = torch.arange(1, self.reach + 1, device=obs.memory.device)
        bidx = torch.arange(B, device=obs.memory.device)[:, None]
        cols = []
        for h in (obs.heading, left_of(obs.heading), right_of(obs.heading)):
            r = obs.pos[:, 0, None] + DR_T[h][:, None] * k[None]
            c = obs.pos[:, 1, None] + DC_T[h][:, None] * k[None]
            inb = (r >= 0) & (r < H) & (c >= 0) & (c < W)
            v = q[bidx, r.clamp(0, H - 1), c.clamp(0, W - 1)]
            cols.append(torch.where(inb, v, torch.ones_like(v)).mean(1))
        out = [act, 2.0 * torch.stack(cols, 1) - 1.0]
        if self.portfolio:
            if view.plans is None:
                raise ConfigError("predicates", "a prior family with a portfolio needs its Portfolio's view in "
                                  "obs.inputs['prior'] (build the inputs with pset.inputs(world))")
            plans = view.plans.to(obs.memory.device, torch.int64)
            out.append(action_signs(plans.reshape(-1)).reshape(B, -1))
            out.append(action_signs(view.last.to(obs.memory.device, torch.int64)))
            out.append(2.0 * view.off.to(obs.memory.device, torch.float32) - 1.0)
        return torch.cat(out, 1)

    def spec(self):
        out = {"family": self.family_name, "channels": self.model.channels, "lam": self.lam,
               "refresh": self.refresh, "reach": self.reach}
        if self.dilations != (1, 2, 4, 8):  # recorded only when set: specs saved before the option stay valid
            out["dilations"] = list(self.dilations)
        if self.lines:
            out["lines"] = True
        if self.price != "absolute":
            out["price"] = self.price
        if self.trust != "always":
            out["trust"] = self.trust
        if self.skill_range != SKILL_RANGE:
            out["skill_range"] = list(self.skill_range)
        if self.skill_cells:
            out["skill_cells"] = self.skill_cells
        if self.portfolio:
            out["portfolio"] = list(self.portfolio)
        return out


# --------------------------------------------------------------------------------------------------
# predicate sets
# --------------------------------------------------------------------------------------------------


class PredicateSet(nn.Module):
    """An ordered composition of predicate families: ``forward(obs) -> b [B, n] float32``.

    Attributes:
        families: ``nn.ModuleDict`` family name -> module, in layout order.
        names: ``list[str]`` all ``n`` predicate names, concatenated in family order (unique).
        slices: ``dict[str, slice]`` family name -> its columns of ``b``.
        n: the number of predicates.
        needs_upper: some family reads ``obs.upper`` (build the observation with an upper field).
        preset, H, W, radius: how the set was built (see :meth:`spec`).

    What its families read beyond the observation proper, :meth:`inputs` builds for a world.
    """

    def __init__(self, families: Sequence[Family], H: int, W: int, radius: float = 5, preset: str | None = None):
        super().__init__()
        self.H, self.W = _check_hw(H, W)
        self.radius = _check_radius(radius)
        self.preset = preset
        self.families = nn.ModuleDict()
        self.slices: dict[str, slice] = {}
        self.names: list[str] = []
        for fam in families:
            key = fam.family_name
            if key in self.families:
                raise ConfigError("predicates", f"family {key!r} appears twice (expected each family at most once)")
            self.families[key] = fam
            self.slices[key] = slice(len(self.names), len(self.names) + fam.n)
            self.names.extend(fam.names)
        if len(set(self.names)) != len(self.names):
            raise ConfigError("predicates", "predicate names are not unique")
        self._index = {nm: i for i, nm in enumerate(self.names)}

    @property
    def n(self) -> int:
        return len(self.names)

    @property
    def needs_upper(self) -> bool:
        return any(f.needs_upper for f in self.families.values())

    def inputs(self, world) -> dict[str, object]:
        """The sources every family reads for the robots of ``world`` (:meth:`Family.inputs`), by name:
        build them at an episode's start and pass them to
        :func:`~torchnav.policy.observation.make_observation`. Raises ConfigError if two families
        declare the same name."""
        out: dict[str, object] = {}
        owner: dict[str, str] = {}
        for key, fam in self.families.items():
            for name, source in fam.inputs(world).items():
                if name in out:
                    raise ConfigError("predicates", f"families {owner[name]!r} and {key!r} both declare the input "
                                      f"{name!r} (expected one source per name)")
                out[name], owner[name] = source, key
        return out

    def settings(self) -> dict[str, dict]:
        """Each family's own settings (:meth:`Family.settings`) by family name, for those that have any."""
        return {key: fam.settings() for key, fam in self.families.items() if fam.SETTINGS}

    def resized(self, H: int, W: int) -> "PredicateSet":
        """The same families, with the same settings and weights, for ``H x W`` maps (each rebuilt by
        :meth:`Family.build`; the weights of a learned family must not depend on the map size, as the
        prior's fully convolutional network does not)."""
        fams = [type(f).build(H, W, self.radius, **f.settings()) for f in self.families.values()]
        out = PredicateSet(fams, H, W, radius=self.radius, preset=self.preset)
        out.load_state_dict(self.state_dict())
        return out

    def family(self, name: str) -> Family | None:
        """The family module called ``name`` (``"vision"``, ``"position"``, ...), or None if absent."""
        return self.families[name] if name in self.families else None

    def family_mask(self, families, field: str = "learn.gene_families") -> torch.Tensor | None:
        """``[n] bool`` the columns of the named families (None for an empty list: every predicate).

        A name that is no predicate family at all (neither one of :data:`FAMILY_CLASSES` nor a family of
        this set; a typo such as ``"obstacles"`` for ``"obstacle"``) raises ConfigError naming
        ``field``; a real family that this set lacks is skipped, but at least one must be present.
        """
        if not families:
            return None
        known = set(FAMILY_CLASSES) | set(self.families)
        unknown = [f for f in families if f not in known]
        if unknown:
            raise ConfigError(field, f"unknown predicate famil{'ies' if len(unknown) > 1 else 'y'} "
                              f"{unknown} (expected some of {sorted(known)})")
        mask = torch.zeros(self.n, dtype=torch.bool)
        for fam in families:
            if fam in self.slices:
                mask[self.slices[fam]] = True
        if not bool(mask.any()):
            raise ConfigError(field, f"none of {list(families)} is in the predicate set ({list(self.slices)})")
        return mask

    def index(self, name: str) -> int:
        """Column of the predicate ``name`` in ``b`` (e.g. ``index("naive[forward]")``)."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"no predicate {name!r} in this set ({self.n} predicates, families "
                           f"{list(self.families)})") from None

    def forward(self, obs: Observation, out: torch.Tensor | None = None) -> torch.Tensor:
        """``b [B, n] float32``, every value in ``[-1, 1]``, on ``obs.memory.device``.

        ``out``: an optional ``[B, n] float32`` buffer on that device to write into (and return).
        Reusing one buffer across steps avoids the page faults of a fresh ``B * n`` allocation, which
        at ``B = 1024`` on 100 x 100 maps (``n ~ 10^4``) cost more than the predicates themselves.
        """
        if tuple(obs.memory.shape[1:]) != (self.H, self.W):
            raise ConfigError("predicates", f"set built for {self.H} x {self.W} maps, got memory of shape "
                              f"{tuple(obs.memory.shape)}")
        B = obs.memory.shape[0]
        if out is None:
            out = torch.empty((B, self.n), dtype=torch.float32, device=obs.memory.device)
        elif out.shape != (B, self.n) or out.dtype != torch.float32 or out.device != obs.memory.device:
            raise ConfigError("out", f"expected a [{B}, {self.n}] float32 tensor on {obs.memory.device}, got "
                              f"{tuple(out.shape)} {out.dtype} on {out.device}")
        for key, fam in self.families.items():
            fam.write(obs, out[:, self.slices[key]])
        return out

    def spec(self) -> dict:
        """A plain dict that fixes the layout and meaning of ``b`` (store it beside a gene pool)."""
        return {
            "preset": self.preset,
            "H": self.H,
            "W": self.W,
            "radius": self.radius,
            "n": self.n,
            "families": [f.spec() for f in self.families.values()],
        }

    def check_spec(self, spec: dict, source: str | None = None) -> None:
        """Raise :class:`~torchnav.errors.ConfigError` if ``spec`` (from :meth:`spec`, e.g. read from a
        saved gene pool) describes a different layout than this set."""
        mine = self.spec()
        for key in ("preset", "H", "W", "radius", "n", "families"):
            if spec.get(key) != mine[key]:
                raise ConfigError("predicates", f"{key} is {spec.get(key)!r} in the saved spec but {mine[key]!r} "
                                  "in this predicate set (expected the same predicate layout)", source)

    def extra_repr(self) -> str:
        return f"preset={self.preset!r}, H={self.H}, W={self.W}, radius={self.radius:g}, n={self.n}"


#: the families :class:`~torchnav.policy.conditions.Conditions` evaluates incrementally or in closed form
#: (the others are evaluated densely each step)
FACTORED = ("vision", "position", "goal")


def keyed_columns(pset) -> list[str]:
    """The predicate names a keyed gene's ``alpha`` ranges over: every family of ``pset`` but vision,
    position and goal (:data:`FACTORED`), in the predicate set's order."""
    return [name for fam in pset.slices if fam not in FACTORED for name in pset.names[pset.slices[fam]]]


#: family name -> class: every predicate family torchnav defines.
FAMILY_CLASSES = {cls.family_name: cls for cls in (Vision, Position, Heading, Goal, Distance, Naive, Predictive,
                                                   DeadEnd, Obstacles, Egocentric, Prior)}

#: the families new genes condition on by default (``learn.gene_families``, the tuner's ``families``, the
#: evolution baseline's extra genes): the heuristic predicates and heading, which mean the same on any map
DEFAULT_GENE_FAMILIES = ("naive", "deadend", "obstacle", "distance", "heading")

_B0 = (Vision, Position, Heading, Goal)
_PAPER = _B0 + (Naive, DeadEnd, Distance, Obstacles)

#: preset name -> its family classes, in layout order (the gene layout), each built by :meth:`Family.build`
PRESETS: dict[str, tuple[type[Family], ...]] = {
    "B0": _B0,
    "heuristic": (Distance, Naive, Predictive, DeadEnd, Obstacles),
    "paper": _PAPER,
    "paper+predictive": _PAPER + (Predictive,),
    "ego": (Egocentric, Heading, Naive, DeadEnd, Distance, Obstacles),
    "transfer": (Heading, Naive, Prior, DeadEnd, Distance, Obstacles),
}

#: the presets with a learned family (one whose weights a run trains or loads)
LEARNED_PRESETS = tuple(name for name, classes in PRESETS.items() if any(c.learned for c in classes))


def family_settings(spec: dict) -> dict[str, dict]:
    """Each family's own settings (:attr:`Family.SETTINGS`) as recorded in a predicate set's ``spec``
    (:meth:`PredicateSet.spec`), by family name: ``predicate_set(spec["preset"], H, W, spec["radius"],
    settings=family_settings(spec))`` builds that set again (untrained) for ``H x W`` maps."""
    out = {}
    for fam in spec.get("families", []):
        cls = FAMILY_CLASSES.get(fam.get("family"))
        if cls is None:
            raise ConfigError("predicates", f"unknown predicate family {fam.get('family')!r} in the spec "
                              f"(expected one of {sorted(FAMILY_CLASSES)})")
        if cls.SETTINGS:
            out[cls.family_name] = {k: fam[k] for k in cls.SETTINGS if k in fam}
    return out


def predicate_set(name: str, H: int, W: int, radius: float = 5, settings: dict[str, dict] | None = None) -> PredicateSet:
    """The preset predicate set ``name`` (see :data:`PRESETS` and the module docstring) for ``H x W`` maps.

    ``settings``: family name -> that family's own settings (keyword arguments of its
    :meth:`Family.build`, names from its :attr:`Family.SETTINGS`), e.g. ``{"prior": {"lam": 5.0}}``;
    a family without an entry gets its defaults. A learned family's network starts untrained (load
    weights with ``load_state_dict``, or train them: :func:`torchnav.learn.prior.train_prior`).

    Raises :class:`~torchnav.errors.ConfigError` (field ``predicates``) for an unknown name, for
    settings of a family the preset lacks or of a setting the family lacks, and for a bad ``H``,
    ``W`` or ``radius``.
    """
    if name not in PRESETS:
        raise ConfigError("predicates", f"unknown predicate set {name!r} (expected one of {', '.join(PRESETS)})")
    H, W = _check_hw(H, W)
    radius = _check_radius(radius)
    classes = PRESETS[name]
    settings = dict(settings or {})
    extra = [f for f in settings if f not in {c.family_name for c in classes}]
    if extra:
        raise ConfigError("predicates", f"settings for {extra}, which preset {name!r} does not have (expected some "
                          f"of {[c.family_name for c in classes]})")
    fams = []
    for cls in classes:
        own = dict(settings.get(cls.family_name) or {})
        bad = [k for k in own if k not in cls.SETTINGS]
        if bad:
            raise ConfigError(f"predicates.{cls.family_name}", f"unknown setting(s) {bad} (expected some of "
                              f"{list(cls.SETTINGS)})")
        fams.append(cls.build(H, W, radius, **own))
    return PredicateSet(fams, H, W, radius, preset=name)
