"""What both gymnasium environments build from their keyword options: the domain list
(:func:`load_domains`), one robot's observation space (:func:`observation_space`, the ``Observation``
section of :mod:`torchnav.envs.nav`) and the batched core behind them (:func:`make_batch`, a
:class:`~torchnav.envs.core.NavBatch`). :class:`~torchnav.envs.nav.NavEnv` and
:class:`~torchnav.envs.vector.NavVectorEnv` take the same options. Tested in ``tests/envs/``.

Tested in tests/envs/test_gym.py (through the two envs).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from torchnav.envs.core import NavBatch
from torchnav.errors import ConfigError
from torchnav.world.env import EnvConfig
from torchnav.world.maps import load_many
from torchnav.world.office import office

__all__ = ["load_domains", "make_batch", "observation_space"]


def load_domains(domains=None, maps=None, recursive: bool = False, n: int = 20, seed: int = 0, height: int = 100,
                 width: int = 100) -> list:
    """The domain list of an environment: ``domains`` as given, else the map files ``maps``, else the
    office set ``office(n, seed, height, width)``."""
    if domains is not None:
        return list(domains)
    if maps is not None:
        return load_many([maps] if isinstance(maps, (str,)) else list(maps), recursive=recursive)

    if n < 1:
        raise ConfigError("n", f"must be >= 1, got {n}")
    return office(n=n, seed=seed, height=height, width=width)


def observation_space(shape: tuple[int, int], window: int, full_memory: bool) -> spaces.Dict:
    """The single-robot observation space (the ``Observation`` section of :mod:`torchnav.envs.nav`)."""
    k = 2 * window + 1
    reach = float(max(shape))
    d = {
        "window": spaces.Box(-1, 1, (k, k), np.int8),
        "heading": spaces.Discrete(4),
        "goal": spaces.Box(-reach, reach, (2,), np.float32),
        "naive": spaces.Discrete(3),
    }
    if full_memory:
        d["memory"] = spaces.Box(-1, 1, tuple(shape), np.int8)
    return spaces.Dict(d)


def make_batch(num: int, domains=None, maps=None, recursive=False, n=20, seed=0, height=100, width=100,
               vision="paper", radius=5, cap_factor=10.0, reward="cost", beta=1.0, window=5, full_memory=False,
               device="cpu") -> NavBatch:
    """The :class:`NavBatch` behind both environments, from the environments' keyword options."""
    doms = load_domains(domains, maps, recursive, n, seed, height, width)
    return NavBatch(doms, EnvConfig(radius=radius, vision=vision, cap_factor=cap_factor), num=num, window=window,
                    reward=reward, beta=beta, full_memory=full_memory, device=device)
