"""torchnav: evolving rule-based navigation policies in partially observable grid worlds.

A PyTorch reproduction of Borisyak & Ustyuzhanin, "A genetic algorithm for autonomous navigation in
partially observable domain". ``docs/model.md`` writes the model down (state, vision, costs,
predicates, genes, fusion, learning rules, and where torchnav departs from the paper); the README
records every other design choice.

Layers (each imports only its own layer and the ones above it in this list, with no import circles;
``tests/test_layout.py`` checks it):

* :mod:`torchnav.errors`, :mod:`torchnav.files`  the error types; atomic writes and checked reads
* :mod:`torchnav.world`   headings, domains, map files, office generator, batched simulator, planners, costs
* :mod:`torchnav.policy`  predicates, gene pools, conditions, fusion, rollouts of a fixed pool
* :mod:`torchnav.report`  drawings, TensorBoard logging, the paper's figures
* :mod:`torchnav.envs`    gymnasium environments (the ``[gym]`` extra; ``import torchnav`` never imports
  gymnasium, it registers the ids once gymnasium is imported)
* :mod:`torchnav.learn`   run configs, credit, selection and genetic operators, trainer, tuner, runs
* :mod:`torchnav.baselines`  the other learners (PPO, DAgger, EvoTorch, XCSF) on the same task
* :mod:`torchnav.sweep`   sweeps over seeds and settings on Ray Tune (the ``[sweep]`` extra; only
  ``torchnav sweep`` imports Ray, and only its runner module)
* :mod:`torchnav.evaluation`  a pool, a run or a planner evaluated on maps, as per-map records
* :mod:`torchnav.cli`     the ``torchnav`` command (and this package face, which loads the names below)

The common names are importable from here (``from torchnav import office, make_world, Trainer``);
they load their module on first use.

Glossary of dimensions (used in every docstring of the package)
-----------------------------------------------------------------
``B``      robots / episodes in a batch (each robot lives in its own domain)
``P``      independent gene pools trained side by side
``G``      gene slots per pool (fixed capacity, masked)
``R``      robots per pool (``B = P * R``, pool-major)
``n``      predicates in a predicate set
``A = 3``  actions: ``0 = forward``, ``1 = turn left``, ``2 = turn right``
``H, W``   grid rows and columns (row 0 at the top; the paper's ``(x, y)`` is ``(col, row)``)
``V``      cells in the vision stencil
``T``      time steps

Cells: ``occupied [H, W] bool`` (True = obstacle) for true maps; memory maps are
``[B, H, W] int8`` with ``-1 free / 0 unknown / +1 occupied``. Headings are ``0 = north (row - 1),
1 = east, 2 = south, 3 = west``; a state is ``(row, col, heading)``.

Threads
-------
torchnav's tensor ops are small and its graph work runs in numba kernels with their own threads. On
small machines torch's default OpenMP settings then spend milliseconds per op waking threads (measured
on 2 cores: 6-33x slower steps). So importing torchnav:

* gives torch one intra-op thread (``TORCHNAV_TORCH_THREADS=N`` before the import chooses ``N``,
  ``TORCHNAV_TORCH_THREADS=keep`` leaves torch's setting alone): at once if torch is imported
  already, else right after torch's first import (``import torchnav`` does not import torch, so that
  ``torchnav --help`` starts in a fraction of a second);
* runs numba's parallel kernels on numba's own ``workqueue`` threads, not OpenMP: numba's OpenMP
  layer resets the process-wide OpenMP thread count, which silently gave torch its threads back
  (measured: a short training 9x slower when torch had been imported before torchnav). A
  ``NUMBA_THREADING_LAYER`` in the environment is respected;
* sets ``OMP_WAIT_POLICY=PASSIVE`` when torch is not imported yet (and the environment does not set
  it), so that idle OpenMP threads sleep instead of spinning.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import os
import sys


def _torch_threads() -> int | None:
    """The intra-op threads torch gets (``TORCHNAV_TORCH_THREADS``, default 1; None for ``keep``)."""
    want = os.environ.get("TORCHNAV_TORCH_THREADS", "1").strip().lower()
    if want == "keep":
        return None
    try:
        n = int(want)
    except ValueError:
        raise ValueError(f"TORCHNAV_TORCH_THREADS must be a positive integer or 'keep', got {want!r}") from None
    if n < 1:
        raise ValueError(f"TORCHNAV_TORCH_THREADS must be a positive integer or 'keep', got {want!r}")
    return n


def _set_torch_threads(torch) -> None:
    n = _torch_threads()
    if n is not None and torch.get_num_threads() != n:
        torch.set_num_threads(n)


class _AfterImport(importlib.abc.MetaPathFinder):
    """A one-shot import hook: right after the module ``name`` is imported (by anyone), call
    ``then(module)``. torchnav uses it to set torch's threads when torch is first imported, so that
    ``import torchnav`` (and ``torchnav --help``) does not import torch itself, and to register the
    gymnasium ids when gymnasium is imported."""

    def __init__(self, name: str, then):
        self.name, self.then = name, then

    def find_spec(self, name, path=None, target=None):
        if name != self.name:
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)  # the finders after this one
        if spec is not None and spec.loader is not None:
            exec_module, then = spec.loader.exec_module, self.then

            def exec_then(module):
                exec_module(module)
                then(module)

            spec.loader.exec_module = exec_then  # this spec's own loader object only
        return spec


def _after_import(name: str, then) -> None:
    """``then(module)`` now if ``name`` is imported already, else right after its first import."""
    if name in sys.modules:
        then(sys.modules[name])
    elif importlib.util.find_spec(name) is not None:
        sys.meta_path.insert(0, _AfterImport(name, then))


def _configure_threads() -> None:
    if "torch" not in sys.modules:
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    if "NUMBA_THREADING_LAYER" not in os.environ:
        os.environ["NUMBA_THREADING_LAYER"] = "workqueue"
        if "numba" in sys.modules:  # imported already: the layer is chosen at the first parallel launch
            sys.modules["numba"].config.THREADING_LAYER = "workqueue"
    _torch_threads()  # a bad TORCHNAV_TORCH_THREADS fails at import, not at torch's first import
    _after_import("torch", _set_torch_threads)


_configure_threads()

from torchnav.errors import ConfigError, MapFormatError, TorchnavError  # noqa: E402

__version__ = "0.1.0"

#: public name -> the module that defines it (loaded on first access)
_PUBLIC = {
    # world
    "Domain": "torchnav.world.domain", "make_domain": "torchnav.world.domain",
    "load": "torchnav.world.maps", "load_many": "torchnav.world.maps", "parse_ascii": "torchnav.world.maps",
    "write_movingai": "torchnav.world.maps",
    "office": "torchnav.world.office", "OfficeParams": "torchnav.world.office",
    "DomainsConfig": "torchnav.world.sets", "load_sets": "torchnav.world.sets",
    "EnvConfig": "torchnav.world.env", "make_world": "torchnav.world.env",
    "reset": "torchnav.world.env", "step": "torchnav.world.env", "episode_cost": "torchnav.world.env",
    "MemoryField": "torchnav.world.planning", "naive_rollout": "torchnav.world.planning",
    "cautious_rollout": "torchnav.world.planning", "shortest_path": "torchnav.world.planning",
    "domain_results": "torchnav.world.metrics", "summarize": "torchnav.world.metrics",
    "format_table": "torchnav.world.metrics",
    # policy
    "predicate_set": "torchnav.policy.predicates", "make_observation": "torchnav.policy.observation",
    "PredicateSet": "torchnav.policy.predicates", "Family": "torchnav.policy.predicates",
    "GenePool": "torchnav.policy.genes", "naive_pool": "torchnav.policy.genes", "empty_pool": "torchnav.policy.genes",
    "seed_naive": "torchnav.policy.genes", "describe": "torchnav.policy.genes", "load_pool": "torchnav.policy.genes",
    "save_pool": "torchnav.policy.genes",
    "Conditions": "torchnav.policy.conditions", "dense_conditions": "torchnav.policy.conditions",
    "fuse_vote": "torchnav.policy.fusion", "fuse_max": "torchnav.policy.fusion",
    "Rollout": "torchnav.policy.rollout", "rollout_pool": "torchnav.policy.rollout",
    "evaluate_pools": "torchnav.policy.rollout", "LoopGuard": "torchnav.policy.guard",
    # report
    "draw_domain": "torchnav.report.render", "domain_figure": "torchnav.report.render",
    # learn
    "TrainConfig": "torchnav.learn.config", "LearnConfig": "torchnav.learn.config", "TuneConfig": "torchnav.learn.config",
    "PoolSpec": "torchnav.learn.config", "load_config": "torchnav.learn.config",
    "Trainer": "torchnav.learn.train", "Tuner": "torchnav.learn.gradient",
    "load_run": "torchnav.learn.runs", "prepare_run_dir": "torchnav.learn.runs",
    # evaluation
    "evaluate": "torchnav.evaluation", "Evaluation": "torchnav.evaluation", "MapRecord": "torchnav.evaluation",
}

__all__ = ["ConfigError", "MapFormatError", "TorchnavError", "__version__", *sorted(_PUBLIC)]


def _register_gym() -> None:
    """Register the gymnasium ids (``torchnav/Office-v0``, ``torchnav/Map-v0``) now if gymnasium is
    imported already (as in ``gymnasium.make("torchnav:torchnav/Office-v0")``), else as soon as it is
    imported; nothing where it is not installed. torchnav itself never imports gymnasium."""
    _after_import("gymnasium", lambda _: importlib.import_module("torchnav.envs"))


_register_gym()


def __getattr__(name: str):
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'torchnav' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_PUBLIC))
