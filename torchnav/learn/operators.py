"""The pure genetic operators on alpha rows (docs/model.md, section 6): Gaussian mutation and uniform
crossover. The draws are the caller's (:func:`torchnav.learn.genetic.evolve`, the accuracy rule's niche
GA), so tests and notebooks can pass hand-made noise. Tested in tests/learn/test_genetic.py.
"""

from __future__ import annotations

import torch


def mutate_alpha(alpha: torch.Tensor, noise: torch.Tensor, add: torch.Tensor) -> torch.Tensor:
    """Pure Gaussian mutation: ``alpha + noise * scale`` on the nonzero terms, plus the new terms ``add``.

    ``alpha, noise, add [k, n]``; ``scale`` is each row's mean nonzero ``|alpha|``. A row that would
    become all zero keeps its parent's alpha.
    """
    nz = alpha != 0
    scale = alpha.abs().sum(-1, keepdim=True) / nz.sum(-1, keepdim=True).clamp(min=1)
    child = torch.where(nz, alpha + noise * scale, alpha) + torch.where(nz, torch.zeros_like(add), add * scale)
    bad = child.abs().sum(-1) == 0
    return torch.where(bad[:, None], alpha, child)


def crossover_alpha(a: torch.Tensor, b: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Pure uniform crossover: ``where(mask, a, b)``; an all-zero child falls back to ``a``. ``[k, n]``."""
    child = torch.where(mask, a, b)
    bad = child.abs().sum(-1) == 0
    return torch.where(bad[:, None], a, child)



__all__ = ["crossover_alpha", "mutate_alpha"]
