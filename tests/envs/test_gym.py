"""The gymnasium environments: the checker, spaces, seeding, rewards, the naive action, autoreset,
and the vector environment against single environments."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="the [gym] extra (gymnasium) is not installed")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import torchnav  # noqa: E402, F401  (registers the ids)
from torchnav.envs.nav import NavEnv  # noqa: E402
from torchnav.envs.vector import NavVectorEnv  # noqa: E402
from torchnav.errors import ConfigError  # noqa: E402
from torchnav.world.env import EnvConfig, make_world  # noqa: E402
from torchnav.world.metrics import domain_results  # noqa: E402
from torchnav.world.office import office  # noqa: E402
from torchnav.world.planning import naive_rollout  # noqa: E402

SMALL = dict(n=3, height=40, width=40)


def run_episode(env, policy, seed=None, options=None):
    obs, info = env.reset(seed=seed, options=options)
    observations, rewards = [obs], []
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        observations.append(obs)
        rewards.append(r)
        if term or trunc:
            return observations, rewards, term, trunc, info


def test_ids_are_registered_and_the_checker_passes():
    assert "torchnav/Office-v0" in gym.registry and "torchnav/Map-v0" in gym.registry
    env = gym.make("torchnav/Office-v0", render_mode="rgb_array", **SMALL)
    check_env(env.unwrapped)
    assert isinstance(env.unwrapped, NavEnv)
    vec = gym.make_vec("torchnav/Office-v0", num_envs=4, vectorization_mode="vector_entry_point", **SMALL)
    assert isinstance(vec, NavVectorEnv)


def test_spaces_hold_every_observation_and_info():
    env = NavEnv(**SMALL, full_memory=True)
    obs, _ = env.reset(seed=3)
    assert set(obs) == {"window", "heading", "goal", "naive", "memory"}
    assert env.observation_space["window"].shape == (11, 11) and env.observation_space["memory"].shape == (40, 40)
    rng = np.random.default_rng(0)
    observations, _, _, _, info = run_episode(env, lambda o: int(rng.integers(3)), seed=3)
    assert all(env.observation_space.contains(o) for o in observations)
    assert set(info) >= {"pstar", "length", "cost", "success", "naive_action", "name"}


def test_window_is_egocentric_by_hand():
    # a corridor running east; the robot faces east: ahead is row 0 of the window, walls left and right
    from torchnav.world.maps import parse_ascii

    d = parse_ascii("#######\n#S...G#\n#######")
    env = NavEnv(domains=[d], window=1, vision="disk", radius=3)
    obs, info = env.reset(options={"domain": 0})
    assert obs["heading"] == 2  # south, the default start heading
    obs, *_ = env.step(1)  # turn left: facing east
    assert obs["heading"] == 1
    # window rows: ahead / level / behind; columns: left / centre / right. East-facing, left is north.
    assert obs["window"].tolist() == [[1, -1, 1], [1, -1, 1], [1, 1, 1]]  # behind: the west wall
    assert obs["goal"].tolist() == [4.0, 0.0]  # the goal is 4 cells ahead
    assert obs["naive"] == 0


def test_cost_rewards_sum_to_minus_C_and_supervised_to_beta():
    for seed in range(3):
        env = NavEnv(**SMALL)
        rng = np.random.default_rng(seed)
        _, rewards, term, trunc, info = run_episode(env, lambda o: int(rng.integers(3)) if rng.random() < 0.2 else int(o["naive"]),
                                                    seed=seed)
        assert term and not trunc and info["success"]
        assert sum(rewards) == pytest.approx(-info["cost"]) and info["cost"] == pytest.approx(info["length"] / info["pstar"])
        env = NavEnv(**SMALL, reward="supervised", beta=2.0)
        rng = np.random.default_rng(seed)
        _, rewards, term, _, info = run_episode(env, lambda o: int(rng.integers(3)) if rng.random() < 0.2 else int(o["naive"]),
                                                seed=seed)
        assert term and sum(rewards) == pytest.approx(2.0)


def test_a_truncated_episode_returns_minus_the_failure_cost():
    env = NavEnv(**SMALL, cap_factor=1.0)
    _, rewards, term, trunc, info = run_episode(env, lambda o: 1, seed=0)  # turning forever never arrives
    assert trunc and not term and not info["success"]
    assert info["length"] == info["pstar"] and sum(rewards) == pytest.approx(-1.0) == -info["cost"]


def test_the_naive_action_drives_the_robot_along_pi0s_path():
    doms = office(**SMALL)
    world = make_world(doms)
    state, traj = naive_rollout(world, record=True)
    res = domain_results(world, state)
    env = NavEnv(domains=doms)
    for b in range(3):
        observations, _, term, _, info = run_episode(env, lambda o: int(o["naive"]), options={"domain": b})
        assert term and info["length"] == res[b]["length"] and info["cost"] == pytest.approx(res[b]["cost"])
        path = np.array(env._path)
        assert np.array_equal(path, traj[: len(path), b].numpy())


def test_same_seed_same_episodes():
    def episodes(seed):
        env = NavEnv(**SMALL)
        rng = np.random.default_rng(seed)
        out = []
        for i in range(3):
            obs, rewards, *_ , info = run_episode(env, lambda o: int(rng.integers(3)) if rng.random() < 0.3 else int(o["naive"]),
                                                  seed=seed if i == 0 else None)
            out.append((info["domain"], info["length"], np.stack([o["window"] for o in obs]).tobytes()))
        return out

    assert episodes(5) == episodes(5)


def test_vector_env_equals_single_envs_and_autoresets_next_step():
    doms = office(**SMALL)
    vec = NavVectorEnv(num_envs=3, domains=doms)
    obs, info = vec.reset(seed=0, options={"domains": [0, 1, 2]})
    singles = [NavEnv(domains=doms) for _ in range(3)]
    sobs = [e.reset(options={"domain": b})[0] for b, e in enumerate(singles)]
    rng = np.random.default_rng(1)
    finished = np.zeros(3, dtype=bool)
    returns, sreturns = np.zeros(3), np.zeros(3)
    for t in range(2000):
        acts = np.where(rng.random(3) < 0.1, rng.integers(3, size=3), obs["naive"])
        for b in range(3):
            if not finished[b]:
                assert np.array_equal(obs["window"][b], sobs[b]["window"]) and obs["naive"][b] == sobs[b]["naive"]
        obs, r, term, trunc, info = vec.step(acts)
        for b in range(3):
            if finished[b]:
                continue
            sobs[b], sr, st, su, sinfo = singles[b].step(int(acts[b]))
            assert r[b] == pytest.approx(sr) and term[b] == st and trunc[b] == su
            returns[b] += r[b]
            sreturns[b] += sr
            if st or su:
                finished[b] = True
                assert info["cost"][b] == pytest.approx(sinfo["cost"]) and returns[b] == pytest.approx(-sinfo["cost"])
                # next step: autoreset, reward 0, no flags, a fresh episode
                obs2, r2, t2, u2, info2 = vec.step(np.zeros(3, dtype=np.int64))
                assert r2[b] == 0.0 and not t2[b] and not u2[b] and info2["length"][b] == 0
                obs = obs2
                for c in range(3):  # the others moved on by one forward step
                    if not finished[c]:
                        sobs[c], sr, st, su, _ = singles[c].step(0)
                        returns[c] += r2[c]
                        if st or su:
                            finished[c] = True
        if finished.all():
            break
    assert finished.all()


def test_vector_env_is_seeded():
    def roll(seed):
        vec = NavVectorEnv(num_envs=4, **SMALL)
        obs, _ = vec.reset(seed=seed)
        doms = []
        for _ in range(400):
            obs, r, term, trunc, info = vec.step(obs["naive"])
            doms.append(info["domain"].copy())
        return np.stack(doms)

    assert np.array_equal(roll(2), roll(2))


def test_render_and_bad_options():
    env = NavEnv(render_mode="rgb_array", **SMALL)
    env.reset(seed=0)
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    with pytest.raises(ConfigError, match="reward"):
        NavEnv(reward="dense", **SMALL)
    with pytest.raises(ConfigError, match="maps"):
        gym.make("torchnav/Map-v0")
    with pytest.raises(ConfigError, match="options.domain"):
        env.reset(options={"domain": 7})
    with pytest.raises(ConfigError, match="render_mode"):
        NavEnv(render_mode="ascii", **SMALL)


def test_map_env_reads_files(tmp_path):
    from torchnav.world.maps import write_movingai

    for d in office(n=2, seed=4, height=30, width=30):
        write_movingai(d, tmp_path / f"{d.name}.map")
    env = gym.make("torchnav/Map-v0", maps=[str(tmp_path)])
    _, info = env.reset(seed=0)
    assert info["name"].startswith("office-s4-")
