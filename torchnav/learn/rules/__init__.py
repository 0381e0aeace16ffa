"""The learning rules, by name: ``[learn] rule = "strength"`` picks :class:`StrengthRule` (the paper's),
``"accuracy"`` :class:`AccuracyRule` (XCS/XCSF over forked samples).

A new rule is a subclass of :class:`~torchnav.learn.rules.base.LearningRule` in a module of its own
and one entry in :data:`RULES` (docs/design.md, "Add a learning rule"). Tested in
tests/learn/test_rules.py.
"""

from __future__ import annotations

from torchnav.learn.rules.base import LearningRule
from torchnav.learn.rules.strength import StrengthRule
from torchnav.learn.rules.accuracy import AccuracyRule

#: name -> rule class (the ``[learn] rule`` of a run file)
RULES: dict[str, type[LearningRule]] = {
    "strength": StrengthRule,
    "accuracy": AccuracyRule,
}


def make_rule(cfg) -> LearningRule:
    """The rule named by ``cfg.rule`` (a :class:`~torchnav.learn.config.LearnConfig`), built on ``cfg``."""
    return RULES[cfg.rule](cfg)


__all__ = ["AccuracyRule", "LearningRule", "RULES", "StrengthRule", "make_rule"]
