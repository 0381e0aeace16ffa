"""The occupancy prior measured as a model, on floors it never trained on (docs/model.md, section 4b).

A prior is scored on *quality snapshots*: memories of robots driven by ``pi_0`` (not by the prior's
own planner, so that two priors are scored on the same cells) on floors outside its training set, one
every ``every`` steps of each episode (default 20: 3,098 memories on 200 office floors;
:func:`quality_snapshots`). Each cell such a memory holds unknown inside its domain is one prediction
``q`` of a label ``y`` (1 occupied in the true map).
:func:`prior_quality` returns, over all of them (:class:`PriorQuality`):

- the Brier score ``mean (q - y)^2`` and its skill ``1 - Brier / Brier_base`` over the base rate (the
  constant ``ybar``, the evaluated cells' own occupied share: ``Brier_base = ybar (1 - ybar)``);
- the cross-entropy ``-mean(y log q + (1 - y) log(1 - q))`` (``q`` clipped to ``[1e-6, 1 - 1e-6]``);
- the AUC, the probability that an occupied cell gets a higher ``q`` than a free one (ties count half;
  ``q`` rounded to :data:`AUC_BINS` levels);
- the reliability curve: ``q`` cut into equal bins, each bin's cell count, mean ``q`` and occupied share;
- the same scores by *distance*: each unknown cell's Chebyshev distance to the nearest cell the robot
  knows inside its domain, in the bins :data:`DISTANCES` (each bin's skill against its own base rate);
- per map (each domain of the set): cells, Brier and skill against the map's own base rate.

The planner's own trust (:meth:`torchnav.world.dial.PriorPlanner.skill`, what ``trust = "skill"``
computes while it drives) is a different number: it scores the cells as the robot reveals them.
:func:`planner_skill` gives it per map, for ``torchnav prior``.

Shapes: ``memory [N, H, W] int8``, ``q [N, H, W] float32``. Tested in tests/learn/test_prior_quality.py.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch

from torchnav.learn.prior import DISTANCES, Snapshots, collect_snapshots, distance_bins
from torchnav.world.dial import SKILL_RANGE
from torchnav.world.env import EnvConfig, make_world

__all__ = ["AUC_BINS", "PriorQuality", "auc_from_counts", "format_report", "planner_skill", "prior_quality",
           "quality_snapshots"]


_EPS = 1e-6

#: the AUC counts cells by ``q`` rounded to ``1 / (AUC_BINS - 1)`` (cells closer than that tie)
AUC_BINS = 1 << 16


@dataclass(frozen=True)
class PriorQuality:
    """A prior's scores on a set of quality snapshots (see the module doc).

    Attributes:
        snapshots: memories scored; ``cells``: unknown cells scored (every prediction).
        base_rate: the scored cells' occupied share ``ybar``.
        brier, brier_base, skill: ``mean (q - y)^2``, ``ybar (1 - ybar)``, ``1 - brier / brier_base``.
        cross_entropy: the mean binary cross-entropy (nats).
        auc: ``P(q_occupied > q_free)``, ties half.
        reliability: one dict per ``q`` bin: ``lo, hi, cells, mean_q, occupied``.
        by_distance: one dict per distance bin: ``lo, hi`` (cells; ``hi`` None for the last), ``cells,
            base_rate, brier, skill``.
        maps: one dict per map: ``map`` (its index in the set), ``cells, base_rate, brier, skill``.
    """

    snapshots: int
    cells: int
    base_rate: float
    brier: float
    brier_base: float
    skill: float
    cross_entropy: float
    auc: float
    reliability: list
    by_distance: list
    maps: list

    def to_dict(self) -> dict:
        return asdict(self)

    def line(self) -> str:
        """One line for a terminal: the headline scores."""
        return (f"Brier {self.brier:.4f} (skill {self.skill:.3f} over the base rate {self.base_rate:.3f}), "
                f"cross-entropy {self.cross_entropy:.4f}, AUC {self.auc:.3f} on {self.cells:,} unknown cells "
                f"of {self.snapshots:,} memories")


def quality_snapshots(domains, env: EnvConfig = EnvConfig(), every: int = 20, device="cpu") -> Snapshots:
    """The memories a prior is scored on: one episode of ``pi_0`` on each of ``domains``, a snapshot
    every ``every`` steps (:func:`torchnav.learn.prior.collect_snapshots` without a model)."""
    return collect_snapshots(make_world(list(domains), env, device), every)


def _scores(sq: float, y1: float, n: float) -> tuple[float, float, float, float]:
    """``(base_rate, brier, brier_base, skill)`` from the sums of ``(q - y)^2`` and ``y`` over ``n``."""
    if n == 0:
        return math.nan, math.nan, math.nan, math.nan
    rate = y1 / n
    base = rate * (1 - rate)
    brier = sq / n
    return rate, brier, base, (1 - brier / base) if base > 0 else math.nan


@torch.no_grad()
def prior_quality(model, data: Snapshots, bins: int = 10, batch: int = 64) -> PriorQuality:
    """Score ``model`` (anything with ``occupancy(memory, goal, size) -> q``, e.g.
    :class:`~torchnav.policy.occupancy.OccupancyPrior`) on the unknown cells of ``data`` (see the module
    doc). ``bins``: the reliability curve's equal-width ``q`` bins. Runs on the model's device, in
    chunks of ``batch`` memories; deterministic."""
    first = next(iter(model.parameters()), None) if hasattr(model, "parameters") else None
    dev = first.device if first is not None else torch.device("cpu")
    D = data.world.batch_size
    edges = (0,) + DISTANCES
    nd = len(edges)  # distance bins: (0, 1], (1, 2], ..., (8, 16], beyond
    per_map = torch.zeros(D, 3, dtype=torch.float64)  # sum (q - y)^2, sum y, n
    per_dist = torch.zeros(nd, 3, dtype=torch.float64)
    rel = torch.zeros(bins, 3, dtype=torch.float64)  # n, sum q, sum y
    ce = 0.0
    hist = torch.zeros(2, AUC_BINS, dtype=torch.float64)  # free, occupied cells per rounded q
    for i in range(0, len(data), batch):
        idx = torch.arange(i, min(i + batch, len(data)))
        mem, goal, size, target, mask = (t.to(dev) for t in data.batch(idx))
        q = model.occupancy(mem, goal, size).to(torch.float64)
        inside = ~data.world.outside()[data.robot[idx].to(data.world.device)].to(dev)
        dbin = distance_bins(mem != 0, inside)
        y = target.to(torch.float64)
        m = mask.to(torch.float64)
        err = (q - y) ** 2 * m
        sums = torch.stack([err.sum((1, 2)), (y * m).sum((1, 2)), m.sum((1, 2))], 1).cpu()
        per_map.index_add_(0, data.robot[idx], sums)
        for k in range(nd):
            mk = m * (dbin == k)
            per_dist[k] += torch.stack([(err * mk).sum(), (y * mk).sum(), mk.sum()]).cpu()
        qm, ym = q[mask], y[mask]
        qbin = (qm * bins).long().clamp(max=bins - 1)
        rel += torch.stack([torch.bincount(qbin, w, minlength=bins) for w in (None, qm, ym)], 1).to(torch.float64).cpu()
        qc = qm.clamp(_EPS, 1 - _EPS)
        ce += float(-(ym * qc.log() + (1 - ym) * (1 - qc).log()).sum())
        cell = (qm * (AUC_BINS - 1)).round().long() + AUC_BINS * ym.long()
        hist += torch.bincount(cell, minlength=2 * AUC_BINS).view(2, AUC_BINS).to(torch.float64).cpu()
    tot = per_map.sum(0)
    n = float(tot[2])
    rate, brier, base, skill = _scores(float(tot[0]), float(tot[1]), n)
    reliability = [{"lo": b / bins, "hi": (b + 1) / bins, "cells": int(rel[b, 0]),
                    "mean_q": float(rel[b, 1] / rel[b, 0]) if rel[b, 0] else math.nan,
                    "occupied": float(rel[b, 2] / rel[b, 0]) if rel[b, 0] else math.nan} for b in range(bins)]
    by_distance = []
    for k in range(nd):
        r, b_, _, s = _scores(*(float(x) for x in per_dist[k]))
        by_distance.append({"lo": edges[k] + 1, "hi": edges[k + 1] if k + 1 < nd else None,
                            "cells": int(per_dist[k, 2]), "base_rate": r, "brier": b_, "skill": s})
    maps = []
    for m in range(D):
        r, b_, _, s = _scores(*(float(x) for x in per_map[m]))
        maps.append({"map": m, "cells": int(per_map[m, 2]), "base_rate": r, "brier": b_, "skill": s})
    return PriorQuality(snapshots=len(data), cells=int(n), base_rate=rate, brier=brier, brier_base=base,
                        skill=skill, cross_entropy=ce / n if n else math.nan, auc=auc_from_counts(hist[1], hist[0]),
                        reliability=reliability, by_distance=by_distance, maps=maps)


def auc_from_counts(pos: torch.Tensor, neg: torch.Tensor) -> float:
    """``P(q_occupied > q_free)``, ties half, from ``pos [K]`` and ``neg [K]``: the occupied and free
    cells whose ``q`` falls on each of ``K`` ordered values (the Mann-Whitney statistic); NaN without
    both classes."""
    p, n = float(pos.sum()), float(neg.sum())
    if p == 0 or n == 0:
        return math.nan
    neg = neg.to(torch.float64)
    below = torch.cumsum(neg, 0) - neg  # free cells with a strictly lower q
    return float((pos.to(torch.float64) * (below + 0.5 * neg)).sum() / (p * n))


def planner_skill(model, domains, env: EnvConfig = EnvConfig(), lam: float = 10.0, refresh: int = 8,
                  price: str = "absolute", device="cpu", skill_range=SKILL_RANGE,
                  skill_cells: float = 0.0) -> list[dict]:
    """Per map of ``domains``: the skill and trust the learned planner computes as it drives itself
    with ``trust = "skill"`` (:meth:`~torchnav.world.dial.PriorPlanner.skill` at the episode's end,
    :func:`~torchnav.policy.planner.prior_rollout`) and the episode's record. One dict per map: ``name,
    pstar, length, cost, success, skill, trust``; 128 maps a batch. ``skill_range``, ``skill_cells``: the
    trust's ramp and its evidence (:class:`~torchnav.world.dial.PriorPlanner`; the skill is the raw one,
    which with ``skill_cells > 0`` the trust reads shrunk)."""
    from torchnav.policy.planner import prior_rollout
    from torchnav.world.metrics import domain_results

    out = []
    doms = list(domains)
    for i in range(0, len(doms), 128):
        world = make_world(doms[i:i + 128], env, device)
        stats: dict = {}
        state, _ = prior_rollout(world, model, lam, refresh, stats=stats, price=price, trust="skill",
                                 skill_range=skill_range, skill_cells=skill_cells)
        for rec, s, t in zip(domain_results(world, state), stats["skill"].tolist(), stats["trust"].tolist()):
            out.append({**rec, "skill": s, "trust": t})
    return out


def _f(x, digits=3) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def format_report(report: dict, maps: bool = True) -> str:
    """The tables ``torchnav prior`` prints for a report of :func:`torchnav.evaluation.evaluate_prior`:
    the headline scores, the reliability curve, the scores by distance and (``maps``) one row per map."""
    q = report["quality"]
    s = report["settings"]
    lines = [f"prior of {report['run']} on {report['floors']} (a memory every {report['every']} steps of pi_0)"]
    if report["trained_on"]:
        lines.append("note: these floors overlap the prior's training floors ([prior.domains])")
    lines += [PriorQuality(**q).line(), "",
              "reliability       cells      mean q   occupied",
              *(f"  q {b['lo']:.1f}-{b['hi']:.1f}  {b['cells']:>12,}   {_f(b['mean_q'])}      {_f(b['occupied'])}"
                for b in q["reliability"] if b["cells"]), "",
              "distance to known   cells      base rate   Brier    skill",
              *(f"  {b['lo']:>3}-{'' if b['hi'] is None else b['hi']:<4}  {b['cells']:>12,}   {_f(b['base_rate'])}       "
                f"{_f(b['brier'], 4)}   {_f(b['skill'])}" for b in q["by_distance"])]
    if maps:
        lines += ["", f"per map (planner: lam {s['lam']:g}, price {s['price']}; its own skill as it drives, and the "
                  f"trust that gives)", "  map                          cells     Brier    skill   planner skill   trust",
                  *(f"  {m['name'][:26]:<26} {m['cells']:>9,}   {_f(m['brier'], 4)}   {_f(m['skill'])}   "
                    f"{_f(m['planner_skill']):>13}   {_f(m['trust'], 2)}" for m in report["maps"])]
    return "\n".join(lines)
