"""Gymnasium environments (the ``[gym]`` extra): the navigation task for any gymnasium agent.

Built on :mod:`torchnav.world`, :mod:`torchnav.policy` and :mod:`torchnav.report`; below
:mod:`torchnav.learn`, which never needs it:

* :mod:`~torchnav.envs.core`    the batched core: ``B`` robots over a domain set, restartable per robot
* :mod:`~torchnav.envs.common`  what both environments build from their options (domains, spaces, the core)
* :mod:`~torchnav.envs.nav`     :class:`NavEnv`, one robot (``torchnav/Office-v0``, ``torchnav/Map-v0``)
* :mod:`~torchnav.envs.vector`  :class:`NavVectorEnv`, the native batched vector environment

Importing this package registers the ids with gymnasium. ``import torchnav`` does not import gymnasium
(the core never needs it): it imports this package as soon as gymnasium is imported, before or after
torchnav, so ``gymnasium.make("torchnav/Office-v0")`` works after ``import torchnav``,
``gymnasium.make_vec("torchnav/Office-v0", num_envs=64)`` gives the native vector environment, and
``gymnasium.make("torchnav:torchnav/Office-v0")`` imports torchnav itself. (gymnasium >= 1.0 reads no
``gymnasium.envs`` entry points, so a ``pyproject.toml`` entry point would register nothing.)

Tested in tests/envs/test_registration.py and tests/envs/test_gym.py.
"""

from __future__ import annotations

import gymnasium as gym

IDS = ("torchnav/Office-v0", "torchnav/Map-v0")


def register() -> None:
    """Register :data:`IDS` with gymnasium (idempotent)."""
    entries = {"torchnav/Office-v0": ("torchnav.envs.nav:NavEnv", "torchnav.envs.vector:NavVectorEnv"),
               "torchnav/Map-v0": ("torchnav.envs.nav:map_env", "torchnav.envs.vector:map_vector_env")}
    for env_id, (single, vector) in entries.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=single, vector_entry_point=vector)


register()
