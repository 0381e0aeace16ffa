"""The observation: what a policy may know at one step, for ``B`` robots (docs/model.md, section 4).

:class:`Observation` is a frozen record of tensors: the memory map ``[B, H, W] int8`` (``-1 free /
0 unknown / +1 occupied``), the pose ``pos [B, 2] int64`` ``(row, col)`` and ``heading [B] int64``,
the goal ``[B, 2] int64``, the naive planner's action ``naive [B] int64``, the distance fields
``lower`` / ``upper`` ``[B, H, W, 4] int32``, each robot's domain size ``size [B, 2] int64`` and the
``inputs`` that predicate families declare (a learned planner's view, say).
:func:`make_observation` builds it from the world, the state and the
:class:`~torchnav.world.planning.MemoryField` s; the predicate families of
:mod:`torchnav.policy.predicates` read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import torch

from torchnav.errors import ConfigError

__all__ = ["Observation", "make_observation"]


@dataclass(frozen=True)
class Observation:
    """What a policy may know at one step, for ``B`` robots.

    Attributes:
        memory: ``[B, H, W] int8`` the accumulated memory map (``-1 free / 0 unknown / +1 occupied``).
        pos: ``[B, 2] int64`` ``(row, col)``.
        heading: ``[B] int64`` in ``0..3`` (N, E, S, W).
        goal: ``[B, 2] int64`` ``(row, col)`` of the goal.
        naive: ``[B] int64`` the naive policy's action ``pi_0`` (0 forward, 1 left, 2 right).
        lower: ``[B, H, W, 4] int32`` the lower-bound field ``L`` (memory with unknown as free;
            :data:`torchnav.world.kernels.INF` where unreachable), usually a live view of a
            :class:`~torchnav.world.planning.MemoryField`'s ``dist_t``: evaluate predicates before the field
            is next updated.
        upper: ``[B, H, W, 4] int32`` the upper-bound field ``U`` (unknown as occupied), or None. Only
            :class:`Predictive` reads it.
        size: ``[B, 2] int64`` each robot's domain's own ``(H_b, W_b)`` (smaller than ``(H, W)`` for a
            padded domain), or None for unpadded ``(H, W)``. The position, goal and distance
            predicates normalise by it, as the paper's formulas do by the domain's size, so a domain's
            predicates do not depend on the batch it is padded into.
        inputs: what the predicate families read beyond these fields, by name: each value is the
            ``view(state)`` of a *source* a family declared (:meth:`Family.inputs
            <torchnav.policy.predicates.Family.inputs>`), e.g. ``inputs["prior"]``, the learned
            planner's :class:`~torchnav.world.dial.PriorView` (``action [B]``, ``q [B, H, W]``). Each
            value is a ``[B, ...]`` tensor or has ``take(idx)`` (robot selection, as :meth:`take`).

    ``memory, pos, heading, goal, naive`` share one device; ``lower``/``upper`` may live on the CPU.
    :meth:`take` selects robots (every predicate of robot ``b`` depends on row ``b`` only, so
    ``pset(obs.take(b)) == pset(obs)[b : b + 1]``).
    """

    memory: torch.Tensor
    pos: torch.Tensor
    heading: torch.Tensor
    goal: torch.Tensor
    naive: torch.Tensor
    lower: torch.Tensor
    upper: torch.Tensor | None = None
    size: torch.Tensor | None = None
    inputs: Mapping[str, object] = field(default_factory=dict)

    @property
    def batch_size(self) -> int:
        return self.memory.shape[0]

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)``."""
        return tuple(self.memory.shape[1:])

    @property
    def device(self) -> torch.device:
        return self.memory.device

    def sizes(self) -> torch.Tensor:
        """``[B, 2] float32`` each robot's domain size ``(H_b, W_b)`` (see ``size``)."""
        if self.size is not None:
            return self.size.to(device=self.memory.device, dtype=torch.float32)
        H, W = self.shape
        return torch.tensor([[H, W]], dtype=torch.float32, device=self.memory.device).expand(self.batch_size, 2)

    def take(self, idx) -> "Observation":
        """The observation of the robots ``idx`` (an int, a slice, or ``[B'] int64 / bool``), batched."""
        if isinstance(idx, int):
            idx = slice(idx, idx + 1)

        def sel(t):
            if t is None:
                return None
            i = idx.to(t.device) if isinstance(idx, torch.Tensor) else idx
            return t[i]

        return Observation(
            memory=sel(self.memory), pos=sel(self.pos), heading=sel(self.heading), goal=sel(self.goal),
            naive=sel(self.naive), lower=sel(self.lower), upper=sel(self.upper), size=sel(self.size),
            inputs={k: sel(v) if isinstance(v, torch.Tensor) else v.take(idx) for k, v in self.inputs.items()},
        )


def make_observation(world, state, lower_field, upper_field=None, inputs: Mapping[str, object] | None = None) -> Observation:
    """Build the :class:`Observation` of every robot of ``state``.

    Args:
        world: the :class:`~torchnav.world.env.World` (its ``goal`` and device).
        state: the current :class:`~torchnav.world.env.State`.
        lower_field: the :class:`~torchnav.world.planning.MemoryField` with ``unknown="free"`` (``L``); it
            also gives ``pi_0``'s actions (:meth:`~torchnav.world.planning.MemoryField.naive_actions`).
        upper_field: the field with ``unknown="occupied"`` (``U``), needed by :class:`Predictive` only.
        inputs: the sources the predicate families read, by name (:meth:`PredicateSet.inputs
            <torchnav.policy.predicates.PredicateSet.inputs>` of the world, built at the episode's
            start): each source's ``view(state)`` becomes ``Observation.inputs[name]``. Call once per
            state, before the world steps (a source may count its calls, as the learned planner does).

    ``lower``/``upper`` are the fields' own CPU tensors (no copy); everything else is on
    ``world.device``.
    """
    if getattr(lower_field, "unknown", "free") != "free":
        raise ConfigError("lower_field", f"must be a MemoryField with unknown='free', got unknown={lower_field.unknown!r}")
    if upper_field is not None and getattr(upper_field, "unknown", "occupied") != "occupied":
        raise ConfigError(
            "upper_field", f"must be a MemoryField with unknown='occupied', got unknown={upper_field.unknown!r}"
        )
    dev = world.device
    return Observation(
        memory=state.memory,
        pos=state.pos,
        heading=state.heading,
        goal=world.goal.to(dev),
        naive=lower_field.naive_actions(state).to(dev),
        lower=lower_field.dist_t,
        upper=None if upper_field is None else upper_field.dist_t,
        size=world.size.to(dev),
        inputs={name: source.view(state) for name, source in (inputs or {}).items()},
    )
