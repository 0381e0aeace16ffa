"""Gene conditions ``c = (alpha . b) / ||alpha||_1`` for all genes and robots at once (docs/model.md, section 5).

Layout: the batch of ``B = P * R`` robots is pool-major: robots ``p*R .. p*R + R - 1`` run pool ``p``.
Conditions are ``[P, R, G]``.

Two implementations with the same result:

* :func:`dense_conditions` builds the full predicate vector ``b [B, n]`` (``n > 10,000`` on a
  100 x 100 map) and multiplies: the reference.
* :class:`Conditions` never builds ``b``. The vision family is a sum over memory cells that only
  change from 0 to +-1, so its activation ``[P, R, G]`` is kept and updated with the few cells each
  step reveals; position and goal predicates are affine in the coordinate
  (``sum_x alpha_x (p_x - x) / W = (p_x S0 - S1) / W``), so two per-gene sums replace ``W + H``
  terms; only the small heuristic families are evaluated densely.
"""

from __future__ import annotations

import torch

from torchnav.world.env import Seen
from torchnav.policy.predicates import FACTORED, keyed_columns
from torchnav.policy.genes import GenePool



def _safe_l1(pool: GenePool) -> torch.Tensor:
    l1 = pool.l1()
    return torch.where(l1 > 0, l1, torch.ones_like(l1))


_KEYED_CACHE: list = []  # [(alpha, key_alpha, ka / l1, alpha / l1 transposed or None)]: the last block seen


def _keyed_factors(keyed):
    """``(key_alpha / l1 [P, K], (alpha / l1) transposed [P, ns, K] or None when alpha is all zero)``,
    cached on the identity of the block's ``alpha`` and ``key_alpha`` tensors (they are replaced, never
    written, when genes are added or die; weights and ages change every step)."""
    if _KEYED_CACHE and _KEYED_CACHE[0][0] is keyed.alpha and _KEYED_CACHE[0][1] is keyed.key_alpha:
        return _KEYED_CACHE[0][2], _KEYED_CACHE[0][3]
    l1 = keyed.l1()
    inv = 1.0 / torch.where(l1 > 0, l1, torch.ones_like(l1))
    ka = keyed.key_alpha * inv
    al = (keyed.alpha * inv[..., None]).transpose(1, 2).contiguous() if bool((keyed.alpha != 0).any()) else None
    _KEYED_CACHE[:] = [(keyed.alpha, keyed.key_alpha, ka, al)]
    return ka, al


def keyed_conditions(keyed, b_small: torch.Tensor, codes: torch.Tensor) -> torch.Tensor:
    """``[P, R, K]`` conditions of the keyed genes (:class:`torchnav.policy.genes.KeyedGenes`):
    ``(alpha . b_small + key_alpha * k) / (||alpha||_1 + |key_alpha|)``, ``k = +1`` where
    ``codes [P, R] int64`` equals the gene's key, else ``-1``. ``b_small [P, R, ns]`` holds the
    :func:`keyed_columns` predicates (``ns`` may be 0). An empty slot (key -1) never matches."""
    ka, al = _keyed_factors(keyed)
    match = codes[:, :, None] == keyed.key[:, None, :]
    c = torch.where(match, ka[:, None, :], -ka[:, None, :])
    if al is not None:
        c = c + torch.bmm(b_small.to(al.dtype), al)
    return c


def _small_index(pset) -> torch.Tensor:
    names = keyed_columns(pset)
    return torch.tensor([pset.index(n) for n in names], dtype=torch.int64)


def dense_conditions(pset, pool: GenePool, obs, codes: torch.Tensor | None = None) -> torch.Tensor:
    """Reference: ``[P, R, G]`` conditions from the full predicate vector ``b = pset(obs) [B, n]``;
    with a keyed block (``codes [B]`` needed), ``[P, R, G + K]``."""
    P, G, n = pool.shape
    b = pset(obs)  # [B, n]
    B = b.shape[0]
    c = torch.einsum("prn,pgn->prg", b.view(P, B // P, n).to(pool.alpha.dtype), pool.alpha)
    c = c / _safe_l1(pool)[:, None, :]
    if pool.keyed is None:
        return c
    bs = b[:, _small_index(pset).to(b.device)].view(P, B // P, -1)
    return torch.cat([c, keyed_conditions(pool.keyed, bs, codes.view(P, B // P))], -1)


class Conditions:
    """Incremental conditions for one gene pool over ``R`` robots per pool.

    Usage per episode: ``cond.reset(state.memory)`` after :func:`torchnav.world.env.reset`, then each step
    ``c = cond(obs)`` and, after :func:`torchnav.world.env.step`, ``cond.update(seen)``. Rebuild (or
    :meth:`set_pool`) whenever the pool's alphas change.
    """

    def __init__(self, pset, pool: GenePool, R: int):
        self.pset = pset
        self.R = R
        self.H, self.W = int(pset.spec()["H"]), int(pset.spec()["W"])
        self.set_pool(pool)

    def set_pool(self, pool: GenePool) -> None:
        """Precompute the per-gene factors of ``pool`` (``[P, G]`` sums, transposed vision alphas)."""
        H, W = self.H, self.W
        P, G, n = pool.shape
        self.pool = pool
        self.inv_l1 = 1.0 / _safe_l1(pool)  # [P, G]
        sl = self.pset.slices
        dev = pool.device
        al = pool.alpha
        self.vis = al[:, :, sl["vision"]].transpose(1, 2).contiguous() if "vision" in sl else None  # [P, HW, G]
        xs = torch.arange(W, device=dev, dtype=al.dtype)
        ys = torch.arange(H, device=dev, dtype=al.dtype)
        # the T affine terms (p_x S0 - S1) / W, one per coordinate of the position and goal families:
        # each term's coordinate is column coord_cols[t] of [pos row, pos col, goal row, goal col] and
        # its size column size_cols[t] of (H_b, W_b); S0, S1 [P, T, G]
        coord_cols, size_cols, s0, s1 = [], [], [], []
        for k, fam in enumerate(("position", "goal")):
            if fam in sl:
                a = al[:, :, sl[fam]]
                ax, ay = a[..., :W], a[..., W:]
                coord_cols += [2 * k + 1, 2 * k]
                size_cols += [1, 0]
                s0 += [ax.sum(-1), ay.sum(-1)]
                s1 += [(ax * xs).sum(-1), (ay * ys).sum(-1)]
        self.affine = None
        if coord_cols:
            self.affine = (torch.tensor(coord_cols, device=dev), torch.tensor(size_cols, device=dev),
                           torch.stack(s0, 1), torch.stack(s1, 1))
        small = [name for name in sl if name not in FACTORED]
        self.small_names = small
        if small:
            idx = torch.cat([torch.arange(sl[s].start, sl[s].stop) for s in small]).to(dev)
            self.small_alpha = al[:, :, idx].transpose(1, 2).contiguous()  # [P, ns, G]
        else:
            self.small_alpha = None
        self.act_v = None

    def reset(self, memory: torch.Tensor) -> None:
        """Start an episode from the memory after the first observation, ``memory [B, H, W] int8``
        (its known cells: the first view, and the padding of a domain smaller than the batch)."""
        P, G, _ = self.pool.shape
        self.act_v = torch.zeros(P, self.R, G, device=self.pool.device, dtype=self.pool.alpha.dtype)
        if self.vis is None:
            return
        flat = memory.reshape(P, self.R, -1)
        nnz = int(torch.count_nonzero(flat))
        if nnz > flat.numel() // 16:  # much padding: one dense product is cheaper than a scatter
            self.act_v = torch.bmm(flat.to(self.vis.dtype), self.vis)
            return
        p, r, cell = torch.nonzero(flat, as_tuple=True)
        val = flat[p, r, cell].to(self.act_v.dtype)
        self.act_v.index_put_((p, r), self.vis[p, cell] * val[:, None], accumulate=True)

    def update(self, seen: Seen) -> None:
        """Add the vision terms of the cells ``seen`` revealed (memory 0 -> +1 or -1)."""
        if self.vis is None:
            return
        P, R = self.act_v.shape[:2]
        val = seen.new_occupied.to(self.act_v.dtype) - seen.new_free.to(self.act_v.dtype)  # [B, V]
        b, k = torch.nonzero(val, as_tuple=True)
        if len(b) == 0:
            return
        cell = seen.cells[b, k, 0] * self.W + seen.cells[b, k, 1]
        p, r = b // R, b % R
        contrib = self.vis[p, cell] * val[b, k][:, None]  # [M, G]
        self.act_v.index_put_((p, r), contrib, accumulate=True)

    def small_predicates(self, obs) -> torch.Tensor:
        """``[B, ns]`` the densely evaluated (non-factored) predicate families, in slice order."""
        fams = [self.pset.family(name)(obs) for name in self.small_names]
        return torch.cat(fams, dim=1)

    def __call__(self, obs, keyed=None, codes: torch.Tensor | None = None) -> torch.Tensor:
        """``[P, R, G]`` conditions at observation ``obs`` (equal to :func:`dense_conditions`); with a keyed
        block ``keyed`` (:class:`~torchnav.policy.genes.KeyedGenes`) and the robots' state ``codes [B]``,
        ``[P, R, G + K]`` (the dense genes, then the keyed ones)."""
        P, G, _ = self.pool.shape
        R = self.R
        total = self.act_v.clone() if self.act_v is not None else torch.zeros(P, R, G, device=self.pool.device)
        if self.affine is not None:  # all terms at once, added one by one (the order of a float sum)
            cols, size_cols, s0, s1 = self.affine
            coords = torch.cat([obs.pos, obs.goal], 1)[:, cols].to(total.dtype).view(P, R, -1, 1)  # [P, R, T, 1]
            sizes = obs.sizes().to(total.dtype)[:, size_cols].view(P, R, -1, 1)  # each robot's own (H_b, W_b)
            terms = (coords * s0[:, None] - s1[:, None]) / sizes  # [P, R, T, G]
            for k in range(terms.shape[2]):
                total += terms[:, :, k]
        bs = None
        if self.small_alpha is not None:
            bs = self.small_predicates(obs).to(total.dtype).view(P, R, -1)
            total += torch.bmm(bs, self.small_alpha)
        c = total * self.inv_l1[:, None, :]
        if keyed is None:
            return c
        if bs is None:
            bs = torch.zeros(P, R, 0, device=c.device, dtype=c.dtype)
        return torch.cat([c, keyed_conditions(keyed, bs, codes.view(P, R))], -1)
