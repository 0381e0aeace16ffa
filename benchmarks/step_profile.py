"""Where a training step's time goes: each phase of the learning episode, in milliseconds and in torch
calls per batch step, and the compiled (numba) kernels' share.

The trainer runs ``--warmup`` generations of the config (kernels compiled, the pools past their first
generation); then one learning episode of the next generation is driven phase by phase
(:class:`torchnav.learn.episode.LearningEpisode`, the loop of :func:`~torchnav.learn.episode.learning_episode`)
twice from the same state: once timed, once counting the torch calls each phase makes (a
``TorchFunctionMode``: every torch function and tensor method called from Python, attribute reads
such as ``.shape`` excluded). The episode is deterministic, so both passes run the same steps. The
compiled kernels are timed by wrapping them where the library calls them: the freespace field repair
(``torchnav.world.kernels.update_batch*``) and the dead-end search (``predicate_kernels.deadend_batch*``).

``torch_us_per_call`` is the step's time outside the compiled kernels divided by its torch calls: the
framework's cost per small operation, which is what a fused step would remove. Prints one JSON object.

    python benchmarks/step_profile.py [--config configs/paper.toml] [--warmup 1] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import Counter
from dataclasses import replace

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import torch  # noqa: E402
from torch.overrides import TorchFunctionMode  # noqa: E402

torch.set_num_threads(1)

from pathlib import Path  # noqa: E402

from torchnav.learn.config import load_config  # noqa: E402
from torchnav.learn.episode import LearningEpisode  # noqa: E402
from torchnav.learn.train import Trainer  # noqa: E402
from torchnav.policy import predicate_kernels  # noqa: E402
from torchnav.world import kernels  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PHASES = ("decide", "guard_cycles", "successors", "cover_now", "credit_shares", "advance", "settle", "update_genes")
KERNELS = {"field_repair": (kernels, ("update_batch", "update_batch_serial")),
           "deadend": (predicate_kernels, ("deadend_batch", "deadend_batch_serial"))}


class CallCounter(TorchFunctionMode):
    """Counts the torch calls made from Python, by the phase named in :attr:`phase` (None: not counted)."""

    def __init__(self):
        super().__init__()
        self.phase = None
        self.calls: Counter = Counter()

    def __torch_function__(self, func, types, args=(), kwargs=None):
        if self.phase is not None and getattr(func, "__name__", "") != "__get__":
            self.calls[self.phase] += 1
        return func(*args, **(kwargs or {}))


def _timed_kernels(seconds: Counter):
    """Wrap the compiled kernels in their modules so that their wall time adds to ``seconds``; returns
    the originals (to put back)."""
    saved = []
    for name, (mod, fns) in KERNELS.items():
        for fn in fns:
            orig = getattr(mod, fn)

            def timed(*a, _orig=orig, _name=name):
                t = time.perf_counter()
                out = _orig(*a)
                seconds[_name] += time.perf_counter() - t
                return out

            saved.append((mod, fn, orig))
            setattr(mod, fn, timed)
    return saved


def run_episode(tr: Trainer, on_phase) -> tuple[int, int]:
    """One learning episode of ``tr``'s next generation from its current pools (the trainer is left as it
    was), each phase called through ``on_phase(name, thunk)``; returns ``(batch steps, robot steps)``."""
    cfg = tr.cfg
    cut = tr.pool.keyed is not None
    if tr._views is None and cut:
        from torchnav.policy.keys import view_hash_map
        tr._views = view_hash_map(tr.world)
    ep = LearningEpisode(tr.world, tr.pset, tr.learner, cfg, tr.generation,
                         max_len=tr.best_len.reshape(-1) if cut else None, views=tr._views)
    learner = ep.start
    while not ep.finished():
        step = on_phase("decide", lambda: ep.decide(learner))
        on_phase("guard_cycles", lambda: ep.guard_cycles(step))
        succ = on_phase("successors", lambda: ep.successors(step))
        learner, step = on_phase("cover_now", lambda: ep.cover_now(learner, step, succ))
        learner, shares = on_phase("credit_shares", lambda: ep.credit_shares(learner, step))
        on_phase("advance", lambda: ep.advance(step))
        dw = on_phase("settle", lambda: ep.settle(learner, step, succ, shares))
        learner = on_phase("update_genes", lambda: ep.update_genes(learner, dw, step))
    return ep.steps, int(ep.rollout.state.steps.sum())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=str(ROOT / "configs" / "paper.toml"))
    ap.add_argument("--warmup", type=int, default=1, help="generations trained before the profiled episode (default 1)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config value")
    args = ap.parse_args()
    cfg = load_config(args.config, args.set)
    cfg = replace(cfg, eval_every=0, frozen_every=0, paths_every=0, elitist=False,
                  heldout_domains=replace(cfg.heldout_domains, n=0), mode="batch")
    tr = Trainer(cfg, None, log=False)
    for _ in range(args.warmup):
        tr.train_generation()

    wall: Counter = Counter()

    def timed(name, thunk):
        t = time.perf_counter()
        out = thunk()
        wall[name] += time.perf_counter() - t
        return out

    compiled: Counter = Counter()
    saved = _timed_kernels(compiled)
    try:
        steps, robot_steps = run_episode(tr, timed)
    finally:
        for mod, fn, orig in saved:
            setattr(mod, fn, orig)

    counter = CallCounter()

    def counted(name, thunk):
        counter.phase = name
        try:
            return thunk()
        finally:
            counter.phase = None

    with counter:
        steps2, _ = run_episode(tr, counted)
    assert steps2 == steps, "the profiled episode is not deterministic"

    total_s = sum(wall.values())
    calls = sum(counter.calls.values())
    per = lambda x: round(1000 * x / steps, 3)  # noqa: E731
    out = {
        "benchmark": "step_profile", "config": str(args.config), "overrides": args.set, "generation": tr.generation,
        "robots": tr.world.batch_size, "batch_steps": steps, "robot_steps": robot_steps,
        "robot_steps_per_s": round(robot_steps / total_s),
        "ms_per_step": {**{p: per(wall[p]) for p in PHASES}, "total": per(total_s)},
        "torch_calls_per_step": {**{p: round(counter.calls[p] / steps, 1) for p in PHASES}, "total": round(calls / steps, 1)},
        "compiled_ms_per_step": {k: per(compiled[k]) for k in KERNELS},
        "torch_us_per_call": round(1e6 * (total_s - sum(compiled.values())) / max(1, calls), 2),
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
