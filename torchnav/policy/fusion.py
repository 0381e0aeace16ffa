"""Fusion rules: gene activations to actions, batched over pools and robots (docs/model.md, section 5).

Shapes: conditions ``c [P, R, G]`` (pool ``p``'s ``R`` robots, ``G`` gene slots), gene tensors
``[P, G]``. Every rule returns the actions ``[P, R] int64`` and what credit assignment needs.
``"max"`` (pi_1) and ``"vote"`` (pi_2) read the conditions and vote weights; ``"prediction"`` (the
accuracy rule's prediction array) also reads each gene's predicted payoff ``prediction [P, R, G]`` and
the action ties go to, ``default [P, R]`` (:data:`NEEDS`).
"""

from __future__ import annotations

import torch

from torchnav.errors import ConfigError

A = 3


def fuse_max(c: torch.Tensor, weight: torch.Tensor, action: torch.Tensor, active: torch.Tensor):
    """``pi_1``: the action of ``argmax_g w_g c_g`` over active genes.

    Ties go to the lowest gene slot; a robot whose pool has no active gene goes forward.
    Returns ``(actions [P, R] int64, responsible [P, R] int64)`` with ``responsible = -1`` when no
    gene acted.
    """
    score = weight[:, None, :] * c  # [P, R, G]
    score = torch.where(active[:, None, :], score, torch.tensor(float("-inf"), device=c.device))
    best = score.argmax(dim=-1)  # first maximum
    any_active = active.any(dim=-1)[:, None].expand_as(best)
    act = torch.gather(action[:, None, :].expand_as(score), 2, best[..., None])[..., 0]
    actions = torch.where(any_active, act, torch.zeros_like(act))
    responsible = torch.where(any_active, best, torch.full_like(best, -1))
    return actions, responsible


def vote_scores(c: torch.Tensor, weight: torch.Tensor, action: torch.Tensor, active: torch.Tensor):
    """``pi_2`` scores ``[P, R, A]``: per action, the ``w``-weighted mean of ``c_g`` over active genes with
    that action and ``c_g > 0``; ``-inf`` where no such gene votes. Also returns the vote mask ``[P, R, A]``."""
    onehot = torch.nn.functional.one_hot(action, A).to(c.dtype) * active[..., None].to(c.dtype)  # [P, G, A]
    pos = (c > 0).to(c.dtype)
    wpos = weight[:, None, :] * pos  # [P, R, G]
    num = torch.einsum("prg,pga->pra", wpos * c, onehot)
    den = torch.einsum("prg,pga->pra", wpos, onehot)
    has = den > 0
    score = torch.where(has, num / torch.where(has, den, torch.ones_like(den)), torch.tensor(float("-inf"), device=c.device))
    return score, has


def fuse_vote(c: torch.Tensor, weight: torch.Tensor, action: torch.Tensor, active: torch.Tensor):
    """``pi_2``: argmax over actions of the weighted mean positive vote. Ties go to the lowest action;
    with no positive vote at all, forward. Returns ``(actions [P, R] int64, scores [P, R, A])``."""
    score, has = vote_scores(c, weight, action, active)
    actions = score.argmax(dim=-1)  # first maximum = lowest action
    actions = torch.where(has.any(dim=-1), actions, torch.zeros_like(actions))
    return actions, score


def prediction_array(c: torch.Tensor, weight: torch.Tensor, action: torch.Tensor, active: torch.Tensor,
                     prediction: torch.Tensor) -> torch.Tensor:
    """XCS's prediction array ``[P, R, A]``: per action, the mean predicted payoff of the active genes of
    that action that match (``c > 0``), each weighted by its match degree ``c`` times its ``weight``
    (the accuracy rule's fitness); ``+inf`` where no such gene (or only weight 0) matches."""
    onehot = torch.nn.functional.one_hot(action, A).to(c.dtype) * active[..., None].to(c.dtype)  # [P, G, A]
    w = c.clamp(min=0) * weight[:, None, :]  # [P, R, G]
    num = torch.einsum("prg,pga->pra", w * prediction, onehot)
    den = torch.einsum("prg,pga->pra", w, onehot)
    has = den > 0
    return torch.where(has, num / torch.where(has, den, torch.ones_like(den)), torch.tensor(float("inf"), device=c.device))


def fuse_prediction(c: torch.Tensor, weight: torch.Tensor, action: torch.Tensor, active: torch.Tensor,
                    prediction: torch.Tensor, default: torch.Tensor, doubt: torch.Tensor | None = None):
    """The prediction array's best action: the lowest predicted payoff (payoffs are costs), ties to the
    ``default [P, R]`` action (then to the lowest action); where no gene matches at all, the default.
    ``prediction [P, R, G]`` each gene's prediction at the robot's state. The rollout's default is the
    learned planner's action where the predicate set has it (the accuracy rule's payoffs are measured
    beside it: a tie is no evidence against it), else pi_0's. ``doubt [P, G]`` (optional, >= 0): each
    gene's doubt, averaged per action as the array is (:func:`prediction_array`); another action then
    counts its value plus its doubt, the default its value minus its own (a saving must exceed both).
    Returns ``(actions [P, R], array [P, R, A])`` (the array with the doubts applied)."""
    pa = prediction_array(c, weight, action, active, prediction)
    if doubt is not None:
        da = prediction_array(c, weight, action, active, doubt[:, None, :].expand_as(prediction))
        da = torch.where(torch.isinf(da), torch.zeros_like(da), da)
        own = torch.nn.functional.one_hot(default.to(pa.device), A).to(torch.bool)
        pa = torch.where(own, pa - da, pa + da)
    best = pa.min(-1, keepdim=True).values
    tied = pa == best
    default = default.to(pa.device)
    actions = torch.where(tied.gather(2, default[..., None])[..., 0], default, tied.to(torch.int8).argmax(-1))
    actions = torch.where(torch.isinf(best[..., 0]), default, actions)
    return actions, pa


FUSIONS = {"max": fuse_max, "vote": fuse_vote, "prediction": fuse_prediction}

#: what a fusion rule reads beyond ``(c, weight, action, active)``, and what it may read
NEEDS = {"max": (), "vote": (), "prediction": ("prediction", "default")}
OPTIONAL = {"max": (), "vote": (), "prediction": ("doubt",)}


def fuse(name: str, c, weight, action, active, **extra):
    """Dispatch by name: ``"max"`` (pi_1), ``"vote"`` (pi_2) or ``"prediction"`` (``extra`` gives its
    ``prediction`` and ``default``). Returns ``(actions [P, R], info)``."""
    if name not in FUSIONS:
        raise ConfigError("fusion", f"must be one of {sorted(FUSIONS)}, got {name!r}")
    missing = [k for k in NEEDS[name] if extra.get(k) is None]
    if missing:
        raise ConfigError("fusion", f"{name!r} needs {', '.join(missing)} (a pool with payoff predictions)")
    return FUSIONS[name](c, weight, action, active, **{k: extra[k] for k in NEEDS[name] + OPTIONAL[name]
                                                          if extra.get(k) is not None})
