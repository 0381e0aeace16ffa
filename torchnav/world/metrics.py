"""Episode costs and summaries in the form the CLI prints (docs/model.md, section 2).

Library functions return plain dicts; only the CLI and the trainer format or log them.
"""

from __future__ import annotations

import math
import unicodedata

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


def paired(costs: list[float], baseline: list[float]) -> dict:
    """A paired comparison of two policies' costs on the same domains (``costs[i]`` and ``baseline[i]``
    on domain ``i``): ``mean``, ``baseline_mean``, ``ratio`` (of the means), ``diff`` (mean of the
    per-domain differences), its standard error ``se`` (sample sd / sqrt(n)), and on how many domains
    the policy was ``better`` / ``worse`` / ``equal``. Unseen-floor effects of a few percent need this:
    the per-floor spread (sd ~0.4) hides them in unpaired means."""
    if len(costs) != len(baseline) or not costs:
        raise ValueError(f"need two equally long, non-empty cost lists, got {len(costs)} and {len(baseline)}")
    n = len(costs)
    d = [a - b for a, b in zip(costs, baseline)]
    mean_d = sum(d) / n
    sd = (sum((x - mean_d) ** 2 for x in d) / (n - 1)) ** 0.5 if n > 1 else 0.0
    m, mb = sum(costs) / n, sum(baseline) / n
    return {"n": n, "mean": m, "baseline_mean": mb, "ratio": m / mb, "diff": mean_d, "se": sd / n ** 0.5,
            "better": sum(x < 0 for x in d), "worse": sum(x > 0 for x in d), "equal": sum(x == 0 for x in d)}


def display_width(text: str) -> int:
    """Width of ``text`` on a terminal: East Asian wide and fullwidth characters take two columns."""
    return sum(2 if unicodedata.east_asian_width(ch) in "WF" else 1 for ch in text)


def _pad(text: str, width: int) -> str:
    return text + " " * max(0, width - display_width(text))


def format_table(results: list[dict], summary: dict, title: str | None = None, naive: list[dict] | None = None,
                 cap_factor: float | None = None) -> str:
    """A per-domain table and a summary line, padded by display width (wide characters in map names);
    with ``naive`` (the naive planner's results on the same domains, same order) a ``naive C`` column
    and a naive summary line too. A failed domain shows ``failed`` in its C column, not its cost, and a
    summary with failures says how many and that each counts as its step cap (``cap_factor``, if given,
    is named)."""
    w = max([len("domain")] + [display_width(r["name"]) for r in results])
    cost = lambda r, n: f"{r['cost']:>{n}.3f}" if r["success"] else f"{'failed':>{n}}"  # noqa: E731
    lines = [title] if title else []
    lines.append(f"{_pad('domain', w)}  {'|p*|':>6}  {'|p|':>6}  {'C':>6}  success" + ("  naive C" if naive else ""))
    for i, r in enumerate(results):
        extra = f"  {cost(naive[i], 7)}" if naive else ""
        lines.append(f"{_pad(r['name'], w)}  {r['pstar']:>6}  {r['length']:>6}  {cost(r, 6)}  "
                     f"{'yes' if r['success'] else 'NO ':<7}{extra}")
    for prefix, rows, s in (("", results, summary), ("naive: ", naive, summarize(naive) if naive else None)):
        if rows:
            lines.append(prefix + summary_line(s, len(rows)) + _failures(rows, cap_factor))
    return "\n".join(lines)


def _failures(results: list[dict], cap_factor: float | None) -> str:
    """What a summary line adds when robots failed: how many, and that each counts as its step cap."""
    failed = sum(not r["success"] for r in results)
    if not failed:
        return ""
    what = "NO ROBOT ARRIVED" if failed == len(results) else f"FAILED on {failed} of {len(results)} domains"
    cap = f" ~ {cap_factor:g} (the cap factor)" if cap_factor is not None else ""
    return f"  -- {what}: a failure counts as C = cap / |p*|{cap}, so this mean C is no path cost"


def summary_line(s: dict, n: int) -> str:
    """``mean C = ... std ... min ... max ... success ...% over n domains``."""
    return (f"mean C = {s['mean_cost']:.3f}  std {s['std_cost']:.3f}  min {s['min_cost']:.3f}  "
            f"max {s['max_cost']:.3f}  success {100 * s['success_rate']:.0f}% over {n} domains")
