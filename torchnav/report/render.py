"""Pictures of domains and paths (matplotlib ``Figure`` objects; nothing here needs a display).

Library code never touches pyplot or the matplotlib backend: figures are built as
:class:`matplotlib.figure.Figure` objects (:func:`new_figure`) and saved or rasterised directly, so
importing torchnav in a Jupyter kernel leaves its inline backend alone. In a notebook, draw on your
own axes (``fig, ax = plt.subplots(); draw_domain(ax, ...)``) or show a returned ``Figure``.

Paths are ``[T, 3] int`` arrays of ``(row, col, heading)``, as :func:`torchnav.world.planning.naive_rollout`
records them (one column of its ``[T + 1, B, 3]`` trajectory).

Tested in tests/test_cli.py (``torchnav render``) and tests/report/test_figures.py.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

# marker per heading: N, E, S, W (row 0 is drawn at the top)
_MARKERS = ("^", ">", "v", "<")
_COLORS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange")


def new_figure(figsize=(6.0, 6.0)):
    """A :class:`matplotlib.figure.Figure` that belongs to no pyplot state or backend (it is freed when
    dropped, and saving it uses the file format's own canvas)."""
    from matplotlib.figure import Figure  # local: matplotlib is heavy, loaded only when something is drawn

    return Figure(figsize=figsize)


def figure_rgb(fig) -> np.ndarray:
    """``[H, W, 3] uint8`` the pixels of ``fig`` (rendered by the Agg canvas)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # local: matplotlib is heavy (see new_figure)

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def trim_path(path) -> np.ndarray:
    """Drop the frozen tail of a recorded path (repeats after the episode ended). ``[T, 3] -> [T', 3]``."""
    p = np.asarray(path)
    if len(p) <= 1:
        return p
    same = (p[1:] == p[:-1]).all(axis=1)
    # the last index where the state changed
    changed = np.flatnonzero(~same)
    end = changed[-1] + 2 if len(changed) else 1
    return p[:end]


def draw_domain(ax, occupied, start=None, goal=None, memory=None, paths: Sequence[dict] = (), triangles=False, title=None):
    """Draw a grid and paths on a matplotlib axis.

    Args:
        occupied: ``[H, W] bool`` true map (obstacles dark).
        start, goal: ``(row, col)`` cells, drawn as a circle and a star.
        memory: optional ``[H, W] int8`` memory map; cells never seen are drawn lighter.
        paths: dicts with ``path [T, 3]`` (row, col, heading) and optional ``label``, ``color``.
        triangles: draw a triangle per step pointing along the heading (the paper's Figure 1 style).
    """
    occ = np.asarray(occupied, dtype=bool)
    img = np.where(occ, 0.15, 1.0)
    if memory is not None:
        mem = np.asarray(memory)
        img = np.where(mem == 0, np.where(occ, 0.55, 0.9), img)
    ax.imshow(img, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    for i, spec in enumerate(paths):
        p = trim_path(spec["path"])
        color = spec.get("color", _COLORS[i % len(_COLORS)])
        ax.plot(p[:, 1], p[:, 0], "-", color=color, lw=1.5, label=spec.get("label"), alpha=0.9)
        if triangles:
            for h in range(4):
                sel = p[:, 2] == h
                ax.scatter(p[sel, 1], p[sel, 0], marker=_MARKERS[h], s=14, color=color, linewidths=0)
    if start is not None:
        ax.scatter([start[1]], [start[0]], marker="o", s=60, color="gold", edgecolors="black", zorder=5, label="start")
    if goal is not None:
        ax.scatter([goal[1]], [goal[0]], marker="*", s=120, color="gold", edgecolors="black", zorder=5, label="goal")
    ax.set_xlim(-0.5, occ.shape[1] - 0.5)
    ax.set_ylim(occ.shape[0] - 0.5, -0.5)
    ax.set_xlabel("column (x)")
    ax.set_ylabel("row (y)")
    if title:
        ax.set_title(title)
    if paths or start is not None:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, framealpha=0.8, borderaxespad=0)
    return ax


def domain_figure(occupied, start=None, goal=None, paths=(), triangles=False, title=None, memory=None, size=6.0):
    """One domain (see :func:`draw_domain`) as a :class:`~matplotlib.figure.Figure`."""
    H, W = np.asarray(occupied).shape
    fig = new_figure(figsize=(size * max(W / H, 0.5) + 1.8, size))
    draw_domain(fig.add_subplot(), occupied, start, goal, memory=memory, paths=paths, triangles=triangles, title=title)
    fig.tight_layout()
    return fig


def png_name(out) -> Path:
    """``out`` with ``.png`` added when it has another suffix or none: the file :func:`save_png` writes."""
    out = Path(out)
    return out if out.suffix.lower() == ".png" else out.with_name(out.name + ".png")


def save_png(fig, out) -> Path:
    """Save ``fig`` as a PNG at :func:`png_name` ``(out)`` (its folder is created); returns the path written."""
    out = png_name(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120, format="png")
    return out


def save_domain_png(out, occupied, start=None, goal=None, paths=(), triangles=False, title=None, memory=None, size=6.0):
    """Draw one domain (see :func:`draw_domain`) into the PNG file ``out``; returns the path written
    (``out``, with ``.png`` added when it has another suffix or none)."""
    return save_png(domain_figure(occupied, start, goal, paths, triangles, title, memory, size), out)


def save_naive_png(domain, out, env=None, device="cpu", shortest=False, triangles=False, memory=False) -> Path:
    """Draw pi_0's path on ``domain`` (a :class:`~torchnav.world.domain.Domain`; the paper's Figure 2) into
    the PNG file ``out`` (see :func:`save_png`), titled with its ``C``: with ``shortest`` a shortest path
    too, with ``memory`` the cells the robot never saw shaded, under the world settings ``env``
    (an :class:`~torchnav.world.env.EnvConfig`, default the paper's). Returns the path written."""
    from torchnav.world.env import EnvConfig, make_world
    from torchnav.world.planning import naive_rollout, shortest_path

    world = make_world([domain], env or EnvConfig(), device)
    state, traj = naive_rollout(world, record=True)
    paths = [{"path": traj[:, 0].cpu().numpy(), "label": f"naive |p| = {int(state.steps[0])}", "color": "tab:red"}]
    if shortest:
        paths.append({"path": shortest_path(world, 0), "label": f"shortest |p*| = {int(world.pstar[0])}", "color": "tab:blue"})
    cost = float(state.steps[0]) / float(world.pstar[0])
    return save_domain_png(out, domain.occupied, domain.start, domain.goal, paths=paths, triangles=triangles,
                           memory=state.memory[0].cpu().numpy() if memory else None,
                           title=f"{domain.name}: naive path, C = {cost:.2f}")
