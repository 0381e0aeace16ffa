"""The other learners at a tiny size: the evaluation they share, the expert, the PPO adapter, DAgger,
the EvoTorch GA over alpha, and XCSF when it is installed."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("gymnasium", reason="the [gym] extra (gymnasium) is not installed")

from torchnav.baselines.common import env_options, evaluate_policy  # noqa: E402
from torchnav.world.env import EnvConfig, make_world  # noqa: E402
from torchnav.world.metrics import domain_results  # noqa: E402
from torchnav.world.office import office  # noqa: E402
from torchnav.world.planning import naive_rollout  # noqa: E402

DOMS = office(n=3, height=30, width=30)
OPTS = env_options(EnvConfig())


def test_evaluate_policy_of_the_naive_action_is_the_naive_planner():
    world = make_world(DOMS)
    state, _ = naive_rollout(world)
    want = domain_results(world, state)
    res = evaluate_policy(lambda o: o["naive"], DOMS, OPTS)
    got = res["domains"]
    assert [r.pop("deviations") for r in got] == [0, 0, 0] and res["deviation_rate"] == 0
    assert got == want


def test_evaluate_policy_counts_the_steps_off_pi_0():
    """Robot 0 takes one action other than pi_0's, at its first step, then follows pi_0: 1 deviation."""
    t = [0]

    def policy(obs):
        a = np.asarray(obs["naive"]).copy()
        if t[0] == 0:
            a[0] = (a[0] + 1) % 3
        t[0] += 1
        return a

    res = evaluate_policy(policy, DOMS, OPTS)
    assert [r["deviations"] for r in res["domains"]] == [1, 0, 0]
    assert res["deviation_rate"] == 1 / sum(r["length"] for r in res["domains"])


def test_the_expert_has_zero_true_map_regret():
    from torchnav.envs.vector import NavVectorEnv
    from torchnav.learn.gradient import action_regret

    env = NavVectorEnv(num_envs=3, domains=DOMS)
    obs, _ = env.reset(seed=0, options={"domains": [0, 1, 2]})
    rng = np.random.default_rng(0)
    for _ in range(60):
        s = env.core.state
        expert = env.core.expert_actions()
        regret = action_regret(env.core.world, s.pos, s.heading)
        assert bool((regret.gather(1, expert[:, None]) == 0).all())
        ties = regret == 0  # the first zero-regret action: forward, then left, then right
        assert torch.equal(expert, ties.to(torch.int64).argmax(1))
        obs, *_ = env.step(rng.integers(3, size=3))


def test_dagger_learns_to_imitate_on_tiny_maps():
    from torchnav.baselines.imitation import train_dagger

    policy, steps, iters = train_dagger(DOMS, OPTS, seconds=float("inf"), seed=0, iterations=3, min_updates=100)
    res = evaluate_policy(policy, DOMS, OPTS)
    assert steps > 0 and iters == 3
    naive = evaluate_policy(lambda o: o["naive"], DOMS, OPTS)["summary"]["mean_cost"]
    assert res["summary"]["success_rate"] == 1.0 and res["summary"]["mean_cost"] <= naive


def test_the_evo_zero_solution_is_pi0_and_fitness_is_per_pool():
    pytest.importorskip("evotorch", reason="the [baselines] extra (EvoTorch) is not installed")
    from torchnav.baselines.evo import AlphaSpace
    from torchnav.policy.predicates import predicate_set
    from torchnav.policy.rollout import evaluate_pools

    pset = predicate_set("paper", 30, 30)
    space = AlphaSpace(pset, extra_per_action=2)
    naive = evaluate_policy(lambda o: o["naive"], DOMS, OPTS)["domains"]  # with "deviations": all 0
    x = torch.zeros(1, space.length)
    zero = evaluate_pools(pset, space.pools(x), DOMS)[0]
    assert [d["deviations"] for d in zero["domains"]] == [0] * len(DOMS) and zero["deviation_rate"] == 0.0
    assert [d.pop("fallbacks") for d in zero["domains"]] == [0] * len(DOMS)  # the loop guard never acts on pi_0
    assert zero["domains"] == naive
    xs = torch.randn(3, space.length, generator=torch.Generator().manual_seed(0))
    batched = evaluate_pools(pset, space.pools(xs), DOMS)
    for i in range(3):
        assert batched[i]["domains"] == evaluate_pools(pset, space.pools(xs[i : i + 1]), DOMS)[0]["domains"]
        doms = batched[i]["domains"]
        assert all(0 <= d["deviations"] <= d["length"] for d in doms)
        assert batched[i]["deviation_rate"] == sum(d["deviations"] for d in doms) / sum(d["length"] for d in doms)
    far = evaluate_pools(pset, space.pools(20 * xs), DOMS)  # large random alpha departs from pi_0
    assert any(d["deviations"] > 0 for r in far for d in r["domains"])


def test_evo_runs_a_fixed_number_of_generations():
    pytest.importorskip("evotorch", reason="the [baselines] extra (EvoTorch) is not installed")
    from torchnav.baselines.evo import train_evo
    from torchnav.policy.rollout import evaluate_pools

    pool, pset, steps, gens = train_evo(DOMS, EnvConfig(), seconds=float("inf"), seed=0, popsize=6, generations=3)
    assert gens == 3 and steps > 0 and pool.shape[0] == 1
    res = evaluate_pools(pset, pool, DOMS)[0]["summary"]
    assert res["success_rate"] == 1.0


def test_the_sb3_adapter_and_a_short_ppo_run():
    pytest.importorskip("stable_baselines3", reason="the [baselines] extra (stable-baselines3) is not installed")
    from torchnav.baselines.ppo import _sb3_vec_env_class, train_ppo

    env = _sb3_vec_env_class()(4, 0, domains=DOMS, cap_factor=1.0, **{k: v for k, v in OPTS.items() if k != "cap_factor"})
    obs = env.reset()
    assert set(obs) == {"window", "naive"} and obs["window"].shape == (4, 11, 11)
    seen_done = False
    for _ in range(400):
        env.step_async(np.ones(4, dtype=np.int64))  # turning: every episode hits the cap of |p*|
        obs, rew, dones, infos = env.step_wait()
        assert rew.shape == (4,) and len(infos) == 4
        for b in np.flatnonzero(dones):
            seen_done = True
            assert infos[b]["TimeLimit.truncated"] and set(infos[b]["terminal_observation"]) == {"window", "naive"}
    assert seen_done
    policy, steps = train_ppo(DOMS, OPTS, seconds=float("inf"), num_envs=4, n_steps=32, batch_size=64, timesteps=256)
    assert steps > 0
    assert evaluate_policy(policy, DOMS, OPTS)["summary"]["mean_cost"] >= 1.0


def test_xcsf_runs_when_installed():
    pytest.importorskip("xcsf", reason="xcsf (GPL, the optional [xcsf] extra) is not installed")
    from torchnav.baselines.xcs import train_xcsf

    policy, steps, trials = train_xcsf(DOMS, OPTS, seconds=3, seed=0, pop_size=200)
    assert steps > 0 and trials >= 1
    assert evaluate_policy(policy, DOMS, OPTS)["summary"]["mean_cost"] >= 1.0
