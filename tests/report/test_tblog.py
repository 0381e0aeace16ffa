"""The run's TensorBoard events (:mod:`torchnav.report.tblog`): what a generation logs, read back from
the event files with TensorBoard's own reader; the config as text, hparams and config.json; the paths
image; ``purge_step`` dropping the events of a generation logged again after a resume."""

from __future__ import annotations

import json

import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from torchnav.policy.genes import GenePool
from torchnav.report.tblog import RunLogger


def _pool() -> GenePool:
    """One pool of 3 slots over 2 predicates: two live genes of weights 0.5 and 2, one empty slot."""
    alpha = torch.tensor([[[1.0, 0.0], [0.0, -1.0], [0.0, 0.0]]])
    return GenePool(alpha=alpha, action=torch.tensor([[0, 2, 0]]), weight=torch.tensor([[0.5, 2.0, 1.0]]),
                    alive=torch.tensor([[True, True, False]]), active=torch.tensor([[True, False, False]]), spec={})


def _generation(g: int, mean: float, **extra) -> dict:
    s = {"mean_cost": mean, "std_cost": 0.25, "min_cost": 1.0, "max_cost": 2.0, "success_rate": 0.5,
         "costs": [1.0, 2.0], "live": 2, "active": 1, "M": 7, "credit_pos": 0.75, "credit_neg": -0.5, **extra}
    return {"generation": g, "robot_steps_per_s": 1000.0, "seconds": 3.5, "pools": {"sup": s}}


def _read(run_dir) -> EventAccumulator:
    ea = EventAccumulator(str(run_dir), size_guidance={"scalars": 0, "tensors": 0, "images": 0})
    ea.Reload()
    return ea


def test_a_generation_logs_its_numbers_under_the_documented_tags(tmp_path):
    log = RunLogger(tmp_path)
    log.log_config({"name": "t", "generations": 2, "learn": {"beta": 10.0}, "pools": [{"name": "sup", "potential": "supervised"}]})
    m = _generation(0, 1.5, deviation_rate=0.125, heldout={"mean_cost": 1.75, "success_rate": 1.0},
                    frozen={"mean_cost": 1.25, "success_rate": 1.0}, best={"mean_cost": 1.2}, reverted=True, covered=3)
    log.log_generation(m, _pool(), ["a", "b"], ["sup"], ["d0", "d1"])
    log.close()
    ea = _read(tmp_path)
    want = {"cost/mean/sup": 1.5, "cost/std/sup": 0.25, "cost/min/sup": 1.0, "cost/max/sup": 2.0, "success/sup": 0.5,
            "cost_domain/sup/d0": 1.0, "cost_domain/sup/d1": 2.0, "genes/live/sup": 2, "genes/active/sup": 1,
            "learn/M/sup": 7, "learn/credit_pos/sup": 0.75, "learn/credit_neg/sup": -0.5,
            "learn/deviation_rate/sup": 0.125, "heldout/mean/sup": 1.75, "heldout/success/sup": 1.0,
            "frozen/mean/sup": 1.25, "frozen/success/sup": 1.0, "frozen/best/sup": 1.2, "frozen/reverted/sup": 1.0,
            "keyed/covered/sup": 3, "perf/robot_steps_per_s": 1000.0, "perf/seconds_per_generation": 3.5}
    assert set(ea.Tags()["scalars"]) == set(want)
    for tag, v in want.items():
        (ev,) = ea.Scalars(tag)
        assert (ev.step, ev.value) == (0, pytest.approx(v)), tag
    (h,) = ea.Histograms("genes/weights/sup")  # the live genes' weights only: 0.5 and 2
    assert (h.histogram_value.num, h.histogram_value.min, h.histogram_value.max, h.histogram_value.sum) == (2, 0.5, 2.0, 2.5)
    texts = set(ea.Tags()["tensors"])
    assert {"config/text_summary", "genes/sup/text_summary"} <= texts
    assert json.loads((tmp_path / "config.json").read_text())["learn"] == {"beta": 10.0}
    assert (tmp_path / "hparams").is_dir()


def test_a_generation_without_the_optional_parts_logs_only_the_rest(tmp_path):
    log = RunLogger(tmp_path)
    log.log_generation(_generation(0, 1.5), _pool(), ["a", "b"], ["sup"], ["d0", "d1"])
    log.close()
    tags = set(_read(tmp_path).Tags()["scalars"])
    assert not any(t.startswith(("heldout/", "frozen/", "keyed/", "learn/deviation_rate")) for t in tags)
    assert "cost/mean/sup" in tags


def test_a_resumed_run_drops_the_events_from_its_purge_step_on(tmp_path):
    """Generations 0 and 1 logged, the run died before checkpointing 1: resumed with purge_step 1, the
    new generation 1 replaces the old one (no duplicate point)."""
    first = RunLogger(tmp_path)
    for g, mean in ((0, 2.0), (1, 1.8)):
        first.log_generation(_generation(g, mean), _pool(), ["a", "b"], ["sup"], ["d0", "d1"])
    first.close()
    again = RunLogger(tmp_path, purge_step=1)
    again.log_generation(_generation(1, 1.6), _pool(), ["a", "b"], ["sup"], ["d0", "d1"])
    again.close()
    assert [(e.step, e.value) for e in _read(tmp_path).Scalars("cost/mean/sup")] == [(0, 2.0), (1, pytest.approx(1.6))]


def test_the_paths_image_is_one_panel_per_domain(tmp_path):
    from torchnav.world.maps import parse_ascii

    doms = [parse_ascii("S...G", name="a"), parse_ascii("S.G", name="b")]
    traj = torch.tensor([[[0, 0, 2], [0, 0, 2]], [[0, 0, 1], [0, 0, 1]], [[0, 1, 1], [0, 1, 1]]])  # [T + 1, B, 3]
    log = RunLogger(tmp_path)
    log.log_paths(doms, {"sup": {"trajectory": traj, "domains": [{"cost": 1.0}, {"cost": 1.5}]}}, 4)
    log.close()
    (img,) = _read(tmp_path).Images("paths/sup")
    assert img.step == 4 and img.width > 1.5 * img.height  # two 4 x 4 inch panels side by side
