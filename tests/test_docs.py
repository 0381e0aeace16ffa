"""The docs state the present: the tables of docs/design.md and the README against the code they
describe (the predicate families, the presets, the CLI's commands and options, the learning rules),
the docs' worked examples run as written, their links resolve, and the README's numbers are the ones
docs/results.md gives with their commands (issue 28, item 6)."""

from __future__ import annotations

import argparse
import dataclasses
import re

import pytest
import torch

from conftest import REPO

README = REPO / "README.md"
DESIGN = REPO / "docs" / "design.md"
RESULTS = REPO / "docs" / "results.md"
CHANGELOG = REPO / "CHANGELOG.md"


# ---------------------------------------------------------------------------------------------- parsing
def section(path, heading: str) -> str:
    """The text of the section of ``path`` whose heading line is ``heading`` (``'## X'``), up to the next
    heading of the same or a higher level."""
    text = path.read_text()
    level = heading.split(" ", 1)[0]
    m = re.search(rf"^{re.escape(heading)}\n", text, re.M)
    assert m, f"{path.name} has no section {heading!r}"
    rest = text[m.end():]
    end = re.search(rf"^#{{1,{len(level)}}} ", rest, re.M)
    return rest[: end.start()] if end else rest


def tables(text: str) -> list[list[list[str]]]:
    """Every markdown table in ``text``: a list of rows (header first, the ``|---|`` line dropped), each a
    list of cells (``\\|`` kept inside a cell)."""
    out, cur = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
            if not all(set(c) <= set("-: ") for c in cells):
                cur.append(cells)
        elif cur:
            out.append(cur)
            cur = []
    return out


def table_with(text: str, header: str) -> list[list[str]]:
    """The body rows of the one table of ``text`` whose first header cell is ``header``."""
    found = [t for t in tables(text) if t[0][0] == header]
    assert len(found) == 1, f"expected one table headed {header!r}, found {len(found)}"
    return found[0][1:]


def code(text: str) -> list[str]:
    """The backticked words of a cell: ``"`a`, `b`"`` -> ``["a", "b"]``."""
    return re.findall(r"`([^`]+)`", text)


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, re.S)


def family_registry() -> dict:
    """name -> class: the predicate family registry of torchnav/policy/predicates.py."""
    from torchnav.policy import predicates

    return getattr(predicates, "FAMILY_CLASSES", None) or predicates.FAMILIES


def subcommands() -> dict[str, argparse.ArgumentParser]:
    from torchnav.cli import build_parser

    ap = build_parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


# ------------------------------------------------------------------------------------------ predicates
def test_the_design_pages_family_table_is_the_family_registry():
    FAMILIES = family_registry()
    rows = table_with(section(DESIGN, "## Predicates"), "family")
    names = [code(r[0])[0] for r in rows]
    assert len(names) == len(set(names)), "a family appears twice"
    assert set(names) == set(FAMILIES), (f"documented but not in FAMILIES: {sorted(set(names) - set(FAMILIES))}; "
                                         f"in FAMILIES but not documented: {sorted(set(FAMILIES) - set(names))}")


def test_the_design_pages_preset_table_is_each_presets_layout():
    from torchnav.policy.predicates import PRESETS, predicate_set

    rows = table_with(section(DESIGN, "## Predicates"), "preset")
    documented = {code(r[0])[0]: code(r[1]) for r in rows}
    assert set(documented) == set(PRESETS)
    for name, families in documented.items():
        assert list(predicate_set(name, 12, 12).slices) == families, name


# --------------------------------------------------------------------------------------------- the CLI
def test_the_design_pages_command_table_is_the_parsers_commands():
    rows = table_with(section(DESIGN, "## The command line in detail"), "command")
    names = [code(r[0])[0] for r in rows]
    assert sorted(names) == sorted(subcommands())


def test_the_readmes_command_table_has_every_command_and_only_real_options():
    """Each row's first backticked command is ``torchnav COMMAND ...``; every ``--option`` and ``-x`` it
    shows is one that COMMAND's parser takes."""
    parsers = subcommands()
    rows = table_with(README.read_text(), "command")
    seen = []
    for cell, _ in rows:
        for usage in code(cell):
            words = usage.split()
            assert words[0] == "torchnav" and words[1] in parsers, usage
            seen.append(words[1])
            known = {s for a in parsers[words[1]]._actions for s in a.option_strings}
            shown = set(re.findall(r"(?<![\w-])(--?[a-z][\w-]*)", usage))
            assert shown <= known, f"{usage}: {sorted(shown - known)} not options of torchnav {words[1]}"
    assert sorted(set(seen)) == sorted(parsers), "the README's command table misses a command"


# ----------------------------------------------------------------------------------- a learning rule
RULE_FILES = ("torchnav/learn/rules/base.py", "torchnav/learn/rules/strength.py", "torchnav/learn/rules/__init__.py",
              "torchnav/learn/state.py", "tests/learn/test_rules.py")


def test_the_learning_rule_example_names_files_and_methods_that_exist():
    from torchnav.learn.rules import RULES, LearningRule, StrengthRule
    from torchnav.learn.state import GeneStats

    text = section(DESIGN, "### Add a learning rule")
    for f in RULE_FILES:
        assert f in text and (REPO / f).is_file(), f
    assert RULES["strength"] is StrengthRule
    methods = {code(r[0])[0].split("(")[0] for r in table_with(text, "method")}
    own = {k for k, v in vars(LearningRule).items() if callable(v) and not k.startswith("_")}
    assert methods == own, f"the table's methods {sorted(methods)} against LearningRule's {sorted(own)}"
    stats = [f.name for f in dataclasses.fields(GeneStats) if f.name != "G"]
    listed = re.search(r"`GeneStats` \(`torchnav/learn/state.py`.*?\):(.*?)\. ", text, re.S).group(1)
    assert code(listed) == stats
    tests = (REPO / "tests/learn/test_rules.py").read_text()
    assert "class FrozenRule(StrengthRule)" in tests and "def test_a_new_rule_is_a_class_and_a_registry_entry" in tests


def _tiny(rule: str):
    from torchnav.learn.config import from_dict

    return from_dict({
        "name": "docs", "generations": 1, "seed": 0, "predicates": "heuristic", "eval_every": 0, "paths_every": 0,
        "train_domains": {"n": 2, "seed": 0, "height": 30, "width": 30}, "heldout_domains": {"n": 0},
        "learn": {"rule": rule, "cover": False, "capacity": 8, "active_size": 6, "min_life": 5, "n_new": 1, "n_mutate": 1,
                  "n_crossover": 0, "n_action_mutate": 0, "beta": 5.0, "p_add_term": 0.3, "keep_seeds": False,
                  "cover": False},
        "pools": [{"name": "supervised", "potential": "supervised"}],
    })


def test_the_learning_rule_example_trains_as_the_page_says(monkeypatch):
    """design.md's ``FrozenRule``, registered under its name, is what ``[learn] rule`` picks: its seeds
    keep their seed weight through a generation, where the strength rule's move."""
    from torchnav.learn.rules import RULES, LearningRule
    from torchnav.learn.train import Trainer

    (block,) = python_blocks(section(DESIGN, "### Add a learning rule"))
    ns: dict = {}
    exec(compile(block, "docs/design.md", "exec"), ns)
    rule = ns["FrozenRule"]
    assert issubclass(rule, LearningRule) and rule.name == "frozen"
    monkeypatch.setitem(RULES, "frozen", rule)
    frozen = Trainer(_tiny("frozen"), None, log=False)
    assert isinstance(frozen.rule, rule)
    frozen.train()
    w_seed = frozen.cfg.learn.w_seed
    assert frozen.pool.alive[:, :3].all() and torch.all(frozen.pool.weight[:, :3] == w_seed)
    moved = Trainer(_tiny("strength"), None, log=False)
    moved.train()
    assert not torch.all(moved.pool.weight[:, :3] == w_seed)


# ------------------------------------------------------------------------------------- a new family
def test_the_predicate_family_example_computes_what_its_docstring_says(monkeypatch):
    """design.md's ``GoalAhead`` against ``(g - p) . d / (H + W)`` worked out per robot in plain Python,
    along pi_0's episodes on two floors; registered as the page says, a preset and the GA's family list
    take it."""
    from torchnav import make_world, office, reset, step
    from torchnav.policy import predicates
    from torchnav.policy.observation import make_observation
    from torchnav.world.headings import DC, DR
    from torchnav.world.planning import MemoryField

    (block,) = python_blocks(section(DESIGN, "### Add a predicate family"))
    ns: dict = {}
    exec(compile(block, "docs/design.md", "exec"), ns)
    fam = ns["GoalAhead"]()
    assert issubclass(type(fam), predicates.Family) and fam.names == ["goal.ahead"]
    world = make_world(office(n=2, seed=0, height=30, width=24))
    state, seen = reset(world)
    field = MemoryField(world, state)
    for _ in range(25):
        obs = make_observation(world, state, field)
        got = fam(obs)
        assert got.shape == (2, 1) and got.dtype == torch.float32
        for b in range(2):
            (pr, pc), (gr, gc), h = state.pos[b].tolist(), world.goal[b].tolist(), int(state.heading[b])
            want = ((gr - pr) * DR[h] + (gc - pc) * DC[h]) / (30 + 24)
            assert abs(float(got[b, 0]) - want) < 1e-6 and -1 < want < 1
        state, seen = step(world, state, field.naive_actions(state))
        field.update(seen)
    monkeypatch.setitem(family_registry(), fam.family_name, type(fam))
    monkeypatch.setitem(predicates.PRESETS, "heuristic+goal", predicates.PRESETS["heuristic"] + (type(fam),))
    pset = predicates.predicate_set("heuristic+goal", 30, 24)
    assert list(pset.slices)[-1] == "goal_ahead" and pset.names[-1] == "goal.ahead"
    assert pset.family_mask(["goal_ahead"]).sum() == 1


# ------------------------------------------------------------------------------------- the pages' text
def test_the_pages_have_their_size():
    assert len(README.read_text().splitlines()) <= 200
    assert len(RESULTS.read_text().splitlines()) <= 465  # 450 before the accuracy rule's section


def test_no_dated_timings_in_the_readme_or_the_results():
    for path in (README, RESULTS):
        dates = re.findall(r"\b20\d\d-\d\d-\d\d\b", path.read_text())
        assert not dates, f"{path.name} dates its measurements ({dates[:3]}): a time is a range with its command"


def _numbers(text: str) -> set[str]:
    """The decimal numbers of ``text`` (``1.680``, ``0.6``; not versions such as ``2.13.0``)."""
    return set(re.findall(r"(?<![\w.])\d+\.\d+(?!\.?\d)", text))


def test_the_readmes_numbers_are_the_results_pages():
    """Every decimal number the README gives (costs, ratios, shares) is one docs/results.md gives with
    its command; the README's code blocks are left out (thresholds and arguments, not results)."""
    readme = re.sub(r"```.*?```", "", README.read_text(), flags=re.S)
    missing = sorted(_numbers(readme) - _numbers(RESULTS.read_text()))
    assert not missing, f"numbers in the README that docs/results.md does not give: {missing}"


def test_the_transfer_tables_pi_l_row_gives_its_deviating_steps_three_ways():
    """held-out / real maps / training floors, as the cautious row does (issue 28, item 8)."""
    rows = table_with(README.read_text(), "policy")
    header = tables(README.read_text())
    col = next(t for t in header if t[0][0] == "policy")[0].index("deviating steps")
    pil = [r for r in rows if "learned planner pi_L" in r[0]]
    assert len(pil) == 1 and re.fullmatch(r"\d+\.\d% / \d+\.\d% / \d+\.\d%", pil[0][col]), pil
    cautious = [r for r in rows if r[0].startswith("cautious")]
    assert len(cautious) == 1 and cautious[0][col].count("/") == 2


def test_every_price_and_trust_rule_the_docs_name_is_one_the_code_has():
    """No result of a rule the code cannot run (the trust variants of an earlier page: pseudo-counts,
    confidence bounds)."""
    try:
        from torchnav.world.dial import PRICES, TRUSTS
    except ImportError:
        from torchnav.policy.prior import PRICES, TRUSTS
    for path in (README, RESULTS, REPO / "docs" / "model.md"):
        text = path.read_text()
        for kind, names in (("trust", TRUSTS), ("price", PRICES)):
            used = set(re.findall(rf'{kind} = "(\w+)"', text))
            assert used <= set(names), f"{path.name}: {kind} rules {sorted(used - set(names))} are not in the code"
        assert "pseudo-count" not in text and "confidence bound" not in text, path.name


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_the_links_between_pages_resolve():
    """Every ``[text](FILE.md#anchor)`` of the README, docs/ and CHANGELOG.md names a file that exists
    and one of its headings."""
    pages = [README, CHANGELOG, *sorted((REPO / "docs").glob("*.md"))]
    for page in pages:
        for target, anchor in re.findall(r"\]\(([^)#\s]*\.md)?(?:#([\w-]+))?\)", page.read_text()):
            if not target and not anchor:
                continue
            dest = (page.parent / target).resolve() if target else page
            assert dest.is_file(), f"{page.name} links to {target}, which does not exist"
            if anchor:
                slugs = {_slug(h) for h in re.findall(r"^#+ (.*)$", dest.read_text(), re.M)}
                assert anchor in slugs, f"{page.name} links to {target}#{anchor}: no such heading in {dest.name}"


def _sources():
    """The text files that point into the docs: the package, its configs, the tests, the benchmarks, the
    notebooks' builder, pyproject.toml and the pages themselves."""
    for folder in ("torchnav", "tests", "benchmarks", "notebooks", "docs"):
        for f in sorted((REPO / folder).rglob("*")):
            if f.suffix in (".py", ".toml", ".md") and "__pycache__" not in f.parts:
                yield f
    yield from (REPO / "pyproject.toml", README, CHANGELOG)


def test_pointers_into_the_docs_name_real_sections():
    """``(docs/design.md, "The world")``, ``README, "..."`` and ``docs/model.md, section 6c`` in a
    docstring, comment or page name a heading of that page (a title may be a heading's beginning)."""
    pages = {"README": README, "README.md": README, "design.md": DESIGN, "results.md": RESULTS,
             "model.md": REPO / "docs" / "model.md", "sweeps.md": REPO / "docs" / "sweeps.md"}
    heads = {k: re.findall(r"^#+ (.*)$", v.read_text(), re.M) for k, v in pages.items()}
    bad = []
    for f in _sources():
        if f == REPO / "tests" / "test_docs.py":
            continue
        text = f.read_text()
        for page, title in re.findall(r"(?<![\w/])(README(?:\.md)?|(?:docs/)?(?:design|results|model|sweeps)\.md),? \"([^\"]+)\"", text):
            if not any(h.startswith(title) for h in heads[page.split("/")[-1]]):
                bad.append(f"{f.relative_to(REPO)}: {page}, {title!r}")
        for page, nums in re.findall(r"(model\.md)\)?,? sections? ([0-9][a-z]?(?:(?:-| and |, )[0-9]?[a-z])*)", text):
            for num in re.findall(r"[0-9]+[a-z]?", nums):
                if not any(h.startswith(f"{num}. ") for h in heads["model.md"]):
                    bad.append(f"{f.relative_to(REPO)}: model.md, section {num}")
    assert not bad, "pointers to no section: " + "; ".join(bad)


def test_the_changelog_names_the_checkpoint_version_the_code_writes():
    from torchnav.learn import runs

    text = CHANGELOG.read_text()
    assert f"checkpoint version {runs.CKPT_VERSION}" in text.lower()
    assert "[learn] rule" in text and "GeneStats" in text


def test_the_readmes_gym_snippet_runs(monkeypatch):
    """The README's second Python block (the Gymnasium environment), as written, from the clone's root."""
    pytest.importorskip("gymnasium")
    if not (REPO.parent / "shared" / "maps" / "movingai").is_dir():
        pytest.skip("the snippet's Map-v0 line reads ../shared/maps/movingai, which this machine lacks")
    block = python_blocks(README.read_text())[1]
    assert 'gym.make("torchnav/Office-v0"' in block
    monkeypatch.chdir(REPO)
    ns: dict = {}
    exec(compile(block, "README.md", "exec"), ns)
    assert ns["obs"]["window"].shape == (11, 11) and ns["reward"] < 0 and ns["vec"].num_envs == 64
