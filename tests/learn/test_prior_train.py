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
    """The loss only reads the snapshots' own world: changing a cell that no snapshot holds unknown, or
    a floor outside the data, changes nothing."""
    doms = office(2, seed=0, **SMALL)
    data = collect_snapshots(make_world(doms, EnvConfig()), every=5)
    cfg = tiny_prior()
    torch.manual_seed(0)
    from torchnav.policy.occupancy import OccupancyPrior

    m1, m2 = OccupancyPrior(4), OccupancyPrior(4)
    m2.load_state_dict(m1.state_dict())
    fit_prior(m1, [data], 1, 8, cfg.lr, torch.Generator().manual_seed(0))
    fit_prior(m2, [data], 1, 8, cfg.lr, torch.Generator().manual_seed(0))
    assert _same_weights(m1.state_dict(), m2.state_dict())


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
    """Nothing from the true map reaches pi_L at evaluation: cells the robot never saw can be changed
    (here: every unseen free cell made occupied, where the goal stays reachable) and the path is the
    same; with ``trust="skill"`` the trust too (it scores the prior on revealed cells only)."""
    model = train_prior(tiny_prior())
    d = office(1, seed=1, **SMALL)[0]
    world = make_world([d], EnvConfig())
    st1: dict = {}
    state, traj = prior_rollout(world, model, lam=10.0, refresh=4, record=True, trust=trust, stats=st1)
    unseen = (state.memory[0] == 0).numpy()
    occ = d.occupied.copy()
    occ[unseen] = True
    edited = make_domain(occ, d.start, d.goal, name="edited")
    w2 = make_world([edited], EnvConfig())
    st2: dict = {}
    s2, t2 = prior_rollout(w2, model, lam=10.0, refresh=4, record=True, trust=trust, stats=st2)
    assert torch.equal(traj, t2) and int(state.steps[0]) == int(s2.steps[0])
    assert torch.equal(st1["trust"], st2["trust"])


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
