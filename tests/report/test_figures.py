"""The paper's figures from a run (:mod:`torchnav.report.figures`): which generations Figure 1 shows,
by hand; the four PNGs drawn from a hand-made history on a corridor; the refusals in one line."""

from __future__ import annotations

import matplotlib.image
import numpy as np
import pytest

from torchnav.errors import ConfigError
from torchnav.report.figures import convergence_generations, draw_run_figures
from torchnav.world.env import EnvConfig
from torchnav.world.maps import parse_ascii


def _history(costs, frozen_every=0, path=True):
    """A history of one pool ``a`` whose domain-0 cost at generation g is ``costs[g]``."""
    out = []
    for g, c in enumerate(costs):
        rec = {"mean_cost": c, "std_cost": 0.1, "costs": [c]}
        if path:
            rec["path0"] = [[0, 0, 2], [0, 0, 1], [0, 1, 1], [0, 2, 1], [0, 3, 1], [0, 4, 1]][: 2 + g % 5]
        if frozen_every and g % frozen_every == 0:
            rec["frozen"] = {"mean_cost": c - 0.05, "costs": [c - 0.05]}
        out.append({"generation": g, "pools": {"a": rec}})
    return out


@pytest.mark.parametrize("costs, shown", [
    ([3.0, 2.0, 1.5, 2.5, 2.8], [0, 2, 4]),  # the lowest inside the run
    ([1.0, 2.0, 3.0, 4.0, 5.0], [0, 2, 4]),  # the lowest first: the middle one instead
    ([5.0, 4.0, 3.0, 2.0], [0, 2, 3]),  # the lowest last: the middle, n // 2 = 2
    ([2.0, 1.0, 1.0, 3.0], [0, 1, 3]),  # a tie: the earlier
    ([2.0, 1.0], [0, 1]),  # two generations
    ([2.0], [0]),
])
def test_figure_one_shows_the_first_the_best_and_the_last_generation(costs, shown):
    assert convergence_generations(_history(costs), "a") == shown


def test_the_four_figures_are_drawn_from_a_run(tmp_path):
    dom = parse_ascii("S...G", name="corridor")
    files = draw_run_figures(_history([3.0, 2.0, 1.5, 2.5], frozen_every=2), dom, EnvConfig(radius=1, vision="disk"),
                             (1, 5), tmp_path / "figs")
    assert [f.name for f in files] == ["fig1_convergence.png", "fig2_domain_naive.png", "fig3_single_domain_cost.png",
                                       "fig4_mean_std.png"]
    for f in files:
        img = matplotlib.image.imread(f)
        assert img.ndim == 3 and img.shape[0] > 100 and np.ptp(img) > 0  # a picture, not a blank
    # Figure 1: three generations and the shortest path, side by side (5 inches each at 120 dpi)
    assert matplotlib.image.imread(files[0]).shape[1] == 4 * 5 * 120


def test_a_run_without_generations_or_with_another_pool_is_refused(tmp_path):
    dom = parse_ascii("S...G")
    with pytest.raises(ConfigError, match="the run has no finished generation"):
        draw_run_figures([], dom, EnvConfig(), (1, 5), tmp_path)
    with pytest.raises(ConfigError, match=r"--pool: no pool 'b' in the run \(expected one of \['a'\]\)"):
        draw_run_figures(_history([1.0]), dom, EnvConfig(), (1, 5), tmp_path, pool="b")
