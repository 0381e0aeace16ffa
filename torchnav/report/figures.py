"""PNG versions of the paper's figures, drawn from a finished run (``torchnav figures RUN --out DIR``).

1. ``fig1_convergence.png``: on the run's first training domain, the path at the first generation,
   at the generation with the lowest cost there (the paper shows the 10th), at the last, and the
   shortest path, with triangles for position and heading (:func:`convergence_generations`).
2. ``fig2_domain_naive.png``: a training domain with the naive path.
3. ``fig3_single_domain_cost.png``: cost against generation on the first training domain (on a
   single-domain run this is the paper's Figure 3).
4. ``fig4_mean_std.png``: mean and std of cost against generation for every pool over its domains.

Figure 1 uses the paths the trainer records each generation (``history[g]["pools"][name]["path0"]``,
the training episode on domain 0).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from torchnav.errors import ConfigError
from torchnav.report.render import draw_domain, new_figure, trim_path
from torchnav.world.env import make_world
from torchnav.world.planning import naive_rollout, shortest_path


def _save_curves(series, ylabel: str, title: str, out, errors=None, frozen=None) -> Path:
    """One line (with optional error bars) per ``name -> (x, y)`` of ``series``, saved as a PNG;
    ``frozen`` (optional) ``name -> (x, y)``: the frozen pool's cost at its evaluations, dashed, in the
    same colour."""
    fig = new_figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    for name, (x, y) in series.items():
        yerr = None if errors is None else errors[name]
        line = ax.errorbar(x, y, yerr=yerr, capsize=3 if yerr is not None else 0, marker="o", ms=3,
                           label=f"{name} (learning episodes)" if frozen else name)
        if frozen and frozen.get(name) and frozen[name][0]:
            fx, fy = frozen[name]
            ax.plot(fx, fy, "s--", ms=5, color=line.lines[0].get_color(), label=f"{name} (frozen pool)")
    ax.set_xlabel("generation")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    return Path(out)


def fig_mean_std(history, out) -> Path:
    g = [m["generation"] for m in history]
    names = list(history[0]["pools"])
    series = {n: (g, [m["pools"][n]["mean_cost"] for m in history]) for n in names}
    errors = {n: [m["pools"][n]["std_cost"] for m in history] for n in names}
    return _save_curves(series, "cost C = |p| / |p*|  (mean, bars: std over domains)", "Cost against generation", out, errors,
                        frozen=_frozen(history, lambda f: f["mean_cost"]))


def _frozen(history, value) -> dict:
    """``pool -> (generations, values)`` of the frozen-pool evaluations in ``history`` (the trainer's
    ``frozen`` records, every ``frozen_every`` generations; empty lists when there are none)."""
    out = {}
    for n in history[0]["pools"]:
        pts = [(m["generation"], value(m["pools"][n]["frozen"])) for m in history if "frozen" in m["pools"][n]]
        out[n] = ([g for g, _ in pts], [v for _, v in pts])
    return out


def fig_single_cost(history, out, domain: int = 0, domain_name: str = "") -> Path:
    g = [m["generation"] for m in history]
    series = {n: (g, [m["pools"][n]["costs"][domain] for m in history]) for n in history[0]["pools"]}
    return _save_curves(series, "cost C on the domain", f"Cost against generation on {domain_name or f'domain {domain}'}", out,
                        frozen=_frozen(history, lambda f: f["costs"][domain]))


def fig_convergence(domain, paths: list[tuple[str, np.ndarray]], out) -> Path:
    fig = new_figure(figsize=(5 * len(paths), 5.2))
    axes = fig.subplots(1, len(paths), squeeze=False)[0]
    for ax, (title, p) in zip(axes, paths):
        draw_domain(ax, domain.occupied, domain.start, domain.goal, paths=[{"path": p, "label": title, "color": "tab:red"}],
                    triangles=True, title=f"{title}: |p| = {len(p) - 1}")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    return Path(out)


def fig_domain_naive(domain, path: np.ndarray, cost: float, out) -> Path:
    fig = new_figure(figsize=(6, 6))
    draw_domain(fig.add_subplot(), domain.occupied, domain.start, domain.goal, paths=[{"path": path, "label": "naive", "color": "tab:red"}],
                title=f"{domain.name}: naive path, C = {cost:.2f}")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    return Path(out)


def convergence_generations(history, pool: str) -> list[int]:
    """Which generations Figure 1 shows: the first, the one with the lowest cost on domain 0 (the
    middle one when that is the first or the last) and the last; fewer for a short run."""
    n = len(history)
    costs = [m["pools"][pool]["costs"][0] for m in history]
    best = min(range(n), key=lambda g: (costs[g], g))
    if best in (0, n - 1):
        best = n // 2
    return sorted({0, best, n - 1})


def draw_run_figures(history, domain, env_config, shape, out_dir, pool: str | None = None) -> list[Path]:
    """Draw all four figures of a run into ``out_dir``; returns the files.

    ``history`` is the run's per-generation metrics (``Trainer.history``), ``domain`` its first
    training domain, ``env_config`` and ``shape`` the run's world settings and padded ``(H, W)``.
    """
    if not history:
        raise ConfigError("run", "the run has no finished generation")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = list(history[0]["pools"])
    pool = pool or names[0]
    if pool not in names:
        raise ConfigError("--pool", f"no pool {pool!r} in the run (expected one of {names})")
    world = make_world([domain], env_config, shape=shape)
    _, naive_traj = naive_rollout(world, record=True)
    naive_path = trim_path(naive_traj[:, 0].numpy())
    conv = []
    for g in convergence_generations(history, pool):
        rec = history[g]["pools"][pool]
        if "path0" in rec:
            conv.append((f"{pool}, generation {g + 1}", np.asarray(rec["path0"])))
    if not conv:
        conv.append(("naive (generation 0)", naive_path))
    conv.append(("shortest path", shortest_path(world, 0)))
    files = [fig_convergence(domain, conv, out_dir / "fig1_convergence.png")]
    cost = (len(naive_path) - 1) / float(world.pstar[0])
    files.append(fig_domain_naive(domain, naive_path, cost, out_dir / "fig2_domain_naive.png"))
    files.append(fig_single_cost(history, out_dir / "fig3_single_domain_cost.png", 0, domain.name))
    files.append(fig_mean_std(history, out_dir / "fig4_mean_std.png"))
    return files
