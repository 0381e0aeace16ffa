"""What the learner knows about its genes, beside the pool that the policy reads.

:class:`~torchnav.policy.genes.GenePool` holds what a policy needs to act (alpha, action, alive,
active and the vote weight fusion uses). Everything a learning rule keeps about a gene to decide how
it votes, whether it breeds and when it dies is a learning statistic, and lives here, slot for slot
beside the pool: :class:`GeneStats`. :class:`LearnerState` bundles a pool with its statistics and the
covering learner's :class:`~torchnav.learn.covering.CoverLedger`; the phases of
:mod:`torchnav.learn.episode` take and return it.

Slots are joint, as everywhere genes vote and learn together: the ``G`` dense slots, then the ``K``
keyed ones (``S = G + K``; :func:`torchnav.policy.genes.joint`). Tested in tests/learn/test_rules.py.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch

from torchnav.errors import ConfigError
from torchnav.policy.genes import GenePool, joint

#: the statistics' names and dtypes, in order (one ``[P, S]`` tensor each)
STAT_DTYPES = {
    "strength": torch.float32,
    "age": torch.int64,
    "prediction": torch.float32,
    "error": torch.float32,
    "fitness": torch.float32,
    "experience": torch.int64,
    "numerosity": torch.int64,
    "niche": torch.float32,
    "last_ga": torch.int64,
}

#: statistics added after format version 3's first files: a file without them gets their newborn values
LATER_STATS = ("niche", "last_ga")


@dataclass(frozen=True)
class GeneStats:
    """Per-gene learning statistics of ``P`` pools of ``S = G + K`` slots (all ``[P, S]``, dense slots
    first). Each rule uses the ones it needs and leaves the others at their newborn values.

    Attributes:
        strength: ``float32`` the strength rule's weight (the paper's ``w``; the vote weight under it).
        age: ``int64`` learning steps lived (a step counts where the pool had a running robot).
        prediction: ``float32`` a payoff prediction (accuracy-based rules).
        error: ``float32`` the prediction's mean absolute error.
        fitness: ``float32`` a fitness (for example the prediction's relative accuracy).
        experience: ``int64`` updates received.
        numerosity: ``int64`` how many identical genes the slot stands for (1 where a rule does not merge).
        niche: ``float32`` an estimate of the size (in copies) of the action sets the gene takes part in.
        last_ga: ``int64`` the sample clock at the last genetic algorithm in an action set of the gene.
        G: the number of dense slots (the keyed ones follow).
    """

    strength: torch.Tensor
    age: torch.Tensor
    prediction: torch.Tensor
    error: torch.Tensor
    fitness: torch.Tensor
    experience: torch.Tensor
    numerosity: torch.Tensor
    niche: torch.Tensor
    last_ga: torch.Tensor
    G: int

    # ------------------------------------------------------------------------------------------ make
    @classmethod
    def empty(cls, P: int, G: int, K: int = 0, device="cpu") -> "GeneStats":
        """Newborn statistics everywhere (:meth:`born`'s values, strength 0)."""
        z = {name: torch.zeros(P, G + K, dtype=dt, device=device) for name, dt in STAT_DTYPES.items()}
        z["numerosity"] += 1
        return cls(**z, G=G)

    @classmethod
    def of_pool(cls, pool: GenePool, age: torch.Tensor | int = 0) -> "GeneStats":
        """Statistics for ``pool``: strength = its vote weight, ``age`` (``[P, S]`` or one number) on the
        live slots, newborn elsewhere (a pool read from a file, or made by hand)."""
        weight, _, alive, _ = joint(pool)
        P, S = weight.shape
        st = cls.empty(P, pool.shape[1], pool.K, pool.device)
        age = torch.as_tensor(age, dtype=torch.int64, device=pool.device).expand(P, S)
        return replace(st, strength=weight.float().clone(), age=torch.where(alive, age, 0))

    # ----------------------------------------------------------------------------------- properties
    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.strength.shape)

    @property
    def K(self) -> int:
        return self.shape[1] - self.G

    @property
    def device(self) -> torch.device:
        return self.strength.device

    def dense(self, name: str) -> torch.Tensor:
        """``[P, G]`` statistic ``name`` of the dense slots (a view)."""
        return getattr(self, name)[:, : self.G]

    def keyed(self, name: str) -> torch.Tensor:
        """``[P, K]`` statistic ``name`` of the keyed slots (a view)."""
        return getattr(self, name)[:, self.G :]

    # ------------------------------------------------------------------------------------- changes
    def born(self, slots: torch.Tensor, strength: float | torch.Tensor) -> "GeneStats":
        """New genes in ``slots [P, S] bool``: the given ``strength``, age 0, prediction, error, fitness,
        experience, action-set size and GA time 0, numerosity 1."""
        out = {}
        for name in STAT_DTYPES:
            t = getattr(self, name)
            new = torch.as_tensor(strength if name == "strength" else (1 if name == "numerosity" else 0),
                                  dtype=t.dtype, device=t.device)
            out[name] = torch.where(slots.to(t.device), new, t)
        return replace(self, **out)

    def with_keyed(self, **parts: torch.Tensor) -> "GeneStats":
        """Statistics whose keyed slots of the named fields are ``parts[name] [P, K]``."""
        return replace(self, **{k: torch.cat([self.dense(k), v.to(getattr(self, k).dtype)], 1) for k, v in parts.items()})

    def set_pool_slice(self, p: int, src: "GeneStats") -> "GeneStats":
        """These statistics with pool ``p``'s row copied from ``src``."""
        def put(a, b):
            out = a.clone()
            out[p] = b[p]
            return out
        return replace(self, **{name: put(getattr(self, name), getattr(src, name)) for name in STAT_DTYPES})

    # ----------------------------------------------------------------------------------------- files
    def to(self, device) -> "GeneStats":
        return replace(self, **{name: getattr(self, name).to(device) for name in STAT_DTYPES})

    def state_dict(self) -> dict:
        return {name: getattr(self, name).detach().cpu().clone() for name in STAT_DTYPES} | {"G": self.G}

    @classmethod
    def from_state_dict(cls, sd: dict, pool: GenePool, source: str = "checkpoint") -> "GeneStats":
        """Rebuild the statistics of ``pool`` (their shape is checked against the pool's)."""
        want = (pool.shape[0], pool.shape[1] + pool.K)
        sd = dict(sd)
        for name in LATER_STATS:  # a file from before these statistics: their newborn values
            if name not in sd and "strength" in sd:
                sd[name] = torch.zeros(tuple(sd["strength"].shape), dtype=STAT_DTYPES[name])
        for name in list(STAT_DTYPES) + ["G"]:
            if name not in sd:
                raise ConfigError(f"gene_stats.{name}", "missing from the checkpoint", source=source)
        if int(sd["G"]) != pool.shape[1]:
            raise ConfigError("gene_stats.G", f"is {sd['G']}, the pool has {pool.shape[1]} dense slots", source=source)
        for name, dt in STAT_DTYPES.items():
            if tuple(sd[name].shape) != want:
                raise ConfigError(f"gene_stats.{name}", f"expected shape {want} (the pool's), got {tuple(sd[name].shape)}",
                                  source=source)
        return cls(**{name: sd[name].to(dt) for name, dt in STAT_DTYPES.items()}, G=int(sd["G"])).to(pool.device)


@dataclass(frozen=True)
class LearnerState:
    """What a learning step changes: the ``pool`` (policy), its ``stats`` (:class:`GeneStats`) and the
    covering learner's ``ledger`` (:class:`~torchnav.learn.covering.CoverLedger`, or None without keyed
    genes)."""

    pool: GenePool
    stats: GeneStats
    ledger: object | None = None

    def replace(self, **kw) -> "LearnerState":
        return replace(self, **kw)

    def to(self, device) -> "LearnerState":
        return LearnerState(self.pool.to(device), self.stats.to(device),
                            None if self.ledger is None else self.ledger.to(device))


def upgrade_checkpoint_v2(ck: dict) -> dict:
    """A checkpoint of format version 2 (ages in the pool, no statistics) as version 3: the strength
    rule's statistics rebuilt from its pools (strength = weight, age = the pool's ages)."""
    def stats(sd):
        if sd is None:
            return None
        keyed = sd.get("keyed")
        cat = lambda name: sd[name] if keyed is None else torch.cat([sd[name], keyed[name].to(sd[name].dtype)], 1)  # noqa: E731
        weight, age = cat("weight").float(), cat("age").to(torch.int64)
        P, S = weight.shape
        z = {name: torch.zeros(P, S, dtype=dt) for name, dt in STAT_DTYPES.items()}
        return z | {"strength": weight, "age": age, "numerosity": z["numerosity"] + 1, "G": int(sd["weight"].shape[1])}

    return dict(ck, version=3, gene_stats=stats(ck["pool"]), best_stats=stats(ck.get("best_pool")))


__all__ = ["GeneStats", "LATER_STATS", "LearnerState", "STAT_DTYPES", "upgrade_checkpoint_v2"]
