"""The occupancy prior measured as a model (torchnav/learn/prior_quality.py, torchnav.evaluate_prior,
`torchnav prior`, the per-epoch TensorBoard panels): every score against a plain-Python loop over the
cells, the AUC against counting pairs, the distance against a brute-force minimum."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchnav.learn.config import from_dict
from torchnav.learn.prior import DISTANCES, distance_bins
from torchnav.learn.prior_quality import (auc_from_counts, format_report, prior_quality,
                                          quality_snapshots)
from torchnav.learn.train import Trainer
from torchnav.policy.occupancy import OccupancyPrior
from torchnav.world import kernels
from torchnav.world.office import office

SMALL = dict(height=30, width=30)


class Table:
    """An occupancy model that answers from a fixed table: ``q[b]`` a function of the cell only."""

    def __init__(self, fn):
        self.fn = fn

    def parameters(self):
        return iter(())

    def occupancy(self, memory, goal, size):
        B, H, W = memory.shape
        r = torch.arange(H)[:, None].expand(H, W)
        c = torch.arange(W)[None, :].expand(H, W)
        q = self.fn(r, c).to(torch.float32).expand(B, H, W)
        return torch.where(memory == 0, q, (memory == 1).float())


def random_prior(seed=0) -> OccupancyPrior:
    m = OccupancyPrior(4)
    m.reset_parameters(torch.Generator().manual_seed(seed))
    return m.eval()


@pytest.fixture(scope="module")
def data():
    return quality_snapshots(office(3, seed=1, **SMALL), every=7)


def _loop_scores(model, data):
    """Plain Python over every scored cell: the lists (q, y, map, distance)."""
    rows = []
    for i in range(len(data)):
        mem, goal, size, target, mask = data.batch(torch.tensor([i]))
        q = model.occupancy(mem, goal, size)[0].double()
        m, b = mem[0].numpy(), int(data.robot[i])
        H, W = (int(x) for x in data.world.size[b])
        known = [(r, c) for r in range(H) for c in range(W) if m[r, c] != 0]
        for r, c in zip(*np.nonzero(mask[0].numpy())):
            d = min(max(abs(r - a), abs(c - k)) for a, k in known)
            rows.append((float(q[r, c]), float(target[0, r, c]), b, d))
    return rows


def test_scores_equal_a_loop_over_the_cells(data):
    model = random_prior()
    got = prior_quality(model, data, bins=5)
    rows = _loop_scores(model, data)
    n = len(rows)
    ybar = sum(y for _, y, _, _ in rows) / n
    brier = sum((q - y) ** 2 for q, y, _, _ in rows) / n
    assert got.cells == n and got.snapshots == len(data)
    assert got.base_rate == pytest.approx(ybar, rel=1e-9)
    assert got.brier == pytest.approx(brier, rel=1e-9)
    assert got.skill == pytest.approx(1 - brier / (ybar * (1 - ybar)), rel=1e-9)
    clip = lambda q: min(max(q, 1e-6), 1 - 1e-6)  # noqa: E731
    ce = -sum(y * math.log(clip(q)) + (1 - y) * math.log(1 - clip(q)) for q, y, _, _ in rows) / n
    assert got.cross_entropy == pytest.approx(ce, rel=1e-6)
    # reliability: 5 equal bins of q
    for k, b in enumerate(got.reliability):
        inbin = [(q, y) for q, y, _, _ in rows if min(int(q * 5), 4) == k]
        assert b["cells"] == len(inbin)
        if inbin:
            assert b["mean_q"] == pytest.approx(sum(q for q, _ in inbin) / len(inbin), rel=1e-6)
            assert b["occupied"] == pytest.approx(sum(y for _, y in inbin) / len(inbin), rel=1e-9)
    # by distance, each bin's own base rate
    edges = (0,) + DISTANCES
    for k, b in enumerate(got.by_distance):
        hi = edges[k + 1] if k + 1 < len(edges) else 10 ** 9
        cell = [(q, y) for q, y, _, d in rows if edges[k] < d <= hi]
        assert b["cells"] == len(cell)
        if cell and 0 < sum(y for _, y in cell) < len(cell):
            r = sum(y for _, y in cell) / len(cell)
            br = sum((q - y) ** 2 for q, y in cell) / len(cell)
            assert b["brier"] == pytest.approx(br, rel=1e-9) and b["skill"] == pytest.approx(1 - br / (r * (1 - r)), rel=1e-9)
    # per map
    for m in got.maps:
        cell = [(q, y) for q, y, b, _ in rows if b == m["map"]]
        assert m["cells"] == len(cell)
        assert m["brier"] == pytest.approx(sum((q - y) ** 2 for q, y in cell) / len(cell), rel=1e-9)
    # the AUC by counting pairs (q rounded as the histogram rounds it)
    qs = [round(q * 65535) for q, _, _, _ in rows]
    pos = [qq for qq, (_, y, _, _) in zip(qs, rows) if y == 1]
    neg = np.sort(np.array([qq for qq, (_, y, _, _) in zip(qs, rows) if y == 0]))
    wins = sum(np.searchsorted(neg, p, "left") + 0.5 * (np.searchsorted(neg, p, "right") - np.searchsorted(neg, p, "left"))
               for p in pos)
    assert got.auc == pytest.approx(wins / (len(pos) * len(neg)), rel=1e-9)


def test_hand_made_models_score_as_derived(data):
    """A constant q equal to the base rate has skill 0; the base rate's own complement loses; a model that
    knows the true map has Brier 0, skill 1 and AUC 1."""
    rate = prior_quality(Table(lambda r, c: torch.zeros(())), data).base_rate
    const = prior_quality(Table(lambda r, c: torch.full((), rate, dtype=torch.float64)), data)
    assert const.skill == pytest.approx(0.0, abs=1e-6) and const.auc == 0.5
    assert const.brier == pytest.approx(rate * (1 - rate), rel=1e-6)
    assert prior_quality(Table(lambda r, c: torch.full((), 1 - rate)), data).skill < 0

    class Oracle(Table):
        def occupancy(self, memory, goal, size):  # the true map of each snapshot's floor
            return self.truth[: memory.shape[0]]

    o = Oracle(None)
    mem, goal, size, target, _ = data.batch(torch.arange(len(data)))
    perfect = []
    for i in range(0, len(data), 64):
        o.truth = target[i:i + 64]
        perfect.append(o)
    o.truth = target
    got = prior_quality(o, data, batch=len(data))
    assert got.brier == 0 and got.skill == 1 and got.auc == 1


def test_auc_from_counts_is_the_share_of_ordered_pairs():
    # q levels 0 < 1 < 2: occupied cells at levels (1, 2, 2), free at (0, 1): pairs won 2 + 2 + 0.5 ... by hand
    pos = torch.tensor([0.0, 1.0, 2.0])
    neg = torch.tensor([1.0, 1.0, 0.0])
    # occupied at 1 beats the free at 0 (1) and ties the free at 1 (0.5); each occupied at 2 beats both (2 x 2)
    assert auc_from_counts(pos, neg) == pytest.approx((1 + 0.5 + 4) / (3 * 2))
    assert math.isnan(auc_from_counts(torch.zeros(3), neg))


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 9), st.integers(1, 9), st.lists(st.tuples(st.integers(0, 8), st.integers(0, 8)), max_size=4),
       st.integers(0, 10 ** 6))
def test_chessboard_distance_is_the_nearest_source(H, W, cells, seed):
    src = np.zeros((1, H, W), dtype=np.uint8)
    for r, c in cells:
        if r < H and c < W:
            src[0, r, c] = 1
    out = np.empty(src.shape, dtype=np.int32)
    kernels.chessboard_distance(src, out)
    ones = list(zip(*np.nonzero(src[0])))
    for r in range(H):
        for c in range(W):
            want = min((max(abs(r - a), abs(c - b)) for a, b in ones), default=int(kernels.INF))
            assert out[0, r, c] == want
    bins = distance_bins(torch.from_numpy(src.astype(bool)), torch.ones(1, H, W, dtype=torch.bool))
    for r in range(H):
        for c in range(W):
            d = int(out[0, r, c])
            assert int(bins[0, r, c]) == sum(d > e for e in DISTANCES)


def test_a_batch_of_any_size_gives_the_same_scores(data):
    model = random_prior(1)
    a, b = prior_quality(model, data, batch=64), prior_quality(model, data, batch=3)
    assert a.brier == pytest.approx(b.brier, rel=1e-9) and a.auc == b.auc  # float64 sums in another order
    assert [m["cells"] for m in a.maps] == [m["cells"] for m in b.maps]
    assert [m["brier"] for m in a.maps] == pytest.approx([m["brier"] for m in b.maps], rel=1e-9)


def _tiny_run(tmp_path, **prior):
    data = {
        "name": "q", "generations": 1, "predicates": "transfer", "eval_every": 0, "frozen_every": 1, "paths_every": 0,
        "train_domains": {"n": 2, "seed": 0, "start": 50, **SMALL}, "heldout_domains": {"n": 3, "seed": 1, **SMALL},
        "prior": {"channels": 4, "every": 5, "epochs": 2, "rounds": 1, "batch": 8, "domains": {"n": 3, "seed": 0, **SMALL}, **prior},
        "learn": {"capacity": 8, "active_size": 8, "cover": False, "gene_families": ["prior", "naive"], "loop_guard": True},
        "pools": [{"name": "s", "potential": "supervised", "seed_prior": True}],
    }
    return Trainer(from_dict(data), tmp_path / "q", log=True)


def test_training_logs_the_priors_quality_each_epoch(tmp_path):
    """The run scores its prior on its first `monitor` held-out floors after every epoch: the scalars and the
    two images are in the event file, and the last scores equal prior_quality on those floors."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tr = _tiny_run(tmp_path, monitor=2)
    tr.fit_prior()
    tr.logger.flush()
    ea = EventAccumulator(str(tmp_path / "q"), size_guidance={"scalars": 0, "images": 0})
    ea.Reload()
    tags = ea.Tags()
    assert [e.step for e in ea.Scalars("prior/quality/skill")] == [0, 1]
    for t in ("prior/quality/brier", "prior/quality/auc", "prior/quality/cross_entropy", "prior/quality/skill_distance_1-1"):
        assert t in tags["scalars"]
    assert {"prior/reliability", "prior/floor"} <= set(tags["images"])
    want = prior_quality(tr.pset.family("prior").model, quality_snapshots(tr.heldout_domains[:2], tr.cfg.env))
    assert tr.prior_scores.brier == pytest.approx(want.brier, rel=1e-9)
    assert ea.Scalars("prior/quality/skill")[-1].value == pytest.approx(want.skill, rel=1e-5)


def test_monitor_zero_scores_nothing_and_trains_the_same_weights(tmp_path):
    a, b = _tiny_run(tmp_path / "a", monitor=0), _tiny_run(tmp_path / "b", monitor=2)
    a.fit_prior(), b.fit_prior()
    assert a.prior_scores is None and b.prior_scores is not None
    sa, sb = a.pset.family("prior").state_dict(), b.pset.family("prior").state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)


def test_evaluate_prior_and_its_report(tmp_path):
    from torchnav.errors import ConfigError
    from torchnav.evaluation import evaluate_prior

    tr = _tiny_run(tmp_path, monitor=0)
    tr.train()
    rep = evaluate_prior(tmp_path / "q")
    assert rep["floors"] == "the run's 3 held-out domains" and not rep["trained_on"]
    assert [m["name"] for m in rep["maps"]] == [d.name for d in tr.heldout_domains]
    want = prior_quality(tr.pset.family("prior").model, quality_snapshots(tr.heldout_domains, tr.cfg.env))
    assert rep["quality"]["brier"] == pytest.approx(want.brier, rel=1e-9)
    assert all(0 <= m["trust"] <= 1 for m in rep["maps"])
    other = evaluate_prior(tmp_path / "q", n=2, seed=0)  # seed 0's first floors are the prior's own
    assert other["floors"] == "2 office floors of seed 0" and other["trained_on"]
    text = format_report(rep)
    assert "Brier" in text and "distance to known" in text and tr.heldout_domains[0].name in text
    with pytest.raises(ConfigError, match="--n"):
        evaluate_prior(tmp_path / "q", n=0)
    with pytest.raises(ConfigError, match="--every"):
        evaluate_prior(tmp_path / "q", every=0)
