"""Error types. Every error names the file and line, or the configuration field, that was wrong.

The config records (:mod:`torchnav.learn.config`, :class:`~torchnav.world.env.EnvConfig`, ...) check their
fields with one helper, :func:`check_fields`: each field's type hint and the rules given with its default
(:func:`setting`) say what it takes. Tested in ``tests/learn/test_config.py``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing


class TorchnavError(ValueError):
    """Base class of every error torchnav raises for bad input. The CLI prints it without a traceback."""


class MapFormatError(TorchnavError):
    """A map or scenario file is malformed, or a domain is invalid.

    The message reads ``FILE:LINE: what was wrong (expected ...)``; ``line`` is 1-based or None.
    """

    def __init__(self, source: str, message: str, line: int | None = None):
        self.source = str(source)
        self.line = line
        self.message = message
        where = self.source if line is None else f"{self.source}:{line}"
        super().__init__(f"{where}: {message}")

    def __reduce__(self):  # picklable (a Ray worker's error reaches the driver whole)
        return type(self), (self.source, self.message, self.line)


class ConfigError(TorchnavError):
    """A configuration value is missing, of the wrong type, or out of range. Names the field."""

    def __init__(self, field: str, message: str, source: str | None = None):
        self.field = field
        self.source = source
        self.message = message
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{field}: {message}")

    def __reduce__(self):  # picklable, as MapFormatError
        return type(self), (self.field, self.message, self.source)


# --- the one check of a config record's fields ---------------------------------------------------------

def setting(default=dataclasses.MISSING, *, factory=dataclasses.MISSING, ge=None, gt=None, le=None, lt=None,
            finite: bool = False, choices=None, nonempty: bool = False, why: str = "") -> dataclasses.Field:
    """A config field with its default (or ``factory``) and what it takes beyond its type hint, which
    :func:`check_fields` checks: the bounds ``ge`` (>=), ``gt`` (>), ``le`` (<=), ``lt`` (<) of a number,
    ``finite`` (below infinity), ``choices`` (the allowed values of a string, or of each item of a tuple;
    a tuple, a dict (its keys) or a function of no arguments that returns one, for a registry that must be
    imported late), ``nonempty`` (a tuple) and ``why`` (said after what was expected)."""
    rules = {k: v for k, v in dict(ge=ge, gt=gt, le=le, lt=lt, finite=finite, choices=choices, nonempty=nonempty,
                                   why=why).items() if not (v is None or v is False or v == "")}
    return dataclasses.field(default=default, default_factory=factory, metadata={"rules": rules})


@functools.cache
def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def field_type(cls, name: str) -> tuple[object, bool]:
    """``(type, optional)`` of the field ``name`` of the dataclass ``cls``: ``X | None`` gives ``(X, True)``."""
    hint = _hints(cls)[name]
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        rest = [a for a in typing.get_args(hint) if a is not type(None)]
        return (rest[0] if len(rest) == 1 else hint), len(rest) < len(typing.get_args(hint))
    return hint, False


def tuple_item(kind):
    """The item type of ``tuple[X, ...]``, or None where ``kind`` is no tuple type."""
    return typing.get_args(kind)[0] if typing.get_origin(kind) is tuple else None


def is_kind(value, kind) -> bool:
    """Whether ``value`` is of the field type ``kind``: ``bool`` is no ``int``; an ``int`` is a ``float``;
    ``tuple[X, ...]`` a tuple of ``X``."""
    if kind is bool:
        return isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    item = tuple_item(kind)
    if item is not None:
        return isinstance(value, tuple) and all(is_kind(v, item) for v in value)
    return isinstance(value, kind) if isinstance(kind, type) else True


def type_name(kind) -> str:
    """The TOML-side name of a field type, as the run-file errors say it (``int``, ``float``, ``list``)."""
    return "list" if tuple_item(kind) is not None else getattr(kind, "__name__", str(kind))


def _choices(rules: dict) -> tuple:
    c = rules["choices"]
    c = c() if callable(c) else c
    return tuple(c)


def _bounds(rules: dict) -> str:
    """`` >= 0``, `` in [0, 1)``, ... of a number's rules; "" without bounds."""
    lo = next(((op, rules[op]) for op in ("ge", "gt") if op in rules), None)
    hi = next(((op, rules[op]) for op in ("le", "lt") if op in rules), None)
    if lo and hi:
        return f" in {'[(' [lo[0] == 'gt']}{lo[1]:g}, {hi[1]:g}{'])' [hi[0] == 'lt']}"
    signs = {"ge": ">=", "gt": ">", "le": "<=", "lt": "<"}
    return f" {signs[(lo or hi)[0]]} {(lo or hi)[1]:g}" if lo or hi else ""


def expected(kind, rules: dict, optional: bool = False) -> str:
    """What a field of type ``kind`` with ``rules`` takes, in words: ``an integer >= 1``, ``one of [...]``."""
    if kind is bool:
        what = "true or false"
    elif kind in (int, float):
        article = "a finite" if rules.get("finite") else "an" if kind is int else "a"
        what = f"{article} {'integer' if kind is int else 'number'}{_bounds(rules)}"
    elif tuple_item(kind) is not None:
        item = tuple_item(kind)
        of = (f"of {list(_choices(rules))}" if "choices" in rules else "of strings" if item is str
              else f"of {getattr(item, '__name__', item)}")
        what = f"a {'non-empty ' if rules.get('nonempty') else ''}list {of}"
    elif "choices" in rules:
        what = f"one of {list(_choices(rules))}"
    else:
        what = "a string" if kind is str else getattr(kind, "__name__", str(kind))
    return what + (" or none" if optional else "") + (f" ({rules['why']})" if "why" in rules else "")


_CMP = {"ge": lambda v, b: v >= b, "gt": lambda v, b: v > b, "le": lambda v, b: v <= b, "lt": lambda v, b: v < b,
        "finite": lambda v, b: abs(v) < math.inf}


def _ok(value, kind, rules: dict) -> bool:
    if not is_kind(value, kind):
        return False
    if "choices" in rules:
        allowed = _choices(rules)
        if not all(v in allowed for v in (value if tuple_item(kind) is not None else (value,))):
            return False
    if rules.get("nonempty") and not value:
        return False
    if kind in (int, float):
        return all(_CMP[op](value, rules[op]) for op in _CMP if op in rules)
    return True


def check_fields(obj, prefix: str = "") -> None:
    """Check every field of the dataclass ``obj`` against its type hint (``bool``, ``int``, ``float``
    (an int will do), ``str``, ``tuple[X, ...]`` (a list is stored as a tuple, frozen records too), a
    dataclass, ``X | None``) and the rules of its :func:`setting`. The first that fails raises
    :class:`ConfigError` naming ``prefix + name``, what it takes and what it got, e.g.
    ``learn.beta: must be a number >= 0, got -1.0``. Called by each config record's ``__post_init__``
    (its checks across fields follow it there)."""
    for f in dataclasses.fields(obj):
        value, rules = getattr(obj, f.name), f.metadata.get("rules", {})
        kind, optional = field_type(type(obj), f.name)
        if value is None and optional:
            continue
        if isinstance(value, list) and tuple_item(kind) is not None:
            value = tuple(value)
            object.__setattr__(obj, f.name, value)  # frozen records too: a list would not hash
        if not _ok(value, kind, rules):
            raise ConfigError(prefix + f.name, f"must be {expected(kind, rules, optional)}, got {value!r}")
