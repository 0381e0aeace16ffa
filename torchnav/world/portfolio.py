"""A portfolio of complete planners beside the learned planner ``pi_L``, sharing its prior, and the
robot's own recent past (docs/model.md, section 4b, "The portfolio").

The paper's heuristic predicates ``b^pi[a] = 2 [pi(w) = a] - 1`` work for any complete planner ``pi``. A
:class:`Portfolio` runs several at once for the robots of a world, step by step, beside the ``prior``
family's own ``pi_L`` (its *main* planner): each is a :class:`~torchnav.world.dial.PriorPlanner` from a
plan string (:func:`parse_plan`):

* ``"cautious=K"``: the cautious planner, an unknown cell costs ``K`` (``pi_L`` with ``q = 1`` on every
  unknown cell and ``lam = K - 1``: Dial's search with the same tie-breaks as ``pi_L``);
* any of ``lam=L``, ``price=P``, ``trust=T``, ``skill_range=LO/HI``, ``skill_cells=N`` (e.g. ``"lam=3"``,
  ``"price=excess"``): ``pi_L`` with these settings (the others the main planner's), priced from the
  same prior. A plan whose settings are the main planner's, or another plan's, is refused.

Every planner refreshes with the main one (``refresh``) on the same memory, so the prior network runs
once a refresh however many planners price from it (:class:`SharedOccupancy`; tested by counting).
The view also says what the robot did: ``last [B] int64``, the action that led to this state (read from
the two states: a turn changes the heading, a forward, blocked or not, does not; ``-1`` at an episode's
start, for a robot that was done, and where the state is not one step after the last one viewed) and ``off [B, 1 + P] bool``, whether that action was not what ``pi_L`` (column 0) or plan ``k``
(column ``k``) chose at the previous state, so that a rule can see that the robot just left a planner.

Shapes: ``B`` robots, ``P`` plans; ``plans [B, P] int64`` each plan's action (0 forward, 1 left, 2 right).
Tested in ``tests/world/test_portfolio.py``.
"""

from __future__ import annotations

import torch

from torchnav.errors import ConfigError
from torchnav.world.dial import PLANNER_SETTINGS, PriorPlanner, PriorView, check_planner
from torchnav.world.headings import action_between

__all__ = ["ConstantOccupancy", "Portfolio", "SharedOccupancy", "check_portfolio", "parse_plan", "plan_label"]

#: the settings a ``pi_L`` plan may set (the rest are the main planner's; ``refresh`` is shared by all)
PLAN_KEYS = tuple(k for k in PLANNER_SETTINGS if k != "refresh")


def parse_plan(text: str, base: dict) -> dict:
    """The planner settings of the plan string ``text`` (see the module doc) over the main planner's
    ``base`` (``lam, refresh, price, trust, skill_range, skill_cells``): a dict of the same keys plus
    ``cautious`` (``K``, or None for a ``pi_L`` plan). A bad string raises :class:`ConfigError` naming
    ``prior.portfolio``, the plan and what was expected."""
    field = "prior.portfolio"
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(field, f"each plan must be a string such as 'cautious=3' or 'lam=3,price=excess', got {text!r}")
    items = {}
    for item in text.split(","):
        key, eq, raw = (x.strip() for x in item.partition("="))
        if not eq or not raw:
            raise ConfigError(field, f"plan {text!r}: expected KEY=VALUE items separated by commas, got {item!r}")
        if key in items:
            raise ConfigError(field, f"plan {text!r}: {key} given twice")
        items[key] = raw
    out = {**base, "cautious": None}
    if "cautious" in items:
        if len(items) > 1:
            raise ConfigError(field, f"plan {text!r}: 'cautious=K' takes no other settings")
        try:
            k = float(items["cautious"])
        except ValueError:
            k = float("nan")
        if not 1 <= k < 1e6:
            raise ConfigError(field, f"plan {text!r}: the cautious cost K must be a number >= 1, got {items['cautious']!r}")
        out.update(cautious=k, lam=k - 1, price="absolute", trust="always")
        return out
    unknown = sorted(set(items) - set(PLAN_KEYS))
    if unknown:
        raise ConfigError(field, f"plan {text!r}: unknown setting {unknown[0]!r} (expected cautious, or any of {list(PLAN_KEYS)})")
    for key, raw in items.items():
        try:
            out[key] = (float(raw) if key in ("lam", "skill_cells") else
                        tuple(float(x) for x in raw.split("/")) if key == "skill_range" else raw)
        except ValueError:
            what = "two numbers LO/HI" if key == "skill_range" else "a number"
            raise ConfigError(field, f"plan {text!r}: {key} must be {what}, got {raw!r}") from None
    try:
        check_planner(out["lam"], out["refresh"], out["price"], out["trust"], out["skill_range"], out["skill_cells"])
    except ConfigError as e:
        raise ConfigError(field, f"plan {text!r}: {e.field.removeprefix('prior.')} {e.message}") from None
    return out


def _settings_key(kw: dict) -> tuple:
    return tuple(sorted((k, tuple(v) if isinstance(v, (list, tuple)) else v) for k, v in kw.items()))


def plan_label(text: str) -> str:
    """A plan string without spaces, as the predicate names and ``torchnav genes`` show it."""
    return "".join(text.split())


def check_portfolio(plans, base: dict) -> tuple[str, ...]:
    """``plans`` as a tuple of plan strings (without spaces), each checked (:func:`parse_plan`) over
    ``base``; a plan that is the main planner, or the same planner as another plan, is refused."""
    if isinstance(plans, str) or not isinstance(plans, (list, tuple)):
        raise ConfigError("prior.portfolio", f"must be a list of plan strings, got {plans!r}")
    seen = {_settings_key({**base, "cautious": None}): "the family's own planner (pi_L)"}
    for p in plans:
        key = _settings_key(parse_plan(p, base))
        if key in seen:
            raise ConfigError("prior.portfolio", f"plan {p!r} is the same planner as {seen[key]}")
        seen[key] = repr(p)
    return tuple(plan_label(p) for p in plans)


class ConstantOccupancy:
    """The occupancy model of the cautious planner: ``q = 1`` on every unknown cell (known cells exact)."""

    def occupancy(self, memory: torch.Tensor, goal: torch.Tensor, size: torch.Tensor | None = None) -> torch.Tensor:
        """``q [B, H, W] float32`` for ``memory [B, H, W] int8``."""
        return torch.where(memory == 0, 1.0, (memory == 1).to(torch.float32))


class SharedOccupancy:
    """An occupancy model shared by several planners of the same robots: a call with the same
    ``memory``, ``goal`` and ``size`` as the last one returns the last ``q`` instead of running the model
    again (``calls`` counts the model's runs). Build one per episode (the model must not change in it)."""

    def __init__(self, model):
        self.model = model
        self.calls = 0
        self._last = None

    def occupancy(self, memory: torch.Tensor, goal: torch.Tensor, size: torch.Tensor | None = None) -> torch.Tensor:
        last = self._last
        if (last is not None and last[0].shape == memory.shape and torch.equal(last[0], memory)
                and torch.equal(last[1], goal) and (size is None) == (last[2] is None)
                and (size is None or torch.equal(last[2], size))):
            return last[3]
        q = self.model.occupancy(memory, goal, size)
        self.calls += 1
        self._last = (memory.clone(), goal.clone(), None if size is None else size.clone(), q)
        return q


class Portfolio:
    """The main learned planner and the planners of ``plans`` (plan strings) for the robots of ``world``,
    step by step; :meth:`view` is a :class:`~torchnav.world.dial.PriorView` with ``plans``, ``last`` and
    ``off`` (see the module doc). ``settings``: the main planner's (``lam, refresh, price, trust,
    skill_range, skill_cells``)."""

    def __init__(self, model, world, settings: dict, plans):
        self.world, self.labels = world, check_portfolio(plans, settings)
        self.shared = SharedOccupancy(model)
        self.main = PriorPlanner(self.shared, world, **settings)
        self.plans = []
        for text in plans:
            kw = parse_plan(text, settings)
            occ = self.shared if kw.pop("cautious") is None else ConstantOccupancy()
            self.plans.append(PriorPlanner(occ, world, **kw))
        self._prev = None  # (state, actions [B, 1 + P]) of the last view
        self._last_view = None

    @property
    def trust(self) -> torch.Tensor:
        """``[B] float32`` the main planner's trust (:attr:`PriorPlanner.trust`)."""
        return self.main.trust

    def view(self, state) -> PriorView:
        """The view for ``state``, asked once per state in the episode's order (asked again for the same
        state object, the same view)."""
        if self._last_view is not None and self._last_view[0] is state:
            return self._last_view[1]
        main = self.main.view(state)
        acts = [main.action] + [p.view(state).action for p in self.plans]
        now = torch.stack(acts, 1)
        B, dev = now.shape[0], now.device
        last = torch.full((B,), -1, dtype=torch.int64, device=dev)
        off = torch.zeros((B, now.shape[1]), dtype=torch.bool, device=dev)
        if self._prev is not None:
            before, chose = self._prev
            h0, h1 = before.heading.to(dev), state.heading.to(dev)
            moved = ~before.done.to(dev) & (state.steps.to(dev) == before.steps.to(dev) + 1)
            last = torch.where(moved, action_between(h0, h1), -1)
            off = (chose != last[:, None]) & moved[:, None]
        self._prev = (state, now)
        view = PriorView(action=main.action, q=main.q, plans=now[:, 1:], last=last, off=off)
        self._last_view = (state, view)
        return view
