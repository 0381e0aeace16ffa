"""State keys: a 63-bit code per robot and step that names "this state, on this floor as the robot
knows it" (the key term of keyed genes, :class:`torchnav.policy.genes.KeyedGenes`).

A keyed gene carries one binary key predicate ``k = +1`` if the robot's current code equals the gene's
key, else ``-1``. Conceptually this is the paper's ``alpha`` over an implicit, countable family of
predicates "the observation is omega", at most one per gene: the paper notes (section "Policy model")
that ``G_0`` contains a condition distinguishing every observation; B0's position predicates are affine
(one gene selects a half-plane, not a state) and sums of many terms clash between floors, so the key
is a single exact term.

The code of a robot at state ``(row, col, heading)`` is a hash of

* its **origin fingerprint**, computed once at reset from what it saw first: the start cell and
  heading, the goal cell and the memory of its vision stencil at the start (off-grid cells count as
  occupied). The memory of those cells never changes, so the fingerprint is constant for the episode,
  and a floor whose first view differs from every training floor never fires a training key;
* the state ``(row, col, heading)``;
* the memory of the vision stencil around the current
  cell. Those cells were seen from this very cell, so on a given floor this part depends only on the
  state, not on the path; it makes a key fire only where the robot's surroundings also match.

Codes are ``>= 0`` (63 bits); ``-1`` is "no key". Collisions between distinct inputs have probability
about ``2^-63`` per pair. The codes do not depend on the map size or padding, so keyed genes transfer
to other map sizes unchanged.
"""

from __future__ import annotations

import torch

_GOLD = -7046029254386353131  # 0x9E3779B97F4A7C15 as int64
_M1 = -4658895280553007687  # 0xBF58476D1CE4E5B9
_M2 = -7723592293110705685  # 0x94D049BB133111EB
_MASK63 = (1 << 63) - 1


def _srl(x: torch.Tensor, s: int) -> torch.Tensor:
    """Logical right shift of int64 (torch's ``>>`` is arithmetic)."""
    return (x >> s) & ((1 << (64 - s)) - 1)


def mix64(x: torch.Tensor) -> torch.Tensor:
    """splitmix64's finaliser on int64 tensors (wrapping arithmetic): a bijection of 64-bit words."""
    x = x + _GOLD
    x = (x ^ _srl(x, 30)) * _M1
    x = (x ^ _srl(x, 27)) * _M2
    return x ^ _srl(x, 31)


def _pack(r: torch.Tensor, c: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    return (r.to(torch.int64) << 34) | (c.to(torch.int64) << 4) | h.to(torch.int64)


def _coefficients(K: int, device) -> torch.Tensor:
    return mix64(torch.arange(1, K + 1, dtype=torch.int64, device=device)) | 1


def stencil_occupied(world, memory: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
    """``[B, V] bool`` the memory of the vision stencil around ``pos [B, 2]`` (``True`` = occupied or
    off-grid; a cell never seen counts as free, which cannot happen for the current cell's stencil)."""
    return _stencil_occupied(world.offsets, memory, pos)


def _stencil_occupied(offsets: torch.Tensor, memory: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
    B, H, W = memory.shape
    cells = pos[:, None, :] + offsets[None, :, :].to(pos.device)
    r, c = cells[..., 0], cells[..., 1]
    valid = (r >= 0) & (r < H) & (c >= 0) & (c < W)
    b = torch.arange(B, device=memory.device)[:, None]
    m = memory[b, r.clamp(0, H - 1), c.clamp(0, W - 1)]
    return ~valid | (m == 1)


def view_hash(world, memory: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
    """``[B] int64`` a hash of :func:`stencil_occupied`."""
    return _view_hash(world.offsets, memory, pos)


def _view_hash(offsets: torch.Tensor, memory: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
    occ = _stencil_occupied(offsets, memory, pos).to(torch.int64)
    return mix64((occ * _coefficients(occ.shape[1], occ.device)).sum(1))


def view_hash_map(world) -> torch.Tensor:
    """``[B, H, W] int64`` :func:`view_hash` of every cell as the robot's memory holds it once it stands
    there: the stencil of the robot's own cell was just observed, so its memory equals the true map
    (off-grid counts as occupied). A lookup table for :func:`state_codes` (same values)."""
    occ = world.occupied
    B, H, W = occ.shape
    off = world.offsets.to(occ.device)
    coef = _coefficients(off.shape[0], occ.device)
    rr = torch.arange(H, device=occ.device)[:, None]
    cc = torch.arange(W, device=occ.device)[None, :]
    acc = torch.zeros(B, H, W, dtype=torch.int64, device=occ.device)
    for k, (dr, dc) in enumerate(off.tolist()):
        r, c = rr + dr, cc + dc
        on = (r >= 0) & (r < H) & (c >= 0) & (c < W)
        o = occ[:, r.clamp(0, H - 1), c.clamp(0, W - 1)] | ~on
        acc = acc + o.to(torch.int64) * coef[k]
    return mix64(acc)


def origin_fingerprint(world, state) -> torch.Tensor:
    """``[B] int64`` the origin fingerprint of robots at their start (call right after ``env.reset``)."""
    v = view_hash(world, state.memory, world.start)
    s = _pack(world.start[:, 0], world.start[:, 1], world.start_heading)
    g = _pack(world.goal[:, 0], world.goal[:, 1], torch.zeros_like(world.goal[:, 0]))
    return mix64(mix64(mix64(v) ^ s) ^ g)


def state_codes(world, state, fingerprint: torch.Tensor, views: torch.Tensor | None = None) -> torch.Tensor:
    """``[B] int64`` codes ``>= 0`` of the robots' current states (see the module docstring).
    ``views [B, H, W]`` (optional, :func:`view_hash_map`) replaces the hash of the memory around each
    robot by a lookup (the same values at a robot's own cell)."""
    return codes_at(world.offsets, state.memory, state.pos, state.heading, fingerprint, views)


def codes_at(offsets: torch.Tensor, memory: torch.Tensor, pos: torch.Tensor, heading: torch.Tensor,
             fingerprint: torch.Tensor, views: torch.Tensor | None = None) -> torch.Tensor:
    """``[B] int64`` the codes of states ``(pos [B, 2], heading [B])`` for robots with memory ``memory
    [B, H, W]`` and origin fingerprints ``fingerprint [B]``; ``offsets [V, 2]`` the vision stencil.
    :func:`state_codes` for any states, not only a batch's current ones (the learner's hindsight chains)."""
    x = fingerprint.to(pos.device) ^ mix64(_pack(pos[:, 0], pos[:, 1], heading))
    if views is not None:
        v = views[torch.arange(pos.shape[0], device=views.device), pos[:, 0], pos[:, 1]]
    else:
        v = _view_hash(offsets, memory, pos)
    x = x ^ mix64(v + 1)
    return mix64(x) & _MASK63


def code_tables(views: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The parts of :func:`codes_at` that depend on one factor each, for a caller that codes many states of
    one world (a rollout codes every step): ``pose [H, W, 4] int64`` the mixed pose of every state and
    ``view [B, H, W] int64`` the mixed view hash of every cell (``views [B, H, W]``, :func:`view_hash_map`).
    :func:`codes_from_tables` combines them into the same codes."""
    B, H, W = views.shape
    r = torch.arange(H, device=views.device)[:, None, None].expand(H, W, 4)
    c = torch.arange(W, device=views.device)[None, :, None].expand(H, W, 4)
    h = torch.arange(4, device=views.device)[None, None, :].expand(H, W, 4)
    return mix64(_pack(r, c, h)), mix64(views + 1)


def codes_from_tables(tables: tuple[torch.Tensor, torch.Tensor], fingerprint: torch.Tensor, pos: torch.Tensor,
                      heading: torch.Tensor) -> torch.Tensor:
    """``[B] int64`` :func:`codes_at` of the robots' states ``(pos [B, 2], heading [B])`` from
    :func:`code_tables` (xor is associative: the same codes, with three table lookups)."""
    pose, view = tables
    r, c = pos[:, 0], pos[:, 1]
    x = fingerprint.to(pos.device) ^ pose[r, c, heading] ^ view[torch.arange(pos.shape[0], device=view.device), r, c]
    return mix64(x) & _MASK63


__all__ = ["code_tables", "codes_at", "codes_from_tables", "mix64", "origin_fingerprint", "state_codes", "stencil_occupied", "view_hash", "view_hash_map"]
