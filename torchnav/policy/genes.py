"""The gene pool: a struct of tensors for ``P`` independent pools of ``G`` gene slots (docs/model.md, section 5).

A gene is a condition-action pair. The condition is ``c_g = (alpha_g . b) / ||alpha_g||_1`` over the
predicate vector ``b [n]``; the action is an index in ``0..2``. Slots are fixed (``alive`` masks the
used ones), so the genetic operators reuse slots and never reallocate in the hot loop.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path

import torch

from torchnav.world.headings import ACTIONS
from torchnav.errors import ConfigError
from torchnav.files import atomic_save, read_torch_file
from torchnav.policy.predicates import keyed_columns

POOL_FORMAT = "torchnav-genepool"


@dataclass(frozen=True)
class GenePool:
    """``P`` pools of ``G`` gene slots over ``n`` predicates.

    Attributes:
        alpha: ``[P, G, n] float32`` condition weights (a live gene has ``||alpha||_1 > 0``).
        action: ``[P, G] int64`` in ``0..2``.
        weight: ``[P, G] float32`` the gene's vote weight ``w > 0`` (what fusion reads; set by the
            learning rule from its statistics, :mod:`torchnav.learn.state`).
        alive: ``[P, G] bool`` slot in use.
        active: ``[P, G] bool`` gene is in the active zone (acts); alive but inactive genes incubate.
        spec: the predicate set's :meth:`~torchnav.policy.predicates.PredicateSet.spec` (checked on load).
        predict: optional ``[P, G, 1 + n] float32`` each gene's payoff prediction, a constant then one
            coefficient per predicate (the accuracy rule's, :mod:`torchnav.learn.rules.accuracy`; read by the
            ``"prediction"`` fusion rule); None = none.
        doubt: optional ``[P, G] float32`` how far each gene's prediction may be off, in steps (the accuracy
            rule's ``confidence`` times its error): the ``"prediction"`` fusion rule leaves the default
            action only for a saving beyond the doubts (:func:`~torchnav.policy.fusion.fuse_prediction`).
        keyed: optional :class:`KeyedGenes`, ``K`` more gene slots whose condition has one key term
            (covering genes and their diluters, :mod:`torchnav.learn.covering`); None = none. Wherever genes
            vote, take credit, age and die together, the keyed slots follow the ``G`` dense ones
            (``[P, G + K]``, see :func:`joint`).
    """

    alpha: torch.Tensor
    action: torch.Tensor
    weight: torch.Tensor
    alive: torch.Tensor
    active: torch.Tensor
    spec: dict
    keyed: "KeyedGenes | None" = None
    predict: torch.Tensor | None = None
    doubt: torch.Tensor | None = None

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.alpha.shape)

    @property
    def device(self) -> torch.device:
        return self.alpha.device

    @property
    def K(self) -> int:
        """Number of keyed slots (0 without a keyed block)."""
        return 0 if self.keyed is None else self.keyed.K

    def tensors(self) -> tuple[str, ...]:
        """The names of the pool's own tensors (``alpha``, ..., ``predict`` where it has one)."""
        return tuple(f.name for f in fields(self) if f.name not in ("spec", "keyed")
                     and getattr(self, f.name) is not None)

    def to(self, device) -> "GenePool":
        kw = {name: getattr(self, name).to(device) for name in self.tensors()}
        return replace(self, **kw, keyed=None if self.keyed is None else self.keyed.to(device))

    def l1(self) -> torch.Tensor:
        """``[P, G]`` ``||alpha_g||_1``."""
        return self.alpha.abs().sum(-1)

    def state_dict(self) -> dict:
        out = {name: getattr(self, name).detach().cpu().clone() for name in self.tensors()}
        out["spec"] = dict(self.spec)
        if self.keyed is not None:
            out["keyed"] = self.keyed.state_dict()
        return out


KEYED_TENSORS = ("key", "key_alpha", "alpha", "action", "weight", "alive", "active")


@dataclass(frozen=True)
class KeyedGenes:
    """``K`` keyed gene slots per pool: genes whose condition is

    ``c_g = (alpha_g . b_small + key_alpha_g * k_g) / (||alpha_g||_1 + |key_alpha_g|)``,

    ``k_g = +1`` if the robot's state code (:mod:`torchnav.policy.keys`) equals ``key_g``, else ``-1``, and
    ``b_small`` the predicate columns ``columns`` (the densely evaluated families: heading, naive, dead
    end, distance, obstacles, ...; never vision, position or goal). They are ordinary genes for the
    fusion rule and the learner; they are stored apart from :class:`GenePool`'s dense ``alpha
    [P, G, n]`` only because a dense row of ``n > 10,000`` zeros per covering gene would cost far more
    than the gene (a pool of 1,000 of them: 40 MB per pool, plus the vision factor and every checkpoint).

    Attributes (``[P, K]`` unless stated): ``key`` int64 (``-1`` = empty slot), ``key_alpha`` float32,
    ``alpha [P, K, ns]`` float32 over ``columns``, ``action`` int64, ``weight`` float32 (the vote
    weight), ``alive``, ``active`` bool; ``columns`` the ``ns`` predicate names. ``active`` is the zone of
    the *evaluated* (frozen) pool. What the covering learner keeps about each slot (tests, tabu) is its
    own record, :class:`torchnav.learn.covering.CoverLedger`; the learning statistics (ages, strengths)
    are :class:`torchnav.learn.state.GeneStats`.
    """

    key: torch.Tensor
    key_alpha: torch.Tensor
    alpha: torch.Tensor
    action: torch.Tensor
    weight: torch.Tensor
    alive: torch.Tensor
    active: torch.Tensor
    columns: tuple

    @property
    def K(self) -> int:
        return int(self.key.shape[1])

    def to(self, device) -> "KeyedGenes":
        return replace(self, **{k: getattr(self, k).to(device) for k in KEYED_TENSORS})

    def l1(self) -> torch.Tensor:
        """``[P, K]`` ``||alpha||_1 + |key_alpha|``."""
        return self.alpha.abs().sum(-1) + self.key_alpha.abs()

    def state_dict(self) -> dict:
        out = {k: getattr(self, k).detach().cpu().clone() for k in KEYED_TENSORS}
        return out | {"columns": list(self.columns)}


def empty_keyed(P: int, K: int, columns, device="cpu") -> KeyedGenes:
    """``P`` pools of ``K`` empty keyed slots over the predicate names ``columns``."""
    z = dict(device=device)
    return KeyedGenes(
        key=torch.full((P, K), -1, dtype=torch.int64, **z), key_alpha=torch.zeros(P, K, **z),
        alpha=torch.zeros(P, K, len(columns), **z), action=torch.zeros(P, K, dtype=torch.int64, **z),
        weight=torch.zeros(P, K, **z),
        alive=torch.zeros(P, K, dtype=torch.bool, **z), active=torch.zeros(P, K, dtype=torch.bool, **z),
        columns=tuple(columns),
    )


def keyed_from_state_dict(sd: dict, source: str = "pool") -> KeyedGenes:
    """Rebuild a keyed block from :meth:`KeyedGenes.state_dict` output (entries it does not know, such as
    the learner's bookkeeping in files of torchnav 0.1, are ignored)."""
    missing = [k for k in KEYED_TENSORS + ("columns",) if k not in sd]
    if missing:
        raise ConfigError(f"keyed.{missing[0]}", "missing from the saved pool", source=source)
    # torchnav 0.1 files: their keys must be of today's scheme, and diluters (role 1) no longer exist
    if sd.get("scheme", "origin+view") != "origin+view":
        raise ConfigError("keyed.scheme", f"is {sd['scheme']!r}; this torchnav's keys are 'origin+view' (train the pool again)",
                          source=source)
    if "role" in sd and bool((sd["role"][sd["alive"]] != 0).any()):
        raise ConfigError("keyed.role", "the pool has diluter genes, which this torchnav no longer has (train it again)",
                          source=source)
    kg = KeyedGenes(**{k: sd[k] for k in KEYED_TENSORS}, columns=tuple(sd["columns"]))
    P, K = kg.key.shape
    for k in KEYED_TENSORS:
        want = (P, K, len(kg.columns)) if k == "alpha" else (P, K)
        if tuple(getattr(kg, k).shape) != want:
            raise ConfigError(f"keyed.{k}", f"expected shape {want}, got {tuple(getattr(kg, k).shape)}", source=source)
    if bool((kg.alive & (kg.key < 0)).any()):
        raise ConfigError("keyed.key", "a live keyed gene has no key", source=source)
    return kg


def joint(pool: GenePool):
    """``(weight, action, alive, active)``, each ``[P, G + K]``: the dense genes then the keyed ones."""
    if pool.keyed is None:
        return pool.weight, pool.action, pool.alive, pool.active
    k = pool.keyed
    cat = lambda a, b: torch.cat([a, b.to(a.dtype)], 1)  # noqa: E731
    return cat(pool.weight, k.weight), cat(pool.action, k.action), cat(pool.alive, k.alive), cat(pool.active, k.active)


def set_pool_slice(dst: GenePool, p: int, src: GenePool) -> GenePool:
    """``dst`` with pool ``p`` (every tensor's row ``p``, keyed block included) copied from ``src``."""
    def put(a, b):
        out = a.clone()
        out[p] = b[p]
        return out

    if dst.tensors() != src.tensors():
        raise ConfigError("predict", "one pool has payoff predictions (or doubts) and the other none")
    kw = {name: put(getattr(dst, name), getattr(src, name)) for name in dst.tensors()}
    keyed = dst.keyed
    if dst.keyed is not None and src.keyed is not None:
        keyed = replace(dst.keyed, **{k: put(getattr(dst.keyed, k), getattr(src.keyed, k)) for k in KEYED_TENSORS})
    return replace(dst, **kw, keyed=keyed)


def empty_pool(P: int, G: int, spec: dict, device="cpu") -> GenePool:
    """``P`` pools with ``G`` empty slots for the predicate set described by ``spec`` (needs ``spec["n"]``)."""
    if P < 1:
        raise ConfigError("pools", f"need at least one pool, got {P}")
    if G < 1:
        raise ConfigError("capacity", f"need at least one gene slot, got {G}")
    n = int(spec["n"])
    z = dict(device=device)
    return GenePool(
        alpha=torch.zeros(P, G, n, **z),
        action=torch.zeros(P, G, dtype=torch.int64, **z),
        weight=torch.zeros(P, G, **z),
        alive=torch.zeros(P, G, dtype=torch.bool, **z),
        active=torch.zeros(P, G, dtype=torch.bool, **z),
        spec=dict(spec),
    )


def naive_alpha(names: list[str]) -> torch.Tensor:
    """``[3, n]`` the three naive genes' alphas: one-hot on ``naive[forward|left|right]``."""
    out = torch.zeros(3, len(names))
    for a, act in enumerate(ACTIONS):
        key = f"naive[{act}]"
        if key not in names:
            raise ConfigError("predicates", f"the predicate set has no {key!r}; naive genes need the 'naive' family")
        out[a, names.index(key)] = 1.0
    return out


#: the seed slots: the three naive genes ``naive[a] -> a`` and, in pools seeded with the learned
#: planner, its three genes ``prior[a] -> a`` (forward, left, right in that order)
NAIVE_SLOTS = range(0, 3)
PRIOR_SLOTS = range(3, 6)


def seed_slots(G: int, naive, prior, device="cpu") -> torch.Tensor:
    """``[P, G] bool`` the slots of the seed genes: :data:`NAIVE_SLOTS` of the pools with ``naive [P]``
    true, :data:`PRIOR_SLOTS` of those with ``prior [P]`` true."""
    P = len(naive)
    m = torch.zeros(P, G, dtype=torch.bool, device=device)
    m[:, NAIVE_SLOTS.start : NAIVE_SLOTS.stop] = torch.tensor(list(naive), dtype=torch.bool, device=device)[:, None]
    if any(prior):
        m[:, PRIOR_SLOTS.start : PRIOR_SLOTS.stop] = torch.tensor(list(prior), dtype=torch.bool, device=device)[:, None]
    return m


def _put_seeds(pool: GenePool, rows: torch.Tensor, slots: range, columns: list[int], weight: float) -> GenePool:
    """``pool`` with gene ``slots[a]`` of the pools ``rows [P] bool`` set to ``alpha`` one-hot on
    ``columns[a]``, action ``a``, ``weight``, alive and active."""
    n = pool.shape[2]
    alpha, action, w = pool.alpha.clone(), pool.action.clone(), pool.weight.clone()
    alive, active = pool.alive.clone(), pool.active.clone()
    for a, (g, col) in enumerate(zip(slots, columns)):
        row = torch.zeros(n, device=pool.device)
        row[col] = 1.0
        alpha[rows, g] = row
        action[rows, g] = a
        w[rows, g] = weight
        alive[rows, g] = True
        active[rows, g] = True
    return replace(pool, alpha=alpha, action=action, weight=w, alive=alive, active=active)


def seed_naive(pool: GenePool, names: list[str], weight: float = 1.0) -> GenePool:
    """Put the 3 naive genes in :data:`NAIVE_SLOTS` of every pool (alive, active): the policy is then pi_0."""
    if pool.shape[1] < NAIVE_SLOTS.stop:
        raise ConfigError("capacity", f"need at least 3 slots for the naive genes, got {pool.shape[1]}")
    cols = [int(torch.nonzero(row)[0]) for row in naive_alpha(names)]
    return _put_seeds(pool, torch.ones(pool.shape[0], dtype=torch.bool, device=pool.device), NAIVE_SLOTS, cols, weight)


def seed_prior(pool: GenePool, names: list[str], pools: list[bool], weight: float = 1.0) -> GenePool:
    """Put the 3 learned-planner genes ``prior[a] -> a`` (``alpha`` = 1 on ``prior[a]``; alive, active)
    in :data:`PRIOR_SLOTS` of the pools flagged in ``pools [P]``. Their conditions are exactly 1 on
    ``pi_L``'s action, so under vote they win every disagreement with margin-carrying naive seeds."""
    if pool.shape[1] < PRIOR_SLOTS.stop:
        raise ConfigError("capacity", f"need at least 6 slots for the naive and learned-planner genes, got {pool.shape[1]}")
    try:
        cols = [names.index(f"prior[{a}]") for a in ACTIONS]
    except ValueError:
        raise ConfigError("pools.seed_prior", "the predicate set has no prior family (prior[forward] ...)") from None
    return _put_seeds(pool, torch.tensor(pools, dtype=torch.bool, device=pool.device), PRIOR_SLOTS, cols, weight)


def prior_pool(pset, G: int = 6, device="cpu") -> GenePool:
    """One pool of ``G`` slots holding only the 3 learned-planner genes (slots 3..5): under either fusion
    rule it takes ``pi_L``'s action, so it runs the learned planner alone as a gene pool (beside other
    pools, in one batch: ``torchnav eval`` does)."""
    return seed_prior(empty_pool(1, G, pset.spec(), device), pset.names, [True])


def cat_pools(pools: list[GenePool]) -> GenePool:
    """The pools one after another (``[P1 + P2 + ..., ...]``); their slots and predicate sets must
    match, and none may have a keyed block."""
    first = pools[0]
    if any(p.keyed is not None for p in pools):
        raise ConfigError("pools", "cannot concatenate pools with keyed (covering) genes")
    if any(p.shape[1:] != first.shape[1:] or p.spec != first.spec for p in pools):
        raise ConfigError("pools", "the pools to concatenate need the same slots and predicate set")
    if any(p.tensors() != first.tensors() for p in pools):
        raise ConfigError("pools", "cannot concatenate pools with and without payoff predictions (or doubts)")
    kw = {name: torch.cat([getattr(p, name) for p in pools]) for name in first.tensors()}
    return replace(first, **kw)


def naive_pool(pset, P: int = 1, G: int = 3, device="cpu") -> GenePool:
    """The built-in pool ``naive``: only the 3 naive genes, for predicate set ``pset``."""
    return seed_naive(empty_pool(P, G, pset.spec(), device), pset.names)


def sample_alpha(generator: torch.Generator, k: int, n: int, n_terms: int = 3, allowed: torch.Tensor | None = None, device="cpu") -> torch.Tensor:
    """``[k, n]`` random sparse alphas: ``n_terms`` distinct predicates each, standard normal weights.

    ``allowed [n] bool`` restricts which predicates may be drawn. Never returns an all-zero row.
    """
    if n_terms < 1:
        raise ConfigError("n_terms", f"must be >= 1, got {n_terms}")
    pool_idx = torch.arange(n) if allowed is None else torch.nonzero(allowed.cpu()).flatten()
    m = len(pool_idx)
    t = min(n_terms, m)
    # distinct indices per row: the top-t of uniform keys
    keys = torch.rand(k, m, generator=generator)
    idx = pool_idx[keys.topk(t, dim=1).indices]  # [k, t]
    vals = torch.randn(k, t, generator=generator)
    vals = torch.where(vals == 0, torch.ones_like(vals), vals)
    out = torch.zeros(k, n)
    out.scatter_(1, idx, vals)
    return out.to(device)


def check_pool(pool: GenePool, n: int | None = None) -> None:
    """Raise :class:`ConfigError` naming the field unless every live gene is well formed."""
    P, G, nn = pool.shape
    if n is not None and nn != n:
        raise ConfigError("alpha", f"pool has n = {nn} predicates, the predicate set has {n}")
    for name in ("action", "weight", "alive", "active"):
        t = getattr(pool, name)
        if tuple(t.shape) != (P, G):
            raise ConfigError(name, f"expected shape {(P, G)}, got {tuple(t.shape)}")
    alive = pool.alive
    if not bool(torch.isfinite(pool.alpha[alive]).all()):
        raise ConfigError("alpha", "NaN or infinite entries in a live gene")
    if not bool(torch.isfinite(pool.weight[alive]).all()):
        raise ConfigError("weight", "NaN or infinite weight in a live gene")
    if bool((pool.l1()[alive] == 0).any()):
        raise ConfigError("alpha", "a live gene has ||alpha||_1 = 0 (its condition is undefined)")
    a = pool.action[alive]
    if bool(((a < 0) | (a > 2)).any()):
        raise ConfigError("action", "action indices must be 0 (forward), 1 (left) or 2 (right)")
    if bool((pool.active & ~pool.alive).any()):
        raise ConfigError("active", "an active slot is not alive")
    if pool.predict is not None:
        if tuple(pool.predict.shape) != (P, G, 1 + nn):
            raise ConfigError("predict", f"expected shape {(P, G, 1 + nn)} (a constant and one coefficient per "
                              f"predicate), got {tuple(pool.predict.shape)}")
        if not bool(torch.isfinite(pool.predict[alive]).all()):
            raise ConfigError("predict", "NaN or infinite prediction in a live gene")
    if pool.doubt is not None:
        if pool.predict is None or tuple(pool.doubt.shape) != (P, G):
            raise ConfigError("doubt", f"expected shape {(P, G)} beside payoff predictions, got {tuple(pool.doubt.shape)}")
        if not bool(torch.isfinite(pool.doubt[alive]).all()) or bool((pool.doubt[alive] < 0).any()):
            raise ConfigError("doubt", "a live gene's doubt must be a finite number >= 0")


def pool_from_state_dict(sd: dict, source: str = "pool") -> GenePool:
    """Rebuild a pool from :meth:`GenePool.state_dict` output, checking it (errors name ``source``).
    A pool saved without a keyed block (older files) gets none."""
    missing = [f.name for f in fields(GenePool) if f.name not in ("keyed", "predict", "doubt") and f.name not in sd]
    if missing:
        raise ConfigError(missing[0], "missing from the saved pool", source=source)
    keyed = keyed_from_state_dict(sd["keyed"], source) if sd.get("keyed") is not None else None
    pool = GenePool(**{f.name: sd[f.name] for f in fields(GenePool) if f.name not in ("keyed", "predict", "doubt")},
                    keyed=keyed, predict=sd.get("predict"), doubt=sd.get("doubt"))
    try:
        check_pool(pool)
    except ConfigError as e:
        raise ConfigError(e.field, str(e).split(": ", 1)[-1], source=source) from None
    return pool


def check_spec(pool: GenePool, pset, source: str = "pool") -> None:
    """The pool was made for this predicate set (same preset, grid size, radius and names)."""
    want, got = pset.spec(), pool.spec
    for key in sorted(set(want) | set(got)):
        if want.get(key) != got.get(key):
            raise ConfigError(
                f"spec.{key}", f"the pool was made for {key} = {got.get(key)!r}, the predicate set has {want.get(key)!r}", source=source
            )


def save_pool(pool: GenePool, path) -> Path:
    """Write a pool file (atomically)."""
    return atomic_save({"format": POOL_FORMAT, "version": 1, "pool": pool.state_dict()}, path)


def load_pool(path, pset=None, device="cpu") -> GenePool:
    """Read a pool file; with ``pset``, also check it was made for that predicate set."""
    obj = read_torch_file(path, "pool", POOL_FORMAT)
    pool = pool_from_state_dict(obj["pool"], source=str(path))
    if pset is not None:
        check_spec(pool, pset, source=str(path))
    return pool.to(device)


def transfer_pool(pool: GenePool, names_from: list[str], pset_to) -> GenePool:
    """Re-express ``pool`` over another predicate set by predicate *name* (e.g. a pool trained on
    100 x 100 maps, evaluated on a 193 x 193 map): coefficients of predicates present in both sets are
    kept (``vision[12,40]``, ``naive[forward]``, ...), the others dropped. A gene left with
    ``||alpha||_1 = 0`` dies. Returns a pool whose ``spec`` is ``pset_to.spec()``.
    """
    P, G, n = pool.shape
    if n != len(names_from):
        raise ConfigError("names_from", f"pool has n = {n}, got {len(names_from)} names")
    index_to = {name: i for i, name in enumerate(pset_to.names)}
    src = [j for j, name in enumerate(names_from) if name in index_to]
    dst = [index_to[names_from[j]] for j in src]
    alpha = torch.zeros(P, G, pset_to.n, device=pool.device, dtype=pool.alpha.dtype)
    alpha[:, :, dst] = pool.alpha[:, :, src]
    alive = pool.alive & (alpha.abs().sum(-1) > 0)
    predict = None
    if pool.predict is not None:  # the constant, then the coefficients of the predicates kept
        predict = torch.zeros(P, G, 1 + pset_to.n, device=pool.device, dtype=pool.predict.dtype)
        predict[..., 0] = pool.predict[..., 0]
        predict[:, :, [1 + i for i in dst]] = pool.predict[:, :, [1 + j for j in src]]
    keyed = pool.keyed
    if keyed is not None:
        cols = keyed_columns(pset_to)
        if tuple(cols) != tuple(keyed.columns):
            at = {name: i for i, name in enumerate(keyed.columns)}
            ka = torch.zeros(P, keyed.K, len(cols), device=pool.device, dtype=keyed.alpha.dtype)
            for j, name in enumerate(cols):
                if name in at:
                    ka[:, :, j] = keyed.alpha[:, :, at[name]]
            keyed = replace(keyed, alpha=ka, columns=tuple(cols))
    return replace(pool, alpha=alpha, alive=alive, active=pool.active & alive, spec=pset_to.spec(), keyed=keyed,
                   predict=predict)


def describe(pool: GenePool, names: list[str], k: int = 10, p: int = 0, terms: int = 4,
             age: torch.Tensor | None = None, stats=None) -> str:
    """The top ``k`` live genes of pool ``p`` by weight, one line each::

        IF 0.62 naive[forward] + 0.21 obstacle[ahead] - 0.17 vision[3,4] THEN forward   (w = 3.41, age 1,200, active)

    ``age [P, G]`` (optional): the genes' ages (a learner's statistics,
    :class:`torchnav.learn.state.GeneStats`), printed where given. A pool with payoff predictions (the
    accuracy rule's, ``pool.predict``) given its ``stats`` (:class:`~torchnav.learn.state.GeneStats`) is
    ordered by fitness x numerosity, and each rule says what it predicts::

        IF 0.50 naive[left] - 0.50 prior.plan[cautious=3][right] THEN right   predicts 0.2 + 0.2 naive[left]
            - 0.2 prior.plan[cautious=3][right] steps against pi_L's action (error 0.63, fitness 0.543,
            numerosity 1, experience 8, active)
    Coefficients are ``alpha / ||alpha||_1`` (they sum to 1 in absolute value), largest ``|alpha|``
    first; at most ``terms`` are printed and the rest are counted.
    """
    alive = pool.alive[p]
    idx = torch.nonzero(alive).flatten()
    if len(idx) == 0:
        return "(no live genes)"
    accurate = stats is not None and pool.predict is not None
    w = (stats.fitness[p, idx] * stats.numerosity[p, idx]) if accurate else pool.weight[p, idx]
    order = idx[torch.argsort(w, descending=True, stable=True)][:k]
    lines = []
    for g in order.tolist():
        a = pool.alpha[p, g]
        norm = a.abs().sum()
        nz = torch.nonzero(a).flatten()
        nz = nz[torch.argsort(a[nz].abs(), descending=True, stable=True)]
        parts = []
        for j, i in enumerate(nz[:terms].tolist()):
            v = float(a[i] / norm)
            sign = ("-" if v < 0 else "") if j == 0 else (" - " if v < 0 else " + ")
            parts.append(f"{sign}{abs(v):.2f} {names[i]}")
        more = len(nz) - terms
        cond = "".join(parts) + (f" + ... ({more} more)" if more > 0 else "")
        zone = "active" if bool(pool.active[p, g]) else "incubating"
        if accurate:
            lines.append(f"IF {cond} THEN {ACTIONS[int(pool.action[p, g])]}   predicts {_prediction(pool.predict[p, g], names)} "
                         f"steps against pi_L's action (error {float(stats.error[p, g]):.2f}, fitness "
                         f"{float(stats.fitness[p, g]):.3f}, numerosity {int(stats.numerosity[p, g])}, experience "
                         f"{int(stats.experience[p, g]):,}, {zone})")
            continue
        aged = "" if age is None else f"age {int(age[p, g]):,}, "
        lines.append(f"IF {cond} THEN {ACTIONS[int(pool.action[p, g])]}   (w = {float(pool.weight[p, g]):.2f}, {aged}{zone})")
    if pool.keyed is not None:
        kg = pool.keyed
        cov = kg.alive[p]
        if bool(cov.any()):
            acts = ", ".join(f"{ACTIONS[a]} {int(((kg.action[p] == a) & cov).sum())}" for a in range(3))
            lines.append(f"+ {int(cov.sum())} keyed covering genes ({acts}; w {float(kg.weight[p][cov].min()):.2f}"
                         f"..{float(kg.weight[p][cov].max()):.2f})")
    return "\n".join(lines)


def _prediction(predict: torch.Tensor, names: list[str], terms: int = 2) -> str:
    """A gene's prediction ``predict [1 + n]`` in words: the constant, then its ``terms`` largest coefficients."""
    nz = torch.nonzero(predict[1:]).flatten()
    nz = nz[torch.argsort(predict[1:][nz].abs(), descending=True, stable=True)]
    out = f"{float(predict[0]):.1f}"
    for i in nz[:terms].tolist():
        v = float(predict[1 + i])
        out += f" {'-' if v < 0 else '+'} {abs(v):.1f} {names[i]}"
    return out + (" + ..." if len(nz) > terms else "")


__all__ = [
    "GenePool", "KeyedGenes", "NAIVE_SLOTS", "PRIOR_SLOTS", "cat_pools", "check_pool", "check_spec", "describe",
    "empty_keyed", "empty_pool", "joint", "keyed_from_state_dict", "load_pool", "naive_alpha", "naive_pool",
    "pool_from_state_dict", "prior_pool", "sample_alpha", "save_pool", "seed_naive", "seed_prior", "seed_slots", "set_pool_slice",
    "transfer_pool",
]
