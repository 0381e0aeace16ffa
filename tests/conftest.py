"""Shared test helpers: independent plain-Python references and small map builders."""

from __future__ import annotations

import collections
import os
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np
import pytest
import torch

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[1]
SHARED_MAPS = REPO.parent / "shared" / "maps"


def require_ray_tune() -> None:
    """Skip the calling test (or module) unless Ray Tune imports: the ``[sweep]`` extra. ``ray`` alone is
    not enough (evotorch, in ``[dev]``, installs it without ``ray.tune``'s dependencies)."""
    pytest.importorskip("ray.tune", exc_type=ImportError,
                        reason='the [sweep] extra (Ray Tune) is not installed: pip install -e ".[sweep]"')


def pytest_addoption(parser):
    parser.addoption("--device", default="cpu",
                     help="where the device tests run (the tests that take the `device` fixture, such as the pinned "
                          "training histories): cpu (default) or cuda[:N]; benchmarks/gpu.sh runs them on cuda")


#: The slow tier in files that mark nothing themselves: ``{test file: test names}``, a name either a
#: test function (all its cases) or one case, ``name[id]``. Each gets the ``slow`` marker (pyproject.toml:
#: deselected by default, ``python -m pytest -m slow`` runs them); a name that matches no test of a
#: collected file stops the run (a renamed test cannot leave the slow tier unnoticed). The files of the
#: Ray sweeps, the benchmark scripts and the executed notebooks mark their own tests.
SLOW = {
    # the long pinned histories (about 1-2 min each on 2 cores); single-counterfactual and
    # single-sequential stay in the fast tier
    "tests/learn/test_pinned.py": ("test_history_is_bit_identical_to_the_pinned_one[paper]",
                                   "test_history_is_bit_identical_to_the_pinned_one[paper-as-written]",
                                   "test_history_is_bit_identical_to_the_pinned_one[quick]",
                                   "test_history_is_bit_identical_to_the_pinned_one[single]"),
    # long trainings (the fast tier keeps resume without the covering learner)
    "tests/learn/test_train.py": ("test_resume_equals_uninterrupted[True]",
                                  "test_an_elitist_run_sends_a_pool_that_got_worse_back_to_its_best",
                                  "test_tensorboard_events_are_written_and_readable"),
    "tests/learn/test_prior_train.py": ("test_learning_episodes_run_the_guarded_policy_when_asked",),
    "tests/baselines/test_baselines.py": ("test_dagger_learns_to_imitate_on_tiny_maps",),
    # CLI trainings: watched through a pseudo-terminal, and a transfer run with its prior
    "tests/test_cli.py": ("test_progress_fits_the_terminal_and_gives_an_eta",
                          "test_transfer_run_trains_its_prior_and_eval_shows_the_learned_planner"),
    # five fresh interpreters importing torch, gymnasium and torchnav in every order (the fast tier
    # keeps the one that torchnav alone does not import gymnasium)
    "tests/envs/test_registration.py": ("test_the_ids_are_registered_in_every_import_order",),
    # many long guarded episodes (hypothesis examples of whole rollouts)
    "tests/policy/test_guard.py": ("test_random_pools_arrive_guarded_within_the_bound",
                                   "test_a_looping_pool_arrives_on_a_floor_edited_on_pi0s_path"),
    "tests/policy/test_prior.py": ("test_planner_arrives_wherever_pi0_does_with_any_weights",),
}


@pytest.hookimpl(tryfirst=True)  # before -m deselects by marker
def pytest_collection_modifyitems(config, items):
    modules = {}
    for item in items:
        path = item.path.resolve()
        rel = path.relative_to(REPO).as_posix() if path.is_relative_to(REPO) else None
        names = SLOW.get(rel, ())
        if names:
            modules[rel] = item.module
        if item.name in names or item.originalname in names:
            item.add_marker(pytest.mark.slow)
    # checked against the module (a run of one node id collects only that test)
    stale = [f"{f}::{n}" for f, mod in modules.items() for n in SLOW[f] if not callable(getattr(mod, n.split("[")[0], None))]
    if stale:
        raise pytest.UsageError(f"tests/conftest.py SLOW names tests that do not exist: {', '.join(stale)}")


def pytest_configure(config):
    dev = config.getoption("--device")
    if dev != "cpu" and not (dev.startswith("cuda") and torch.cuda.is_available()):
        raise pytest.UsageError(f"--device {dev}: expected cpu, or cuda[:N] on a machine with a CUDA device "
                                f"(torch.cuda.is_available() is {torch.cuda.is_available()})")


@pytest.fixture(scope="session")
def device(request) -> str:
    """The ``--device`` the device tests run on (``cpu`` unless asked)."""
    return request.config.getoption("--device")


BIG = 1 << 30
DR = (-1, 0, 1, 0)
DC = (0, 1, 0, -1)


def py_state_bfs(occ, goal):
    """Plain queue BFS: {(r, c, h): actions to reach the goal cell}. Independent of torchnav.world.kernels."""
    H, W = len(occ), len(occ[0])
    dist = {}
    q = collections.deque()
    for h in range(4):
        dist[(goal[0], goal[1], h)] = 0
        q.append((goal[0], goal[1], h))
    while q:
        r, c, h = q.popleft()
        d = dist[(r, c, h)] + 1
        preds = [(r, c, (h + 1) % 4), (r, c, (h + 3) % 4)]
        pr, pc = r - DR[h], c - DC[h]
        if 0 <= pr < H and 0 <= pc < W and not occ[pr][pc]:
            preds.append((pr, pc, h))
        for s in preds:
            if s not in dist:
                dist[s] = d
                q.append(s)
    return dist


def py_dist_array(occ, goal):
    """``[H, W, 4]`` int64 array from :func:`py_state_bfs` (BIG where unreachable or occupied)."""
    occ = np.asarray(occ, dtype=bool)
    out = np.full(occ.shape + (4,), BIG, dtype=np.int64)
    for (r, c, h), d in py_state_bfs(occ.tolist(), goal).items():
        out[r, c, h] = d
    return out


def random_domain(rng: np.random.Generator, H: int, W: int, p: float, name="rand"):
    """A random map with start on row 0 and goal on row H-1, re-drawn until connected."""
    from torchnav.world.domain import make_domain
    from torchnav.errors import MapFormatError

    for _ in range(1000):
        occ = rng.random((H, W)) < p
        s = (0, int(rng.integers(W)))
        g = (H - 1, int(rng.integers(W)))
        occ[s] = occ[g] = False
        if s == g:
            continue
        try:
            return make_domain(occ, s, g, name=name)
        except MapFormatError:
            continue
    raise RuntimeError("could not draw a connected map")


def edited_on_path(domain, path):
    """``domain`` (named ``edited``) with one cell of a recorded path blocked: the first from the path's
    middle on, neither start nor goal, whose blocking keeps the goal reachable. ``path [T + 1, 3]``: one
    robot's ``(row, col, heading)`` rows of a recorded rollout (e.g. pi_0's, so its plan must go round)."""
    from torchnav.errors import MapFormatError
    from torchnav.world.domain import make_domain

    for r, c, _ in path[len(path) // 2:].tolist():
        if (r, c) in (domain.start, domain.goal):
            continue
        occ = domain.occupied.copy()
        occ[r, c] = True
        try:
            return make_domain(occ, domain.start, domain.goal, name="edited")
        except MapFormatError:
            continue
    raise AssertionError(f"no cell of the path's second half can be blocked on {domain.name}")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
