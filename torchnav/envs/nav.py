"""``torchnav/Office-v0`` and ``torchnav/Map-v0``: the navigation task as a gymnasium environment.

Description
    A robot in a grid of free and occupied cells must reach a goal cell with as few actions as
    possible. It sees the cells near it (the paper's vision rule by default: ``dr^2 + dc^2 <= r``,
    ``r = 5``) and remembers everything it has seen. Each episode is one domain, drawn uniformly from
    the domain set (the paper's 20 office floors by default: ``office(20, seed=0)``), or chosen with
    ``reset(options={"domain": i})``.

Actions
    ``Discrete(3)``: ``0`` forward (a forward into a wall or off the map wastes the step), ``1`` turn
    left, ``2`` turn right.

Observation
    ``Dict``: ``window`` ``Box(-1, 1, (k, k), int8)`` the egocentric memory window, ``k = 2w + 1``
    (heading up: row 0 is ``w`` cells ahead, the last column ``w`` cells to the right; -1 free,
    0 unknown, +1 occupied or off the map); ``heading`` ``Discrete(4)`` (0 north, 1 east, 2 south,
    3 west); ``goal`` ``Box((2,), float32)`` the goal's offset ``(ahead, right)`` in cells; ``naive``
    ``Discrete(3)`` the naive freespace planner's action; with ``full_memory=True`` also ``memory``
    ``Box(-1, 1, (H, W), int8)``, the whole memory map (``H x W`` the padded size of the set).

Rewards
    ``reward="cost"`` (default): every action costs ``1 / |p*|``, so the return of an episode is
    ``-C = -|p| / |p*|`` (a truncated episode returns ``-cap / |p*|``, the cost of a failure).
    ``reward="supervised"``: the paper's supervised potential, ``beta * (rho(s) - rho(s')) / rho(s0)``
    with ``rho`` the true-map distance to the goal (dense; a successful episode returns ``beta``).

Termination
    ``terminated`` when the robot enters the goal cell; ``truncated`` at the step cap
    ``ceil(cap_factor * |p*|)``. ``info``: ``pstar``, ``length``, ``cost``, ``success``, ``domain``,
    ``name``, ``naive_action``.

Rendering
    ``render_mode="rgb_array"``: the true map, the cells never seen shaded, and the path so far (the
    drawing of ``torchnav render``). ``"human"``: the same in a matplotlib window (needs a display).

Tested in tests/envs/test_gym.py.
"""

from __future__ import annotations

import os
import sys

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from torchnav.envs.common import make_batch, observation_space
from torchnav.errors import ConfigError
from torchnav.report.render import domain_figure, figure_rgb


def has_display() -> bool:
    """Whether a window can open here (an X or Wayland display, or a desktop OS)."""
    return sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class NavEnv(gym.Env):
    """One robot (see the module docstring); keyword options as :func:`~torchnav.envs.common.make_batch` plus ``render_mode``
    (``"human"`` is offered only where a display exists)."""

    metadata = {"render_modes": ["rgb_array"] + (["human"] if has_display() else []), "render_fps": 8}

    def __init__(self, render_mode: str | None = None, **options):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError("render_mode", f"must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.core = make_batch(1, **options)
        self.observation_space = observation_space(self.core.shape, self.core.window, self.core.full_memory)
        self.action_space = spaces.Discrete(3)
        self._path: list[tuple[int, int, int]] = []
        self._window = None

    @property
    def domains(self) -> list:
        return self.core.domains

    def _obs(self) -> dict:
        o = self.core.observation()
        out = {k: v[0] for k, v in o.items()}
        out["heading"], out["naive"] = np.int64(out["heading"]), np.int64(out["naive"])
        return out

    def _info(self, obs) -> dict:
        i = {k: v[0].item() for k, v in self.core.info().items()}
        i["name"] = self.core.world.names[0]
        i["naive_action"] = int(obs["naive"])
        return i

    def _record(self):
        s = self.core.state
        self._path.append((int(s.pos[0, 0]), int(s.pos[0, 1]), int(s.heading[0])))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        D = len(self.core.domains)
        d = options.get("domain")
        if d is None:
            d = int(self.np_random.integers(D))
        elif isinstance(d, bool) or not isinstance(d, (int, np.integer)) or not 0 <= d < D:
            raise ConfigError("options.domain", f"must be an index in 0..{D - 1}, got {d!r}")
        self.core.reset_all(torch.tensor([int(d)]))
        self._path = []
        self._record()
        obs = self._obs()
        return obs, self._info(obs)

    def step(self, action):
        if self.core.state is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        if bool(self.core.state.done[0]):
            raise gym.error.ResetNeeded("the episode is over: call reset()")
        a = int(action)
        if not 0 <= a <= 2:
            raise ConfigError("action", f"must be 0 (forward), 1 (left) or 2 (right), got {action!r}")
        r, term, trunc = self.core.step(torch.tensor([a]))
        self._record()
        obs = self._obs()
        if self.render_mode == "human":
            self.render()
        return obs, float(r[0]), bool(term[0]), bool(trunc[0]), self._info(obs)

    def _figure(self):
        d = self.core.domains[int(self.core.domain[0])]
        h, w = d.shape
        mem = self.core.state.memory[0, :h, :w].cpu().numpy()
        cost = len(self._path) - 1
        return domain_figure(d.occupied, d.start, d.goal, paths=[{"path": np.array(self._path), "label": f"|p| = {cost}",
                                                                  "color": "tab:red"}],
                             memory=mem, title=f"{d.name}: {cost} actions, |p*| = {int(self.core.world.pstar[0])}", size=5.0)

    def render(self):
        if self.render_mode is None or self.core.state is None:
            return None
        fig = self._figure()
        if self.render_mode == "rgb_array":
            return figure_rgb(fig)
        return self._show(fig)

    def _show(self, fig):
        import matplotlib  # local: matplotlib is heavy, and only render_mode='human' needs pyplot
        import matplotlib.pyplot as plt

        if matplotlib.get_backend().lower() in ("agg", "pdf", "svg", "ps", "cairo", "template"):
            raise gym.error.DependencyNotInstalled(
                "render_mode='human' needs a display and an interactive matplotlib backend; use render_mode='rgb_array'")
        img = figure_rgb(fig)
        if self._window is None:
            plt.ion()
            f, ax = plt.subplots()
            ax.axis("off")
            self._window = (f, ax.imshow(img))
        else:
            self._window[1].set_data(img)
        self._window[0].canvas.draw_idle()
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self):
        if self._window is not None:
            import matplotlib.pyplot as plt  # local: see _show

            plt.close(self._window[0])
            self._window = None


def map_env(maps=None, **options) -> NavEnv:
    """``torchnav/Map-v0``: :class:`NavEnv` over the map files or folders ``maps`` (required)."""
    if not maps:
        raise ConfigError("maps", "torchnav/Map-v0 needs maps=[map files or folders] (torchnav/Office-v0 is the office set)")
    return NavEnv(maps=maps, **options)


__all__ = ["NavEnv", "map_env"]
