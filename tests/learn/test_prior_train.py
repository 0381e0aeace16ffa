"""Training the occupancy prior, and the runs that carry it (configs/transfer.toml, docs/model.md section 4b)."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from torchnav.errors import ConfigError
from torchnav.learn.config import from_dict, load_config
from torchnav.learn.prior import PriorConfig, collect_snapshots, fit_prior, train_prior
from torchnav.learn.runs import load_run
from torchnav.learn.train import Trainer
from torchnav.policy.planner import prior_rollout
from torchnav.world.domain import make_domain
from torchnav.world.env import EnvConfig, make_world
from torchnav.world.office import office
from torchnav.world.sets import DomainsConfig

from conftest import REPO

SMALL = dict(height=40, width=40)


def tiny_prior(**kw) -> PriorConfig:
    base = dict(domains=DomainsConfig(n=3, seed=0, **SMALL), channels=4, every=5, epochs=1, rounds=1, batch=8)
    base.update(kw)
    return PriorConfig(**base)


def tiny_run(tmp_path, name="t", **over):
    data = {
        "name": name, "generations": 1, "predicates": "transfer", "eval_every": 0, "frozen_every": 1, "paths_every": 0,
        "train_domains": {"n": 2, "seed": 0, "start": 50, **SMALL}, "heldout_domains": {"n": 2, "seed": 1, **SMALL},
        "prior": {"channels": 4, "every": 5, "epochs": 1, "batch": 8, "domains": {"n": 3, "seed": 0, **SMALL}},
        "learn": {"capacity": 8, "active_size": 8, "n_new": 1, "n_mutate": 1, "n_crossover": 0, "n_action_mutate": 0,
                  "keep_seeds": True, "gene_families": ["prior", "naive", "obstacle"], "loop_guard": True,
                  "beta": 1.0, "p_add_term": 0.3, "cover": False},
        "pools": [{"name": "supervised", "potential": "supervised", "seed_prior": True}],
    }
    for k, v in over.items():
        data[k] = v
    return from_dict(data)


def _same_weights(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


# ---------------------------------------------------------------------------------------- config
def test_transfer_config_parses_and_names_its_prior():
    cfg = load_config(REPO / "configs" / "transfer.toml")
    assert cfg.predicates == "transfer" and cfg.prior is not None
    assert cfg.heldout_domains.n == 200 and cfg.heldout_domains.seed == 1
    assert cfg.prior.domains.n >= 100 and all(p.seed_prior for p in cfg.pools)
    over = load_config(REPO / "configs" / "transfer.toml", ["prior.lam=3", "prior.domains.n=7"])
    assert over.prior.lam == 3.0 and over.prior.domains.n == 7


@pytest.mark.parametrize("data, field", [
    ({"predicates": "transfer"}, "prior"),
    ({"predicates": "paper", "pools": [{"seed_prior": True}]}, "pools.seed_prior"),
    ({"predicates": "transfer", "prior": {"lam": -1.0}}, "prior.lam"),
    ({"predicates": "transfer", "prior": {"trust": "often"}}, "prior.trust"),
    ({"predicates": "transfer", "prior": {"epochs": 0}}, "prior.epochs"),
    ({"predicates": "transfer", "prior": {"chanels": 4}}, "prior.chanels"),
    ({"predicates": "transfer", "prior": {"domains": {"n": -1}}}, "prior.domains.n"),
    ({"predicates": "transfer", "prior": {"augment": "rotate"}}, "prior.augment"),
    ({"predicates": "transfer", "prior": {"dilations": [1, 0]}}, "prior.dilations"),
    ({"predicates": "transfer", "prior": {"lines": 1}}, "prior.lines"),
    ({"predicates": "transfer", "prior": {"monitor": -1}}, "prior.monitor"),
    ({"predicates": "transfer", "prior": {"frontier": -1.0}}, "prior.frontier"),
    ({"predicates": "transfer", "prior": {"skill_cells": -1.0}}, "prior.skill_cells"),
    ({"predicates": "transfer", "prior": {"portfolio": ["cautious=0"]}}, "prior.portfolio"),
    ({"predicates": "transfer", "prior": {"portfolio": "lam=3"}}, "prior.portfolio"),
])
def test_bad_prior_settings_name_the_field(data, field):
    with pytest.raises(ConfigError) as e:
        from_dict(data)
    assert e.value.field == field


def test_the_planners_settings_reach_the_family_and_its_saved_spec(tmp_path):
    """``[prior] price`` and ``trust`` reach the family's planner, its spec (what a checkpoint keeps)
    and the family rebuilt from that spec (what ``torchnav eval`` runs); the defaults are not written."""
    from torchnav.policy.predicates import family_settings, predicate_set

    cfg = tiny_run(tmp_path, prior={"channels": 4, "trust": "skill", "price": "excess"})
    pset = cfg.predicate_set((40, 40))
    fam = pset.family("prior")
    assert (fam.trust, fam.price) == ("skill", "excess")
    world = make_world(office(1, seed=0, **SMALL), EnvConfig())
    assert fam.planner(world).trust_mode == "skill"
    again = predicate_set("transfer", 40, 40, settings=family_settings(pset.spec())).family("prior")
    assert (again.trust, again.price) == ("skill", "excess")
    plain = tiny_run(tmp_path).predicate_set((40, 40)).spec()
    assert all("trust" not in f and "price" not in f for f in plain["families"])


def test_a_run_with_a_portfolio_trains_and_its_checkpoint_keeps_it(tmp_path):
    """``[prior] portfolio`` reaches the family (its predicates in the pools' layout), a run trains with
    it, and the run read back has the same predicates (the checkpoint's spec keeps the plans)."""
    plans = ["cautious=3", "lam=3,price=excess"]
    cfg = tiny_run(tmp_path, prior={"channels": 4, "every": 5, "epochs": 1, "batch": 8, "trust": "skill",
                                    "domains": {"n": 3, "seed": 0, **SMALL}, "portfolio": plans})
    tr = Trainer(cfg, tmp_path / "p", log=False)
    tr.train()
    names = tr.pset.names
    assert "prior.plan[cautious=3][left]" in names and "prior.off[pi_L]" in names
    assert tr.pool.alpha.shape[-1] == len(names)
    run = load_run(tmp_path / "p")
    assert run.predicate_set((40, 40)).names == names
    assert run.predicate_set((40, 40)).family("prior").portfolio == tuple(plans)


# -------------------------------------------------------------------------------------- training
def test_snapshots_label_only_unknown_cells_inside_each_domain():
    doms = office(2, seed=0, **SMALL) + office(1, seed=0, height=30, width=36, start=2)  # one padded domain
    world = make_world(doms, EnvConfig())
    data = collect_snapshots(world, every=4)
    mem, goal, size, target, mask = data.batch(torch.arange(len(data)))
    assert mem.shape[1:] == (40, 40) and mask.shape == mem.shape
    assert bool((mem[mask] == 0).all())
    assert not bool(mask[data.robot == 2][:, 30:, :].any()) and not bool(mask[data.robot == 2][:, :, 36:].any())
    assert torch.equal(target, world.occupied[data.robot].float())


def test_reflect_mirrors_each_snapshot_within_its_own_domain():
    """A reflected snapshot is the snapshot of the reflected floor: memory, target and mask mirrored inside the
    domain's own extent (its padding stays at the right and bottom), the goal moved with them; twice is once
    never; a snapshot not drawn is untouched."""
    from torchnav.learn.prior import reflect

    doms = [office(1, seed=0, **SMALL)[0], office(1, seed=0, height=30, width=36)[0]]
    data = collect_snapshots(make_world(doms, EnvConfig()), every=9)
    idx = torch.tensor([0, int((data.robot == 1).nonzero()[0, 0])])
    mem, goal, size, target, mask = data.batch(idx)
    for axis in (1, 2):
        flip = torch.tensor([True, True])
        got = reflect(mem, goal, size, target, mask, flip, axis)
        for b in range(2):
            h, w = (int(x) for x in size[b])
            inner = (slice(0, h), slice(0, w))
            for t, g in zip((mem, target, mask), (got[0], got[3], got[4])):
                assert torch.equal(g[b][inner], t[b][inner].flip(axis - 1))
                assert torch.equal(g[b][h:], t[b][h:]) and torch.equal(g[b][:, w:], t[b][:, w:])
            extent = (h, w)[axis - 1]
            assert int(got[1][b, axis - 1]) == extent - 1 - int(goal[b, axis - 1])
            assert int(got[1][b, 2 - axis]) == int(goal[b, 2 - axis])
        back = reflect(*got, flip, axis)
        assert all(torch.equal(a, b) for a, b in zip(back, (mem, goal, size, target, mask)))
        same = reflect(mem, goal, size, target, mask, torch.tensor([False, False]), axis)
        assert all(torch.equal(a, b) for a, b in zip(same, (mem, goal, size, target, mask)))


@pytest.mark.parametrize("augment", ["mirror", "flips"])
def test_augmented_training_is_deterministic_and_differs_from_plain(augment):
    cfg = tiny_prior(epochs=1)
    a, b = train_prior(dataclasses.replace(cfg, augment=augment)), train_prior(dataclasses.replace(cfg, augment=augment))
    plain = train_prior(cfg)
    assert _same_weights(a.state_dict(), b.state_dict())
    assert not _same_weights(a.state_dict(), plain.state_dict())


def test_frontier_weights_by_hand_and_their_effect_on_training():
    """A 12 x 14 domain padded to 12 x 16 that knows one cell, (2, 3): the cells within FRONTIER_CELLS (8,
    Chebyshev) of it weigh 1 + frontier, the others 1, the padding's known cells count as nothing; and a
    frontier weight trains other weights than none."""
    from torchnav.learn.prior import FRONTIER_CELLS, frontier_weights
    from torchnav.policy.occupancy import OccupancyPrior

    mem = torch.zeros(1, 12, 16, dtype=torch.int8)
    mem[0, :, 14:] = 1  # the padding, known occupied in a memory
    mem[0, 2, 3] = -1
    w = frontier_weights(mem, torch.tensor([[12, 14]]), 3.0)[0]
    for r in range(12):
        for c in range(16):
            near = max(abs(r - 2), abs(c - 3)) <= FRONTIER_CELLS
            assert float(w[r, c]) == (4.0 if near else 1.0), (r, c)
    doms = office(1, seed=0, **SMALL)
    data = collect_snapshots(make_world(doms, EnvConfig()), every=5)

    def fit(frontier):
        m = OccupancyPrior(4)
        m.reset_parameters(torch.Generator().manual_seed(0))
        fit_prior(m, [data], 1, 4, 1e-2, torch.Generator().manual_seed(0), frontier=frontier)
        return m.state_dict()

    assert _same_weights(fit(3.0), fit(3.0)) and not _same_weights(fit(0.0), fit(3.0))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device (benchmarks/gpu.sh runs it on one)")
def test_the_prior_trains_on_cuda_as_on_the_cpu():
    """The same recipe on the GPU: snapshots on the device, each batch moved there; the weights within float
    tolerance of the CPU's (the convolutions' sums run in another order)."""
    cfg = tiny_prior(epochs=2, rounds=2)
    cpu, gpu = train_prior(cfg), train_prior(cfg, device="cuda")
    for k, v in cpu.state_dict().items():
        torch.testing.assert_close(gpu.state_dict()[k].cpu(), v, rtol=1e-3, atol=1e-4)


def test_train_prior_is_deterministic_and_learns():
    cfg = tiny_prior(epochs=3)
    losses = []
    a = train_prior(cfg, log=lambda tag, v, k: losses.append(v) if tag == "prior/loss" else None)
    b = train_prior(cfg)
    assert _same_weights(a.state_dict(), b.state_dict())
    assert losses[-1] < losses[0]
    c = train_prior(dataclasses.replace(cfg, seed=1))
    assert not _same_weights(a.state_dict(), c.state_dict())


def test_fit_prior_uses_only_the_given_floors_labels():
    """The loss reads a snapshot's world only where that snapshot holds the cell unknown inside its
    domain. Two identical networks (same initial weights, same shuffling seed) train bitwise the same on
    a world whose true map differs from the snapshots' own in every cell that no snapshot holds unknown
    (the cells each robot's every snapshot knows, seen or padding, inverted, and a floor of the world
    that no snapshot belongs to inverted whole); one changed cell that a snapshot holds unknown (a
    label) trains a different network."""
    from torchnav.learn.prior import Snapshots
    from torchnav.policy.occupancy import OccupancyPrior

    doms = office(2, seed=0, **SMALL) + office(1, seed=0, height=30, width=36, start=2)  # robot 2 padded
    world = make_world(doms + office(1, seed=0, start=3, **SMALL), EnvConfig())
    full = collect_snapshots(world, every=5)
    # each robot's later half only (a bigger set of cells known in all of them); robot 3: none at all
    keep = torch.zeros(len(full), dtype=torch.bool)
    for r in range(3):
        idx = (full.robot == r).nonzero()[:, 0]
        keep[idx[len(idx) // 2:]] = True
    mem, robot = full.memory[keep], full.robot[keep]
    assert set(robot.tolist()) == {0, 1, 2}
    known = torch.stack([(mem[robot == r] != 0).all(0) if r < 3 else torch.ones_like(mem[0], dtype=torch.bool)
                         for r in range(world.batch_size)])  # [D, H, W] no snapshot of robot r holds it unknown
    inside = ~world.outside()
    for r in range(3):  # seen cells of each domain's own grid change, not only padding
        assert int((known[r] & inside[r]).sum()) > 100 and bool((~known[r] & inside[r]).any())
    assert bool((known[2] & ~inside[2]).any())
    unlabelled = world.occupied.clone()
    unlabelled[known] = ~unlabelled[known]
    labelled = world.occupied.clone()
    r, c = ((mem[robot == 0][-1] == 0) & inside[0]).nonzero()[0].tolist()  # unknown in robot 0's last snapshot
    labelled[0, r, c] = ~labelled[0, r, c]

    init = OccupancyPrior(4)
    init.reset_parameters(torch.Generator().manual_seed(0))
    lr = tiny_prior().lr

    def trained(occupied: torch.Tensor) -> dict:
        m = OccupancyPrior(4)
        m.load_state_dict(init.state_dict())
        w = dataclasses.replace(world, occupied=occupied)  # Snapshots.batch reads occupied, goal and size
        fit_prior(m, [Snapshots(memory=mem, robot=robot, world=w)], 1, 8, lr, torch.Generator().manual_seed(0))
        return m.state_dict()

    base = trained(world.occupied)
    assert not _same_weights(base, init.state_dict())
    assert _same_weights(trained(unlabelled), base)
    assert not _same_weights(trained(labelled), base)


# ------------------------------------------------------------------------------ runs that carry it
def test_run_trains_saves_and_reloads_its_prior(tmp_path):
    cfg = tiny_run(tmp_path)
    tr = Trainer(cfg, tmp_path / "t", log=True)
    tr.train()
    ck = torch.load(tmp_path / "t" / "checkpoint.pt", weights_only=False)
    assert ck["prior_ready"] and ck["prior"] is not None
    trained = tr.pset.family("prior").state_dict()
    assert _same_weights(ck["prior"], trained)
    run = load_run(tmp_path / "t")
    pset = run.predicate_set((40, 40))
    assert _same_weights(pset.family("prior").state_dict(), trained)
    # the prior is trained from [prior.domains] alone: other held-out floors give the same network
    other = Trainer(dataclasses.replace(cfg, heldout_domains=DomainsConfig(n=3, seed=7, **SMALL)), None, log=False)
    other.fit_prior()
    assert _same_weights(other.pset.family("prior").state_dict(), trained)
    # resuming does not train it again
    res = Trainer.resume(tmp_path / "t", dataclasses.replace(cfg, generations=2), log=False)
    assert res.prior_ready and _same_weights(res.pset.family("prior").state_dict(), trained)
    # a run may reuse it (prior.load)
    reuse = Trainer(dataclasses.replace(cfg, prior=dataclasses.replace(cfg.prior, load=str(tmp_path / "t"))), None, log=False)
    reuse.fit_prior()
    assert _same_weights(reuse.pset.family("prior").state_dict(), trained)


def test_prior_load_from_a_run_without_one_is_refused(tmp_path):
    from torchnav.learn.config import from_dict as fd

    plain = fd({"name": "plain", "generations": 1, "eval_every": 0, "frozen_every": 0, "paths_every": 0,
                "train_domains": {"n": 1, **SMALL}, "heldout_domains": {"n": 0},
                "learn": {"capacity": 3, "active_size": 3, "n_new": 0, "n_mutate": 0, "n_crossover": 0,
                          "n_action_mutate": 0}})
    Trainer(plain, tmp_path / "plain", log=False).train()
    cfg = tiny_run(tmp_path)
    cfg = dataclasses.replace(cfg, prior=dataclasses.replace(cfg.prior, load=str(tmp_path / "plain")))
    with pytest.raises(ConfigError, match="no trained prior"):
        Trainer(cfg, None, log=False).fit_prior()


@pytest.mark.parametrize("trust", ["always", "skill"])
def test_an_unseen_change_of_the_floor_changes_nothing(trust):
    """Nothing from the true map reaches pi_L at evaluation: after an episode on a full-size office floor,
    every cell the robot never saw (unknown in its final memory) inverted, free <-> occupied, gives the
    same path, the same trust and, with ``trust="skill"``, the same skill. The shipped settings: the
    transfer run's network (its ``[prior]`` channels, dilations, lines) and planner (lam, refresh,
    price, skill_range); the weights are random from a fixed generator, as the invariance holds for any
    weights (generator 2: with ``trust="always"`` its prior moves pi_L off pi_0's action, asserted; with
    ``trust="skill"`` its negative skill drops the trust to 0 after the first scored refresh, so that
    case checks the trust and skill bookkeeping more than the priced search).

    The inverted floor is a valid domain: the robot's path lies on cells it saw free, which the
    inversion keeps, so start and goal stay connected whenever the first episode reached the goal
    (asserted). The world's step cap, ``ceil(cap_factor * |p*|)``, does come from the true map (the
    inversion can open shortcuts and shorten ``|p*|``), so both episodes must end at the goal before
    their caps (asserted) for the paths to be comparable."""
    from torchnav.policy.occupancy import OccupancyPrior

    cfg = load_config(REPO / "configs" / "transfer.toml").prior
    assert (cfg.channels, tuple(cfg.dilations), cfg.lines, cfg.lam, cfg.refresh, cfg.price, tuple(cfg.skill_range)) == (
        24, (1, 2, 4, 8), True, 10.0, 8, "absolute", (0.1, 0.25))
    model = OccupancyPrior(cfg.channels, cfg.dilations, cfg.lines)
    model.reset_parameters(torch.Generator().manual_seed(2))
    model.eval()
    d = office(1, seed=1)[0]  # 100 x 100

    def run(dom):
        world = make_world([dom], EnvConfig())
        stats: dict = {}
        state, traj = prior_rollout(world, model, lam=cfg.lam, refresh=cfg.refresh, record=True, price=cfg.price,
                                    trust=trust, stats=stats, skill_range=cfg.skill_range)
        assert bool(state.success[0]) and int(state.steps[0]) < int(world.cap[0])
        return world, state, traj, stats

    world, state, traj, st1 = run(d)
    unseen = ((state.memory[0] == 0) & ~world.outside()[0]).numpy()
    occ = d.occupied.copy()
    occ[unseen] = ~occ[unseen]
    assert unseen.sum() > 0.5 * unseen.size and (occ & ~d.occupied).any() and (~occ & d.occupied).any()
    edited = make_domain(occ, d.start, d.goal, name="inverted", start_heading=d.start_heading)
    _, s2, t2, st2 = run(edited)
    assert traj.shape == t2.shape and torch.equal(traj, t2) and int(state.steps[0]) == int(s2.steps[0])
    assert torch.equal(state.memory, s2.memory)
    for k in ("trust", "deviations", "fallbacks"):
        assert torch.equal(st1[k], st2[k]), k
    if trust == "always":
        assert int(st1["deviations"][0]) > 0  # the prior moved the plan: pi_L is not pi_0 here
    else:
        torch.testing.assert_close(st1["skill"], st2["skill"], rtol=0, atol=0, equal_nan=True)


def test_learning_episodes_run_the_guarded_policy_when_asked(tmp_path):
    """learn.loop_guard puts the policy's loop guard in the learning episodes: a pool that only turns
    left would spin until the step cap; guarded, its learning episode ends at the goal."""
    from dataclasses import replace

    from torchnav.learn.episode import LearningEpisode, learner_of, learning_episode
    from torchnav.learn.rules import make_rule
    from torchnav.policy.genes import empty_pool

    cfg = tiny_run(tmp_path)
    tr = Trainer(cfg, None, log=False)
    tr.fit_prior()
    P, G, n = tr.pool.shape
    spin = empty_pool(P, G, tr.pset.spec())
    alpha = spin.alpha.clone()
    alpha[:, 0, tr.pset.index("heading[north]")] = 1.0
    alpha[:, 1, tr.pset.index("heading[east]")] = 1.0
    alpha[:, 2, tr.pset.index("heading[south]")] = 1.0
    alpha[:, 3, tr.pset.index("heading[west]")] = 1.0
    alive = torch.zeros(P, G, dtype=torch.bool)
    alive[:, :4] = True
    spin = replace(spin, alpha=alpha, action=torch.ones(P, G, dtype=torch.int64), weight=torch.ones(P, G),
                   alive=alive, active=alive.clone())
    spin = learner_of(spin, make_rule(cfg.learn), age=1000)
    for guard in (False, True):
        c = dataclasses.replace(cfg, learn=dataclasses.replace(cfg.learn, loop_guard=guard, n_new=0, n_mutate=0,
                                                               keep_seeds=False, beta=0.0))
        ep = LearningEpisode(tr.world, tr.pset, spin, c, 0)
        assert ep.rollout.guard is guard
        res = learning_episode(tr.world, tr.pset, spin, c, 0)
        assert bool(res.state.success.all()) is guard


def test_loop_guard_option_is_checked():
    with pytest.raises(ConfigError) as e:
        from_dict({"learn": {"loop_guard": "yes"}})
    assert e.value.field == "learn.loop_guard"
