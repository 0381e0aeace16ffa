"""PNG versions of the paper's figures, drawn from a finished run (``torchnav figures RUN --out DIR``).

1. ``fig1_convergence.png``: on the run's first training domain, the path at generation 1, at
   generation 10 and the shortest path, with triangles for position and heading.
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

from torchnav.report.render import _plt, draw_domain


def _save_curves(series, ylabel: str, title: str, out, errors=None) -> Path:
    """One line (with optional error bars) per ``name -> (x, y)`` of ``series``, saved as a PNG."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, (x, y) in series.items():
        yerr = None if errors is None else errors[name]
        ax.errorbar(x, y, yerr=yerr, capsize=3 if yerr is not None else 0, marker="o", ms=3, label=name)
    ax.set_xlabel("generation")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return Path(out)


def fig_mean_std(history, out) -> Path:
    g = [m["generation"] for m in history]
    names = list(history[0]["pools"])
    series = {n: (g, [m["pools"][n]["mean_cost"] for m in history]) for n in names}
    errors = {n: [m["pools"][n]["std_cost"] for m in history] for n in names}
    return _save_curves(series, "cost C = |p| / |p*|  (mean, bars: std over domains)", "Cost against generation", out, errors)


def fig_single_cost(history, out, domain: int = 0, domain_name: str = "") -> Path:
    g = [m["generation"] for m in history]
    series = {n: (g, [m["pools"][n]["costs"][domain] for m in history]) for n in history[0]["pools"]}
    return _save_curves(series, "cost C on the domain", f"Cost against generation on {domain_name or f'domain {domain}'}", out)


def fig_convergence(domain, paths: list[tuple[str, np.ndarray]], out) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(1, len(paths), figsize=(5 * len(paths), 5.2))
    axes = np.atleast_1d(axes)
    for ax, (title, p) in zip(axes, paths):
        draw_domain(ax, domain.occupied, domain.start, domain.goal, paths=[{"path": p, "label": title, "color": "tab:red"}],
                    triangles=True, title=f"{title}: |p| = {len(p) - 1}")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return Path(out)


def fig_domain_naive(domain, path: np.ndarray, cost: float, out) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 6))
    draw_domain(ax, domain.occupied, domain.start, domain.goal, paths=[{"path": path, "label": "naive", "color": "tab:red"}],
                title=f"{domain.name}: naive path, C = {cost:.2f}")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return Path(out)


def draw_run_figures(run_dir, out_dir, pool: str | None = None) -> list[Path]:
    """Draw all four figures of the run in ``run_dir`` into ``out_dir``; returns the files."""

    from torchnav.world.env import make_world
    from torchnav.errors import ConfigError
    from torchnav.world.planning import naive_rollout, shortest_path
    from torchnav.learn.train import Trainer

    tr = Trainer.resume(run_dir, log=False)
    hist = tr.history
    if not hist:
        raise ConfigError("run", f"{run_dir} has no finished generation")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = list(hist[0]["pools"])
    pool = pool or names[0]
    if pool not in names:
        raise ConfigError("--pool", f"no pool {pool!r} in the run (expected one of {names})")
    d0 = tr.train_domains[0]
    world = make_world([d0], tr.cfg.env, shape=tr.shape)
    _, naive_traj = naive_rollout(world, record=True)
    from torchnav.report.render import trim_path

    naive_path = trim_path(naive_traj[:, 0].numpy())
    files = []
    conv = []
    for g in (1, 10):
        if g < len(hist) and "path0" in hist[g]["pools"][pool]:
            conv.append((f"{pool}, generation {g}", np.asarray(hist[g]["pools"][pool]["path0"])))
    if not conv:
        conv.append(("naive (generation 0)", naive_path))
    conv.append(("shortest path", shortest_path(world, 0)))
    files.append(fig_convergence(d0, conv, out_dir / "fig1_convergence.png"))
    cost = (len(naive_path) - 1) / float(world.pstar[0])
    files.append(fig_domain_naive(d0, naive_path, cost, out_dir / "fig2_domain_naive.png"))
    files.append(fig_single_cost(hist, out_dir / "fig3_single_domain_cost.png", 0, d0.name))
    files.append(fig_mean_std(hist, out_dir / "fig4_mean_std.png"))
    return files
