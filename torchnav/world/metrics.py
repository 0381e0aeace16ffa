"""Episode costs and summaries in the form the CLI prints (docs/model.md, section 2).

Library functions return plain dicts; only the CLI and the trainer format or log them.
"""

from __future__ import annotations

import math

import torch

from torchnav.world.env import State, World, episode_cost


def domain_results(world: World, state: State) -> list[dict]:
    """One dict per robot: ``name, pstar, length, cost, success``.

    ``length`` is ``|p|`` for a success and the cap for a failure (so ``cost = length / pstar`` always).
    """
    cost = episode_cost(world, state).cpu().tolist()
    length = torch.where(state.success, state.steps, world.cap).cpu().tolist()
    pstar = world.pstar.cpu().tolist()
    succ = state.success.cpu().tolist()
    return [
        {"name": n, "pstar": int(p), "length": int(l), "cost": float(c), "success": bool(s)}
        for n, p, l, c, s in zip(world.names, pstar, length, cost, succ)
    ]


def summarize(results: list[dict]) -> dict:
    """``mean_cost, std_cost, min_cost, max_cost, success_rate`` over the domains (population std)."""
    costs = [r["cost"] for r in results]
    n = len(costs)
    mean = sum(costs) / n
    std = math.sqrt(sum((c - mean) ** 2 for c in costs) / n)
    return {
        "mean_cost": mean,
        "std_cost": std,
        "min_cost": min(costs),
        "max_cost": max(costs),
        "success_rate": sum(r["success"] for r in results) / n,
    }


def format_table(results: list[dict], summary: dict, title: str | None = None, naive: list[dict] | None = None) -> str:
    """A fixed-width per-domain table and a summary line; with ``naive`` (the naive planner's results
    on the same domains, same order) a ``naive C`` column and a naive summary line too."""
    w = max([len("domain")] + [len(r["name"]) for r in results])
    lines = [title] if title else []
    lines.append(f"{'domain':<{w}}  {'|p*|':>6}  {'|p|':>6}  {'C':>6}  success" + ("  naive C" if naive else ""))
    for i, r in enumerate(results):
        extra = f"  {naive[i]['cost']:>7.3f}" if naive else ""
        lines.append(f"{r['name']:<{w}}  {r['pstar']:>6}  {r['length']:>6}  {r['cost']:>6.3f}  "
                     f"{'yes' if r['success'] else 'NO ':<7}{extra}")
    lines.append(summary_line(summary, len(results)))
    if naive:
        lines.append("naive: " + summary_line(summarize(naive), len(naive)))
    return "\n".join(lines)


def summary_line(s: dict, n: int) -> str:
    """``mean C = ... std ... min ... max ... success ...% over n domains``."""
    return (f"mean C = {s['mean_cost']:.3f}  std {s['std_cost']:.3f}  min {s['min_cost']:.3f}  "
            f"max {s['max_cost']:.3f}  success {100 * s['success_rate']:.0f}% over {n} domains")
