"""Domain sets: where a run's maps come from (generated office floors or map files), and the common
grid size a batch of them is padded to.

:class:`DomainsConfig` is the ``[train_domains]`` / ``[heldout_domains]`` table of a run file;
:func:`load_sets` reads a run's two sets at once; :func:`common_shape` is the ``(H, W)`` a list of
domains is padded to (:func:`torchnav.world.env.make_world`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from torchnav.errors import ConfigError, check_fields, setting
from torchnav.world.maps import load_many
from torchnav.world.office import office


@dataclass(frozen=True)
class DomainsConfig:
    """Where a run's domains come from (a ``[train_domains]``, ``[heldout_domains]`` or ``[prior.domains]``
    table)."""

    n: int = setting(20, ge=0)
    """Number of generated office maps (ignored when ``paths`` is given); 0 = none."""
    seed: int = 0
    """Office generator seed."""
    start: int = setting(0, ge=0)
    """The first generated map: maps ``start .. start + n - 1`` of the seed's sequence (``n = 1, start = 3``
    is the fourth default map alone, as in a single-domain run)."""
    height: int = setting(100, ge=0)
    """Office map rows."""
    width: int = setting(100, ge=0)
    """Office map columns."""
    paths: tuple[str, ...] = ()
    """Map files or folders instead of generated maps."""

    def __post_init__(self):
        check_fields(self)

    def load(self):
        """The list of :class:`~torchnav.world.domain.Domain` this describes."""
        if self.paths:
            return load_many(list(self.paths))
        if self.n == 0:
            return []
        return office(n=self.n, seed=self.seed, height=self.height, width=self.width, start=self.start)


def common_shape(domains: Sequence, at_least: tuple[int, int] | None = None) -> tuple[int, int]:
    """``(H, W)``: the largest rows and columns among ``domains`` (and ``at_least``, if given)."""
    H = max([d.shape[0] for d in domains] + ([at_least[0]] if at_least else []))
    W = max([d.shape[1] for d in domains] + ([at_least[1]] if at_least else []))
    return int(H), int(W)


def sets_shape(train: DomainsConfig, heldout: DomainsConfig) -> tuple[int, int]:
    """The ``(H, W)`` :func:`load_sets` returns, without generating the office floors (map files are
    read: their size is in the file)."""
    if train.paths or heldout.paths:
        return load_sets(train, heldout)[2]
    sets = [d for d in (train, heldout) if d.n > 0]
    return max(d.height for d in sets), max(d.width for d in sets)


def load_sets(train: DomainsConfig, heldout: DomainsConfig) -> tuple[list, list, tuple[int, int]]:
    """A run's ``(training domains, held-out domains, (H, W))``; ``(H, W)`` is the common shape of
    both sets, so one predicate set serves the two. No training domain is an error."""
    train_d = train.load()
    if not train_d:
        raise ConfigError("train_domains", "no training domains (set n > 0 or paths)")
    held_d = heldout.load()
    return train_d, held_d, common_shape(train_d + held_d)
