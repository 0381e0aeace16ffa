"""A native gymnasium vector environment: ``num_envs`` robots stepped as one batch.

:class:`NavVectorEnv` is the vector form of :class:`~torchnav.envs.nav.NavEnv` (same options, same
spaces per robot). It does not loop over single environments: the robots share one
:class:`~torchnav.envs.core.NavBatch`, i.e. one batched simulator step and one incremental distance
repair per step. Autoreset follows gymnasium's default ``NEXT_STEP`` mode: the step after a robot's
episode ends returns the first observation of its next episode (a new domain drawn from the vector
environment's generator), with reward 0 and neither flag set, and ignores that robot's action.
``autoreset_mode=AutoresetMode.SAME_STEP`` restarts a robot in the step that ends its episode instead
and puts the last observation and info in ``infos["final_obs"]`` / ``infos["final_info"]`` (the
convention of stable-baselines3 and other libraries).

Tested in tests/envs/test_gym.py and tests/baselines/test_baselines.py.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from torchnav.envs.common import make_batch, observation_space
from torchnav.errors import ConfigError

INFO_KEYS = ("pstar", "length", "cost", "success", "domain", "naive_action")


class NavVectorEnv(VectorEnv):
    """``num_envs`` robots; keyword options as :class:`~torchnav.envs.nav.NavEnv`."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 8, render_mode: str | None = None,
                 autoreset_mode: AutoresetMode = AutoresetMode.NEXT_STEP, **options):
        if render_mode is not None:
            raise ConfigError("render_mode", "the vector environment does not render (use NavEnv)")
        if autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ConfigError("autoreset_mode", f"must be NEXT_STEP or SAME_STEP, got {autoreset_mode!r}")
        self.metadata = {**self.metadata, "autoreset_mode": autoreset_mode}
        self.core = make_batch(num_envs, **options)
        self.num_envs = num_envs
        self.single_observation_space = observation_space(self.core.shape, self.core.window, self.core.full_memory)
        self.single_action_space = spaces.Discrete(3)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._rng = np.random.default_rng()

    @property
    def domains(self) -> list:
        return self.core.domains

    def _draw(self, k: int) -> torch.Tensor:
        return torch.from_numpy(self._rng.integers(len(self.core.domains), size=k)).to(torch.int64)

    def _infos(self, obs) -> dict:
        raw = self.core.info()
        raw["naive_action"] = obs["naive"]
        out = {}
        for k in INFO_KEYS:
            out[k] = np.asarray(raw[k])
            out[f"_{k}"] = np.ones(self.num_envs, dtype=bool)
        return out

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = options or {}
        dom = options.get("domains")
        if dom is None:
            dom = self._draw(self.num_envs)
        else:
            dom = torch.as_tensor(np.asarray(dom), dtype=torch.int64)
            D = len(self.core.domains)
            if dom.shape != (self.num_envs,) or bool(((dom < 0) | (dom >= D)).any()):
                raise ConfigError("options.domains", f"must be {self.num_envs} indices in 0..{D - 1}")
        self.core.reset_all(dom)
        self._autoreset[:] = False
        obs = self.core.observation()
        return obs, self._infos(obs)

    def step(self, actions):
        if self.core.state is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = torch.as_tensor(np.asarray(actions), dtype=torch.int64).reshape(-1)
        if a.shape != (self.num_envs,) or bool(((a < 0) | (a > 2)).any()):
            raise ConfigError("actions", f"expected {self.num_envs} actions in 0..2")
        reward, term, trunc = self.core.step(a)  # robots that ended last step are done: they do not move
        if self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP:
            ended = np.flatnonzero(term | trunc)
            final_obs = final_info = None
            if len(ended):
                last = self.core.observation()
                last_info = self._infos(last)
                final_obs = np.empty(self.num_envs, dtype=object)
                final_info = np.empty(self.num_envs, dtype=object)
                for b in ended:
                    final_obs[b] = {k: v[b] for k, v in last.items()}
                    final_info[b] = {k: last_info[k][b] for k in INFO_KEYS}
                self.core.reset_rows(torch.from_numpy(ended).to(torch.int64), self._draw(len(ended)))
            obs = self.core.observation()
            infos = self._infos(obs)
            if final_obs is not None:
                mask = np.zeros(self.num_envs, dtype=bool)
                mask[ended] = True
                infos.update(final_obs=final_obs, _final_obs=mask, final_info=final_info, _final_info=mask)
            return obs, reward, term, trunc, infos
        again = np.flatnonzero(self._autoreset)
        if len(again):
            rows = torch.from_numpy(again).to(torch.int64)
            self.core.reset_rows(rows, self._draw(len(again)))
            reward[again], term[again], trunc[again] = 0.0, False, False
        self._autoreset = term | trunc
        obs = self.core.observation()
        return obs, reward, term, trunc, self._infos(obs)

    def close_extras(self, **kwargs):
        self.core = self.core  # nothing to release: the batch lives in this process


def map_vector_env(num_envs: int = 8, maps=None, **options) -> NavVectorEnv:
    """The vector form of ``torchnav/Map-v0`` (``maps`` required)."""
    if not maps:
        raise ConfigError("maps", "torchnav/Map-v0 needs maps=[map files or folders]")
    return NavVectorEnv(num_envs, maps=maps, **options)


__all__ = ["NavVectorEnv", "map_vector_env"]
