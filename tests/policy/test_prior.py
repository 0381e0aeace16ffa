"""The learned occupancy prior (policy/occupancy.py), pi_L alone with it (policy/planner.py) and the
``prior`` predicate family (docs/model.md, section 4b). The planner's own search, twins and trust are
tested in tests/world/test_dial.py."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import edited_on_path, random_domain
from torchnav.errors import ConfigError
from torchnav.policy.observation import make_observation
from torchnav.policy.predicates import Prior, predicate_set
from torchnav.policy.occupancy import OccupancyPrior, prior_features
from torchnav.policy.planner import prior_rollout
from torchnav.world.dial import TRUSTS, PriorView
from torchnav.world.env import EnvConfig, make_world, reset, step
from torchnav.world.office import office
from torchnav.world.planning import MemoryField, naive_rollout

DR, DC = (-1, 0, 1, 0), (0, 1, 0, -1)


def _model(seed=0, channels=8, lines=False):
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return OccupancyPrior(channels, lines=lines).eval()


# -------------------------------------------------------------------------------------- the model
def test_prior_features_shapes_and_values():
    mem = torch.tensor([[[-1, 0], [1, 0]]], dtype=torch.int8)
    x = prior_features(mem, torch.tensor([[1, 1]]), torch.tensor([[2, 2]]))
    assert x.shape == (1, 6, 2, 2)
    assert torch.equal(x[0, 0], torch.tensor([[1.0, 0], [0, 0]]))  # free
    assert torch.equal(x[0, 1], torch.tensor([[0.0, 0], [1, 0]]))  # occupied
    assert torch.equal(x[0, 2], torch.tensor([[0.0, 1], [0, 1]]))  # unknown
    assert torch.equal(x[0, 3], torch.tensor([[0.0, 0], [0.5, 0.5]]))  # row / H
    assert torch.equal(x[0, 4], torch.tensor([[0.5, 0.5], [0, 0]]))  # (goal row - row) / H
    assert torch.equal(x[0, 5], torch.tensor([[0.5, 0], [0.5, 0]]))  # (goal col - col) / W


def test_line_features_are_each_rows_and_columns_known_and_occupied_shares():
    """By hand, a 3 x 3 domain padded to 3 x 4: row 0 knows 2 of its 3 cells, 1 of them a wall; the padding
    counts neither as known nor in the extent; every channel is 0 outside the domain."""
    mem = torch.tensor([[[-1, 1, 0, 1], [0, 0, 0, 1], [1, 1, 1, 1]]], dtype=torch.int8)
    x = prior_features(mem, torch.tensor([[2, 0]]), torch.tensor([[3, 3]]), lines=True)
    assert x.shape == (1, 10, 3, 4)
    inside = torch.tensor([[1.0, 1, 1, 0]] * 3)
    rk, ro, ck, co = x[0, 6:]
    assert torch.allclose(rk, torch.tensor([[2 / 3], [0.0], [1.0]]) * inside)
    assert torch.allclose(ro, torch.tensor([[1 / 2], [0.0], [1.0]]) * inside)
    assert torch.allclose(ck, torch.tensor([[2 / 3, 2 / 3, 1 / 3, 0]]).expand(3, 4) * inside)
    assert torch.allclose(co, torch.tensor([[1 / 2, 1.0, 1.0, 0]]).expand(3, 4) * inside)
    assert torch.equal(x[:, :6], prior_features(mem, torch.tensor([[2, 0]]), torch.tensor([[3, 3]])))


def test_occupancy_is_exact_on_known_cells_and_in_unit_range():
    world = make_world(office(2, seed=3, height=40, width=48), EnvConfig())
    state, _ = reset(world)
    q = _model().occupancy(state.memory, world.goal, world.size)
    assert q.shape == state.memory.shape and q.dtype == torch.float32
    assert bool(((q >= 0) & (q <= 1)).all())
    assert bool((q[state.memory == 1] == 1).all()) and bool((q[state.memory == -1] == 0).all())


def test_prior_rejects_bad_settings():
    with pytest.raises(ConfigError, match="channels"):
        OccupancyPrior(0)
    with pytest.raises(ConfigError, match="lam"):
        Prior(lam=-1.0)
    with pytest.raises(ConfigError, match="refresh"):
        Prior(refresh=0)
    with pytest.raises(ConfigError, match="reach"):
        Prior(reach=0)
    with pytest.raises(ConfigError, match="prior.trust"):
        Prior(trust="sometimes")


# ------------------------------------------------------------------------------------ the planner
def test_planner_with_lam_zero_is_pi0_step_for_step():
    world = make_world(office(4, seed=2, height=40, width=40), EnvConfig())
    s1, t1 = naive_rollout(world, record=True)
    s2, t2 = prior_rollout(world, _model(), lam=0.0, refresh=3, record=True)
    assert torch.equal(t1, t2) and torch.equal(s1.steps, s2.steps)


def test_planner_arrives_wherever_pi0_does_with_any_weights():
    """Every unknown cell keeps a finite price, so a path exists on the memory wherever pi_0 has one;
    random networks and a large lam still arrive on every floor (and on a floor edited to block the
    naive path)."""
    doms = office(3, seed=4, height=50, width=50)
    world = make_world(doms, EnvConfig())
    s0, t0 = naive_rollout(world, record=True)
    assert bool(s0.success.all())
    # an edited floor: block a corridor cell of pi_0's path that keeps the goal reachable
    world = make_world(doms + [edited_on_path(doms[0], t0[:, 0])], EnvConfig())
    for seed in range(3):
        for lam in (1.0, 10.0, 100.0):
            for trust in TRUSTS:
                state, _ = prior_rollout(world, _model(seed), lam=lam, refresh=4, trust=trust)
                assert bool(state.success.all()), (seed, lam, trust)


# --------------------------------------------------------------------------------- the family
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), steps=st.integers(0, 12))
def test_prior_family_values_are_predicates(seed, steps):
    rng = np.random.default_rng(seed)
    doms = [random_domain(rng, 10, 12, 0.2, name=f"r{i}") for i in range(2)]
    world = make_world(doms, EnvConfig())
    pset = predicate_set("transfer", 10, 12, settings={"prior": {"channels": 4, "lam": 10.0, "refresh": 2, "reach": 3}})
    state, seen = reset(world)
    lower = MemoryField(world, state)
    inputs = pset.inputs(world)
    for _ in range(steps):
        state, seen = step(world, state, torch.from_numpy(rng.integers(0, 3, 2)))
        lower.update(seen)
    obs = make_observation(world, state, lower, inputs=inputs)
    b = pset(obs)
    sl = pset.slices["prior"]
    fam = b[:, sl]
    assert fam.shape == (2, 6)
    assert bool(((b >= -1) & (b <= 1)).all())
    assert torch.equal((fam[:, :3] == 1).sum(1), torch.ones(2, dtype=torch.int64))  # one action is pi_L's
    assert list(inputs) == ["prior"] and isinstance(obs.inputs["prior"], PriorView)
    assert torch.equal(fam[:, :3].argmax(1), obs.inputs["prior"].action)
    # the occupancy predicates by hand: the mean q over the reach cells ahead (off the grid: 1)
    q = obs.inputs["prior"].q
    for i in range(2):
        r, c = obs.pos[i].tolist()
        h = int(obs.heading[i])
        vals = [float(q[i, r + DR[h] * k, c + DC[h] * k]) if 0 <= r + DR[h] * k < 10 and 0 <= c + DC[h] * k < 12 else 1.0
                for k in range(1, 4)]
        assert fam[i, 3].item() == pytest.approx(2 * np.mean(vals) - 1, abs=1e-6)


def test_prior_family_weights_are_in_the_state_dict_and_resize_keeps_them():
    pset = predicate_set("transfer", 20, 20, settings={"prior": {"channels": 4, "lam": 5.0, "refresh": 2, "reach": 3}})
    keys = [k for k in pset.state_dict() if k.startswith("families.prior.model.")]
    assert keys
    with torch.no_grad():
        for p in pset.family("prior").parameters():
            p.add_(0.5)
    big = pset.resized(30, 40)
    assert (big.H, big.W) == (30, 40) and big.settings() == pset.settings()
    # the same families and settings; only the map size of the size-dependent ones (distance) changes
    assert big.spec()["families"] == [dict(f, H=30, W=40) if "H" in f else f for f in pset.spec()["families"]]
    for k, v in pset.family("prior").state_dict().items():
        assert torch.equal(big.family("prior").state_dict()[k], v)
    assert big.family("prior").lam == 5.0 and big.family("prior").refresh == 2


def test_transfer_preset_has_no_floor_specific_predicates():
    pset = predicate_set("transfer", 100, 100, settings={"prior": {"channels": 4, "lam": 10.0, "refresh": 4, "reach": 5}})
    assert list(pset.slices) == ["heading", "naive", "prior", "deadend", "distance", "obstacle"]
    assert pset.n == 4 + 3 + 6 + 1 + 1 + 3


@pytest.mark.parametrize("lines", [False, True])
def test_a_padded_domain_gets_the_same_prior_and_path_as_alone(lines):
    """A domain's q inside its own grid, and pi_L's path, do not depend on the batch it is padded into
    (odd sizes included: the network upsamples by exactly 2 and crops; the line features count only the
    domain's own cells)."""
    model = _model(3, lines=lines)
    small = office(1, seed=6, height=37, width=45)[0]
    big = office(1, seed=6, height=60, width=64, start=1)[0]
    alone = make_world([small], EnvConfig())
    batch = make_world([small, big], EnvConfig())
    s1, _ = reset(alone)
    s2, _ = reset(batch)
    q1 = model.occupancy(s1.memory, alone.goal, alone.size)[0]
    q2 = model.occupancy(s2.memory, batch.goal, batch.size)[0, :37, :45]
    assert torch.allclose(q1, q2, atol=1e-5)
    _, t1 = prior_rollout(alone, model, lam=10.0, refresh=4, record=True)
    _, t2 = prior_rollout(batch, model, lam=10.0, refresh=4, record=True)
    n = t1.shape[0]
    assert torch.equal(t1[:, 0], t2[:n, 0]) and bool((t2[n:, 0] == t2[n - 1, 0]).all())


def test_a_maps_occupancy_is_the_same_in_any_batch():
    """Exactly, for maps of one size: alone (a batch of one), and in batches of 2 to 40 with other
    companions (the CPU convolutions alone give a single map, and 16 or more, another last bit)."""
    model = _model(4)
    world = make_world(office(40, seed=8, height=40, width=40), EnvConfig())
    state, _ = reset(world)
    mem, goal, size = state.memory, world.goal, world.size
    alone = torch.cat([model.occupancy(mem[i : i + 1], goal[i : i + 1], size[i : i + 1]) for i in range(40)])
    for n in (2, 5, 8, 9, 16, 17, 40):
        assert torch.equal(model.occupancy(mem[:n], goal[:n], size[:n]), alone[:n]), n
    order = torch.randperm(40, generator=torch.Generator().manual_seed(0))
    assert torch.equal(model.occupancy(mem[order], goal[order], size[order]), alone[order])
    assert torch.equal(model.occupancy(mem[:7], goal[:7]), alone[:7])  # size given or implied: the same here


def test_the_prior_pool_is_the_learned_planner_alone_and_shares_its_planner():
    """``genes.prior_pool`` run as a gene pool (beside another pool, one batch, the planner shared by
    the twins) takes exactly pi_L's guarded path: ``torchnav eval`` runs the planner-alone row so."""
    from torchnav.policy.genes import cat_pools, naive_pool, prior_pool
    from torchnav.policy.rollout import evaluate_pools

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(6)
        pset = predicate_set("transfer", 40, 40, settings={"prior": {"channels": 4, "lam": 10.0, "refresh": 3, "reach": 3}})
    fam = pset.family("prior")
    doms = office(4, seed=11, height=40, width=40)
    stats: dict = {}
    alone, traj = prior_rollout(make_world(doms, EnvConfig()), fam.model, fam.lam, fam.refresh, record=True, stats=stats)
    naive = naive_pool(pset, G=6)
    res = evaluate_pools(pset, cat_pools([naive, prior_pool(pset, 6)]), doms, EnvConfig(), record=True)
    planner = res[1]
    assert [d["length"] for d in planner["domains"]] == alone.steps.tolist()
    assert [d["deviations"] for d in planner["domains"]] == stats["deviations"].tolist()
    assert [d["fallbacks"] for d in planner["domains"]] == stats["fallbacks"].tolist()
    T = traj.shape[0]
    assert torch.equal(planner["trajectory"][:T], traj)
    assert sum(stats["deviations"].tolist()) > 0  # pi_L is not pi_0 here
    assert [d["deviations"] for d in res[0]["domains"]] == [0] * 4  # the naive pool beside it is pi_0
    with pytest.raises(ConfigError, match="same slots"):
        cat_pools([naive_pool(pset, G=3), prior_pool(pset, 6)])


def test_a_forced_branch_that_takes_the_episodes_own_actions_is_the_episode():
    """``forced`` replays recorded actions exactly (the planner and the guard see the same states), all
    -1 is no forcing, and a branch forked at step t with another action takes it there, then drives on
    (pi_L's, guarded) to the goal."""
    from torchnav.policy.planner import recorded_actions

    doms = office(3, seed=13, height=40, width=40)
    world = make_world(doms, EnvConfig())
    kw = dict(lam=10.0, refresh=3, trust="skill", skill_range=(0.1, 0.25))
    model = _model(2)
    s0, t0 = prior_rollout(world, model, record=True, **kw)
    acts = recorded_actions(t0, s0.steps)
    assert acts.shape == (3, t0.shape[0] - 1)
    assert all(bool((acts[b, int(s0.steps[b]):] == -1).all()) and bool((acts[b, :int(s0.steps[b])] >= 0).all())
               for b in range(3))
    s1, t1 = prior_rollout(world, model, record=True, forced=acts, **kw)
    assert torch.equal(t1, t0) and torch.equal(s1.steps, s0.steps)
    s2, t2 = prior_rollout(world, model, record=True, forced=torch.full((3, 5), -1), **kw)
    assert torch.equal(t2, t0)
    t = 12
    other = (acts[:, t] + 1) % 3
    forced = torch.cat([acts[:, :t], other[:, None]], 1)  # [B, t + 1]
    s3, t3 = prior_rollout(world, model, record=True, forced=forced, **kw)
    assert torch.equal(t3[: t + 1], t0[: t + 1]) and not torch.equal(t3[t + 1], t0[t + 1])
    assert torch.equal(recorded_actions(t3, s3.steps)[:, t], other)
    assert bool(s3.success.all())
    for bad in (torch.zeros(2, 4, dtype=torch.int64), torch.zeros(3, 4), torch.full((3, 4), 3), torch.zeros(3)):
        with pytest.raises(ConfigError, match="forced"):
            prior_rollout(world, model, forced=bad, **kw)
