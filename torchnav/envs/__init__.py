"""Gymnasium environments (the ``[gym]`` extra): the navigation task for any gymnasium agent.

* :mod:`~torchnav.envs.core`    the batched core: ``B`` robots over a domain set, restartable per robot
* :mod:`~torchnav.envs.nav`     :class:`NavEnv`, one robot (``torchnav/Office-v0``, ``torchnav/Map-v0``)
* :mod:`~torchnav.envs.vector`  :class:`NavVectorEnv`, the native batched vector environment

``import torchnav`` registers the ids when gymnasium is installed; ``gymnasium.make("torchnav/Office-v0")``
then works, and ``gymnasium.make_vec("torchnav/Office-v0", num_envs=64)`` gives the native vector
environment. ``gymnasium.make("torchnav:torchnav/Office-v0")`` imports torchnav itself.
"""

from __future__ import annotations

IDS = ("torchnav/Office-v0", "torchnav/Map-v0")


def register() -> None:
    """Register :data:`IDS` with gymnasium (idempotent)."""
    import gymnasium as gym  # local: gymnasium is an optional extra ([gym])

    entries = {"torchnav/Office-v0": ("torchnav.envs.nav:NavEnv", "torchnav.envs.vector:NavVectorEnv"),
               "torchnav/Map-v0": ("torchnav.envs.nav:map_env", "torchnav.envs.vector:map_vector_env")}
    for env_id, (single, vector) in entries.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=single, vector_entry_point=vector)
