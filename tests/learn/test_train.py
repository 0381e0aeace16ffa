"""Training runs: potentials' equivalences, determinism, resume, TensorBoard events, bad input (the run
file's configs: tests/learn/test_config.py)."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from torchnav.learn.config import DomainsConfig, LearnConfig, PoolSpec, TrainConfig
from torchnav.errors import ConfigError
from torchnav.learn.credit import delta_cost, field_at, vote_shares
from torchnav.policy.rollout import Rollout
from torchnav.learn.runs import load_checkpoint, prepare_run_dir
from torchnav.learn.episode import learning_episode
from torchnav.learn.genetic import evolve
from torchnav.learn.state import STAT_DTYPES, LearnerState
from torchnav.learn.train import Trainer, initial_learner, initial_pool
from torchnav.policy.rollout import pool_major

SMALL = dict(n=3, height=40, width=40)


def tiny(generations=2, **kw):
    pools = kw.pop("pools", (PoolSpec("supervised", "supervised"), PoolSpec("retrospective", "retrospective"), PoolSpec("classical", "classical")))
    return TrainConfig(
        name="tiny", generations=generations, train_domains=DomainsConfig(seed=0, **SMALL),
        heldout_domains=DomainsConfig(seed=1, n=2, height=40, width=40), eval_every=1, paths_every=1,
        learn=LearnConfig(capacity=16, active_size=8, min_life=20, n_new=3, n_mutate=3, n_crossover=2, beta=5.0,
                          p_add_term=0.3, n_action_mutate=2, keep_seeds=False, cover=None),
        pools=pools, **kw,
    )


def _world_and_pool(cfg):
    tr = Trainer(cfg, None, log=False)
    return tr, tr.world, tr.pool


def test_retrospective_with_M0_equals_classical():
    cfg = tiny(pools=(PoolSpec("classical", "classical"), PoolSpec("retro0", "retrospective", M0=0, dM=0)))
    tr, world, pool = _world_and_pool(cfg)
    # give both pools identical extra genes so credit is shared non-trivially
    gen = torch.Generator().manual_seed(0)
    tr.learner, _ = evolve(tr.learner, cfg.learn, gen, tr.allowed)
    p, st = tr.pool, tr.gene_stats
    row0 = lambda t: t[:1].expand_as(t).clone()  # noqa: E731
    same = replace(p, **{k: row0(getattr(p, k)) for k in ("alpha", "action", "weight", "alive", "active")})
    same_stats = replace(st, **{k: row0(getattr(st, k)) for k in STAT_DTYPES})
    out = learning_episode(world, tr.pset, LearnerState(same, same_stats), cfg, generation=0).pool
    assert torch.allclose(out.weight[0], out.weight[1], atol=1e-6)
    assert torch.equal(out.alive[0], out.alive[1])


def test_retrospective_with_huge_M_equals_the_final_map_potential():
    """With M longer than the episode, every step is credited at the end with the final memory map."""
    cfg = tiny(pools=(PoolSpec("retro", "retrospective", M0=10_000, dM=0),))
    cfg = replace(cfg, learn=replace(cfg.learn, w_min=-1e9))  # nobody dies mid-episode
    tr, world, pool = _world_and_pool(cfg)
    # expected: replay the same (fixed-weight) episode, record shares and states, settle at the end
    ro = Rollout(world, tr.pset, pool, "vote")
    steps = []
    while not bool(ro.state.done.all()):
        _, c, actions, _ = ro.decide()
        sh = vote_shares(c, pool.action, pool.alive, actions.view(1, -1))
        was = ~ro.state.done
        s = (ro.state.pos, ro.state.heading)
        ro.advance(actions)
        steps.append((sh[0], s, (ro.state.pos, ro.state.heading), was))
    final = ro.lower.dist_t
    rho0 = field_at(final, world.start, world.start_heading)
    want = torch.zeros(pool.shape[1], dtype=torch.float64)
    for sh, (p0, h0), (p1, h1), was in steps:
        dc = delta_cost(field_at(final, p0, h0), field_at(final, p1, h1), rho0) * was
        want += cfg.learn.beta * (sh.double() * dc[:, None]).sum(0)
    out = learning_episode(world, tr.pset, tr.learner, cfg, generation=0).pool
    assert torch.allclose((out.weight[0] - pool.weight[0]).double(), want, atol=1e-5)


def test_supervised_credit_sums_to_beta_per_successful_episode():
    # the supervised potential telescopes: sum of dC over a successful episode is rho(s0)/rho(s0) = 1,
    # so the naive pool gains exactly beta per domain in total
    cfg = tiny(pools=(PoolSpec("supervised", "supervised"),))
    cfg = replace(cfg, learn=replace(cfg.learn, w_min=-1e9))
    tr, world, pool = _world_and_pool(cfg)
    ep = learning_episode(world, tr.pset, tr.learner, cfg, generation=0)
    out, state = ep.pool, ep.state
    assert bool(state.success.all())
    gained = float((out.weight - pool.weight).sum())
    assert abs(gained - cfg.learn.beta * world.batch_size) < 1e-4


def test_same_seed_same_training_curve():
    h1 = Trainer(tiny(), None, log=False).train()
    h2 = Trainer(tiny(), None, log=False).train()
    strip = lambda h: [{k: v for k, v in m.items() if k not in ("robot_steps_per_s", "seconds")} for m in h]  # noqa: E731
    assert strip(h1) == strip(h2)


@pytest.mark.parametrize("elitist", [False, True])
def test_resume_equals_uninterrupted(tmp_path, elitist):
    """Also for an elitist run evaluated every generation, whose pools go back to their best (heavy new
    genes, action mutations): the best pool is in the checkpoint."""
    def heavy(n):
        c = tiny(n)
        return replace(c, frozen_every=1, elitist=True, learn=replace(c.learn, w0=5.0, n_action_mutate=2))

    cfg = heavy if elitist else tiny
    full = Trainer(cfg(3), tmp_path / "full", log=False)
    full.train()
    part = Trainer(cfg(2), tmp_path / "part", log=False)
    part.train()
    resumed = Trainer.resume(tmp_path / "part", cfg(3), log=False)
    assert resumed.generation == 2
    resumed.train()
    for k in ("alpha", "weight", "alive", "active", "action"):
        assert torch.equal(getattr(full.pool, k), getattr(resumed.pool, k)), k
    for k in STAT_DTYPES:
        assert torch.equal(getattr(full.gene_stats, k), getattr(resumed.gene_stats, k)), k
    strip = lambda h: [m["pools"] for m in h]  # noqa: E731
    assert strip(full.history) == strip(resumed.history)
    if elitist:  # pools were sent back, in the resumed generation too; none ends worse than it began
        reverted = [[v["reverted"] for v in m["pools"].values()] for m in full.history]
        assert any(reverted[1]) and any(reverted[2])
        start = full.history[0]["pools"]
        final = full.evaluate(full.train_domains)
        for name, r in final.items():
            assert r["summary"]["mean_cost"] <= start[name]["start"]["mean_cost"]


def test_tensorboard_events_are_written_and_readable(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tr = Trainer(tiny(2), tmp_path / "run")
    tr.train()
    ea = EventAccumulator(str(tmp_path / "run"), size_guidance={"images": 0, "histograms": 0, "tensors": 0})
    ea.Reload()
    tags = ea.Tags()
    for t in ("cost/mean/supervised", "cost/std/retrospective", "success/classical", "genes/live/supervised",
              "genes/active/supervised", "learn/M/retrospective", "learn/credit_pos/supervised", "learn/deviation_rate/classical",
              "perf/robot_steps_per_s", "heldout/mean/supervised"):
        assert t in tags["scalars"], t
    assert any(t.startswith("cost_domain/supervised/") for t in tags["scalars"])
    assert "genes/weights/supervised" in tags["histograms"]
    assert "paths/supervised" in tags["images"]
    assert [e.step for e in ea.Scalars("cost/mean/supervised")] == [0, 1]
    assert [e.value for e in ea.Scalars("learn/M/retrospective")] == [0, 2]
    assert any("genes/supervised" in t for t in tags["tensors"]) or "genes/supervised" in str(tags)


def test_existing_run_is_refused_and_checkpoints_are_checked(tmp_path):
    tr = Trainer(tiny(1), tmp_path / "r", log=False)
    tr.train()
    before = (tmp_path / "r" / "checkpoint.pt").read_bytes()
    with pytest.raises(ConfigError, match="already exists"):
        prepare_run_dir(tmp_path / "r", resume=False, overwrite=False)
    assert (tmp_path / "r" / "checkpoint.pt").read_bytes() == before
    with pytest.raises(ConfigError, match="differs from the checkpoint"):
        Trainer.resume(tmp_path / "r", replace(tiny(1), seed=5), log=False)
    (tmp_path / "t.pt").write_bytes(before[: len(before) // 3])
    with pytest.raises(ConfigError, match="truncated"):
        load_checkpoint(tmp_path / "t.pt")
    with pytest.raises(ConfigError, match="no run"):
        prepare_run_dir(tmp_path / "nothing", resume=True, overwrite=False)


def test_sequential_mode_runs_and_is_seeded():
    cfg = replace(tiny(1), mode="sequential")
    h1 = Trainer(cfg, None, log=False).train()
    h2 = Trainer(cfg, None, log=False).train()
    assert [m["pools"] for m in h1] == [m["pools"] for m in h2]


def test_initial_pool_is_naive_and_mature():
    cfg = tiny()
    tr = Trainer(cfg, None, log=False)
    learner = initial_learner(cfg, tr.pset, "cpu")
    pool, st = learner.pool, learner.stats
    assert torch.equal(pool.alive, initial_pool(cfg, tr.pset, "cpu").alive)
    assert pool.alive[:, :3].all() and not pool.alive[:, 3:].any()
    assert (st.age[:, :3] == cfg.learn.min_life).all() and (st.age[:, 3:] == 0).all()
    assert torch.equal(st.strength, pool.weight)  # the strength rule votes with its strengths
    assert len(pool_major([1, 2], 3)) == 6


def test_history_records_the_first_domains_path():
    tr = Trainer(tiny(1), None, log=False)
    m = tr.train_generation()
    for p, spec in enumerate(tr.cfg.pools):
        path = m["pools"][spec.name]["path0"]
        assert len(path) - 1 == round(m["pools"][spec.name]["costs"][0] * int(tr.world.pstar[p * 3]))  # length = |p|
        assert tuple(path[0]) == (*tr.train_domains[0].start, 2)


def test_deviations_count_the_steps_that_leave_the_naive_action():
    cfg = tiny(pools=(PoolSpec("supervised", "supervised"),))
    cfg = replace(cfg, learn=replace(cfg.learn, beta=0.0))  # weights fixed: the pool acts as built
    tr, world, pool = _world_and_pool(cfg)
    ep = learning_episode(world, tr.pset, tr.learner, cfg, generation=0)
    state, st = ep.state, ep.stats
    assert int(state.steps.sum()) > 0 and int(st.deviations[0]) == 0  # the naive seeds are pi_0
    # swap the seeds' left and right actions: every step where pi_0 turns is now a deviation
    swapped = replace(pool, action=pool.action.clone())
    swapped.action[:, 1], swapped.action[:, 2] = 2, 1
    st = learning_episode(world, tr.pset, tr.learner.replace(pool=swapped), cfg, generation=0).stats
    ro, turns = Rollout(world, tr.pset, swapped), 0
    while not bool(ro.state.done.all()):
        obs, _, actions, _ = ro.decide()
        turns += int(((obs.naive != 0) & ~ro.state.done).sum())
        ro.advance(actions)
    assert turns > 0 and int(st.deviations[0]) == turns


# ------------------------------------------------------------------------------------ elitist runs
def _sabotage(pool, p: int):
    """Pool ``p``'s genes each take the next action (forward -> left -> right -> forward): the robot circles."""
    action = pool.action.clone()
    action[p] = (action[p] + 1) % 3
    return replace(pool, action=action)


@pytest.mark.parametrize("elitist", [True, False])
def test_an_elitist_run_sends_a_pool_that_got_worse_back_to_its_best(tmp_path, elitist):
    """Generation 0 is evaluated (its frozen pool becomes the best); then pool 0 is broken by hand. With
    ``elitist`` the next frozen evaluation finds it worse and puts back, bit for bit, the best pool of
    generation 0 (pool 1 keeps its own, which was not worse); without, the broken pool goes on. The
    checkpoint and TensorBoard record the revert."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    pools = (PoolSpec("supervised", "supervised"), PoolSpec("retrospective", "retrospective"))
    cfg = replace(tiny(2, pools=pools), frozen_every=1, eval_every=0, elitist=elitist)
    tr = Trainer(cfg, tmp_path / "run")
    tr.train_generation()
    best0 = tr.best_pool
    tr.pool = _sabotage(tr.pool, 0)
    m = tr.train_generation()
    s, r = m["pools"]["supervised"], m["pools"]["retrospective"]
    assert s["frozen"]["mean_cost"] > s["best"]["mean_cost"] and s["best"]["generation"] in (-1, 0)
    fields_ = ("alpha", "action", "weight", "alive", "active")
    if elitist:
        assert s["reverted"] is True and r["reverted"] == (r["frozen"]["mean_cost"] > r["best"]["mean_cost"])
        for k in fields_:
            assert torch.equal(getattr(tr.pool, k)[0], getattr(best0, k)[0]), k
        assert torch.equal(tr.gene_stats.age[0], tr.best_stats.age[0])
        assert torch.equal(load_checkpoint(tmp_path / "run" / "checkpoint.pt")["pool"]["action"][0], best0.action[0])
        tr.logger.flush()
        ea = EventAccumulator(str(tmp_path / "run"))
        ea.Reload()
        assert [e.value for e in ea.Scalars("frozen/reverted/supervised")] == [0.0, 1.0]
        start = tr.history[0]["pools"]["supervised"]["start"]  # the initial pool, evaluated first
        assert [e.value for e in ea.Scalars("frozen/start/supervised")] == [pytest.approx(start["mean_cost"])]
        again = tr.evaluate(tr.train_domains)["supervised"]["summary"]["mean_cost"]
        assert again == s["best"]["mean_cost"]
    else:
        assert "reverted" not in s and "start" not in tr.history[0]["pools"]["supervised"]
        assert not torch.equal(tr.pool.action[0], best0.action[0])
