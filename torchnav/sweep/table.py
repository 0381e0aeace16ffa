"""A sweep's results table: per setting and pool, over the seeds (replicates), the mean and 95%
interval of the final pools' training and held-out cost, success and wall time (of all a trial's
attempts, and of the last one); printed, and written as CSV and JSON. Nothing here imports Ray.

A trial's record (what each trial reports, :func:`torchnav.sweep.runner.run_trial`)::

    {"trial": name, "setting": label, "replicate": k, "status": "finished" | "failed" | "unfinished",
     "attempts": n, "wall_s": seconds, "wall_s_last": seconds, "generations": G, "error": None | "one line",
     "pools": {pool: {"train": summary, "heldout": summary | None}}}

where a summary is :func:`torchnav.world.metrics.summarize` of the final (frozen) pool on the run's
training or held-out domains, exactly what ``torchnav eval RUN --json`` (``--heldout``) reports;
``wall_s`` is the wall time of all the trial's attempts (a retried or resumed trial's earlier attempts
added, each up to the end of its last finished generation), ``wall_s_last`` that of the last attempt
(the one that finished a finished trial); both None before a trial's first start.
"""

from __future__ import annotations

import csv
import io
import math

#: two-sided 95% quantiles t_{0.975, df} of Student's t (df 1-30, then 40, 60, 120; tests/sweep/test_spec.py
#: checks them against scipy); between table rows the next smaller df is used (a slightly wider interval)
T975 = {1: 12.7062, 2: 4.3027, 3: 3.1824, 4: 2.7764, 5: 2.5706, 6: 2.4469, 7: 2.3646, 8: 2.3060, 9: 2.2622,
        10: 2.2281, 11: 2.2010, 12: 2.1788, 13: 2.1604, 14: 2.1448, 15: 2.1314, 16: 2.1199, 17: 2.1098,
        18: 2.1009, 19: 2.0930, 20: 2.0860, 21: 2.0796, 22: 2.0739, 23: 2.0687, 24: 2.0639, 25: 2.0595,
        26: 2.0555, 27: 2.0518, 28: 2.0484, 29: 2.0452, 30: 2.0423, 40: 2.0211, 60: 2.0003, 120: 1.9799}


def t975(df: int) -> float:
    """``t_{0.975, df}`` from :data:`T975` (the next smaller tabulated df; 1.96 beyond 120 is not used:
    df > 120 takes 120's value)."""
    if df < 1:
        raise ValueError(f"df must be >= 1, got {df}")
    return T975[max(d for d in T975 if d <= df)]


def mean_ci(xs: list[float]) -> tuple[float, float]:
    """``(mean, half-width)`` of the 95% interval ``mean +- t_{0.975, n-1} s / sqrt(n)`` (``s`` the sample
    sd); the half-width is NaN for fewer than two values, the mean NaN for none."""
    n = len(xs)
    if n == 0:
        return math.nan, math.nan
    mean = sum(xs) / n
    if n < 2:
        return mean, math.nan
    s = math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1))
    return mean, t975(n - 1) * s / math.sqrt(n)


def rows(records: list[dict], settings: list[tuple[str, dict]], pools: list[str]) -> list[dict]:
    """The table: one row per setting (in ``settings`` order) and pool, over its finished trials."""
    out = []
    for label, values in settings:
        mine = [r for r in records if r["setting"] == label]
        done = [r for r in mine if r["status"] == "finished"]
        for pool in pools:
            got = [r["pools"][pool] for r in done if pool in r["pools"]]
            row = {"setting": label, "values": values, "pool": pool, "n": len(got), "not_finished": len(mine) - len(done)}
            for split in ("train", "heldout"):
                have = [g[split] for g in got if g.get(split)]
                row[f"{split}_cost"], row[f"{split}_cost_ci95"] = mean_ci([h["mean_cost"] for h in have])
                row[f"{split}_success"] = mean_ci([h["success_rate"] for h in have])[0]
            row["wall_s"], row["wall_s_ci95"] = mean_ci([r["wall_s"] for r in done])
            # a record of an older torchnav has wall_s only, the time of its last attempt
            row["wall_s_last"] = mean_ci([r.get("wall_s_last", r["wall_s"]) for r in done])[0]
            out.append(row)
    return out


def _pm(mean: float, half: float, digits: int = 3) -> str:
    if math.isnan(mean):
        return "-"
    return f"{mean:.{digits}f}" + ("" if math.isnan(half) else f" ± {half:.{digits}f}")


def _pct(x: float) -> str:
    return "-" if math.isnan(x) else f"{100 * x:.0f}%"


def format_table(table: list[dict], records: list[dict], title: str) -> str:
    """The table as text, then one line per failed trial."""
    head = ["setting", "pool", "n", "train C (95% CI)", "held-out C (95% CI)", "success train/held-out", "wall s",
            "last attempt s"]
    body = [[r["setting"], r["pool"], str(r["n"]) + (f" ({r['not_finished']} not finished)" if r["not_finished"] else ""),
             _pm(r["train_cost"], r["train_cost_ci95"]), _pm(r["heldout_cost"], r["heldout_cost_ci95"]),
             f"{_pct(r['train_success'])} / {_pct(r['heldout_success'])}", _pm(r["wall_s"], r["wall_s_ci95"], 0), _pm(r["wall_s_last"], math.nan, 0)]
            for r in table]
    widths = [max(len(x) for x in col) for col in zip(head, *body)]
    line = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()  # noqa: E731
    text = [title, line(head), line(["-" * w for w in widths]), *map(line, body)]
    for r in records:
        if r["status"] != "finished":
            text.append(f"{r['status']}: {r['trial']} after {r['attempts']} attempt(s): {r['error']}")
    return "\n".join(text)


def to_csv(table: list[dict]) -> str:
    """The table as CSV (the setting's values as one column per key)."""
    keys = sorted({k for r in table for k in r["values"]})
    cols = ["setting", *keys, "pool", "n", "not_finished", "train_cost", "train_cost_ci95", "heldout_cost",
            "heldout_cost_ci95", "train_success", "heldout_success", "wall_s", "wall_s_ci95", "wall_s_last"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in table:
        w.writerow([r["setting"], *(r["values"].get(k, "") for k in keys),
                    *("" if isinstance(r[c], float) and math.isnan(r[c]) else r[c] for c in cols[1 + len(keys):])])
    return buf.getvalue()


def _json_safe(x):
    if isinstance(x, float) and math.isnan(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_json_safe(v) for v in x]
    return x


def to_json(table: list[dict], records: list[dict], name: str) -> dict:
    """``{"sweep", "rows", "trials"}``, NaN as null."""
    return _json_safe({"sweep": name, "rows": table, "trials": records})


def sweep_table(plan: dict, records: list[dict]) -> tuple[list[dict], str]:
    """``(table, text)`` of a sweep: :func:`rows` over the plan's settings and pools, and the
    :func:`format_table` text titled with the settings, the seeds and how many trials finished
    (``torchnav sweep`` prints it, with and without ``--report``)."""
    settings = [(s["label"], s["values"]) for s in plan["settings"]]
    pools = [p["name"] for p in plan["trials"][0]["config"]["pools"]]
    table = rows(records, settings, pools)
    done = sum(r["status"] == "finished" for r in records)
    reps = len(plan["trials"]) // max(1, len(settings))
    title = (f"sweep {plan['name']}: {len(settings)} setting(s) x {reps} seed(s), {done} of {len(records)} trials "
             f"finished; final pools, mean and 95% interval over seeds")
    return table, format_table(table, records, title)


__all__ = ["T975", "format_table", "mean_ci", "rows", "sweep_table", "t975", "to_csv", "to_json"]
