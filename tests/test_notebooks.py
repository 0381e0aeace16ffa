"""Every notebook runs top to bottom at a reduced size (its ``parameters`` cell is replaced) and every
figure cell shows its figure; 03 and 04 from ``notebooks/``, the working folder ``jupyter lab`` and
``nbconvert`` give them, where they must use the clone's ``runs/`` (what ``torchnav train`` in the clone
writes), never ``notebooks/runs/``. The full runs are the slow tier; the fast tier keeps the figure
check and the runs-folder rule of both training notebooks (their first cells only)."""

from __future__ import annotations

import json
import shutil
import uuid

import nbformat
import pytest
from nbclient import NotebookClient

from conftest import REPO

NOTEBOOKS = REPO / "notebooks"
REDUCED = {
    "01_world.ipynb": "N_MAPS = 3\nSEED = 0",
    "02_policy.ipynb": "N_MAPS = 2\nSEED = 0",
    "03_training.ipynb": None,  # filled in per test (a run name of its own)
    "04_transfer.ipynb": None,  # filled in per test
    "05_accuracy.ipynb": None,  # filled in per test
}


def figure_cells_without_png(nb) -> list[int]:
    """Indices of the cells tagged ``figure`` whose outputs hold no ``image/png``."""
    bad = []
    for i, c in enumerate(nb.cells):
        if c.cell_type == "code" and "figure" in c.metadata.get("tags", []):
            if not any("image/png" in o.get("data", {}) for o in c.get("outputs", [])):
                bad.append(i)
    return bad


def printed(nb) -> str:
    """Everything the notebook's code cells printed."""
    return "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
                   if o.get("output_type") == "stream")


def parameters(name: str, run_name: str = "nb") -> str:
    """The reduced parameters cell of notebook ``name``; RUNS stays None (the clone's runs/)."""
    if name == "04_transfer.ipynb":  # a tiny transfer run: 40 x 40 floors, a 3-floor prior of width 4, 1 generation
        overrides = ["generations=1", "train_domains.n=2", "heldout_domains.n=2", "prior.domains.n=3", "prior.epochs=1",
                     "prior.channels=4", "frozen_every=1", "paths_every=0"]
        overrides += [f"{t}.{k}=40" for t in ("train_domains", "heldout_domains", "prior.domains") for k in ("height", "width")]
        return f"CONFIG = 'transfer'\nOVERRIDES = {json.dumps(overrides)}\nRUNS = None\nRUN_NAME = {run_name!r}\nN_HELDOUT = 2"
    if name == "05_accuracy.ipynb":  # a tiny accuracy run: 30 x 30 floors, a 2-floor prior of width 4, 1 generation
        overrides = ["generations=1", "train_domains.n=2", "heldout_domains.n=1", "prior.domains.n=2", "prior.epochs=1",
                     "prior.channels=4", "learn.accuracy.every=15", "learn.accuracy.rounds=0"]
        overrides += [f"{t}.{k}=30" for t in ("train_domains", "heldout_domains", "prior.domains") for k in ("height", "width")]
        return f"CONFIG = 'accuracy'\nOVERRIDES = {json.dumps(overrides)}\nRUNS = None\nRUN_NAME = {run_name!r}\nFLOOR = 0"
    if name == "03_training.ipynb":
        overrides = ["generations=1", "train_domains.n=2", "heldout_domains.n=1", "eval_every=1", "paths_every=1"]
        overrides += [f"{t}.{k}=40" for t in ("train_domains", "heldout_domains") for k in ("height", "width")]
        return (f"CONFIG = 'quick'\nOVERRIDES = {json.dumps(overrides)}\nRUNS = None\n"
                f"RUN_NAME = {run_name!r}\nTUNE_ROUNDS = 1\nCOVER_GENERATIONS = 2")
    return REDUCED[name]


def reduced(name: str, run_name: str = "nb"):
    """The notebook with its parameters cell replaced (its outputs checked stripped, as in git)."""
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    params = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(params) == 1, "each notebook has exactly one parameters cell"
    params[0].source = parameters(name, run_name)
    for c in nb.cells:
        if c.cell_type == "code":
            assert not c.outputs, f"{name}: outputs must be stripped in git"
    return nb


def execute(nb, cwd):
    """Run ``nb`` in a fresh kernel whose working folder is ``cwd`` (as jupyter starts it beside the file)."""
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(cwd)}}).execute()
    return nb


def upto(nb, marker: str):
    """``nb`` cut after its first code cell whose source holds ``marker``."""
    i = next(i for i, c in enumerate(nb.cells) if c.cell_type == "code" and marker in c.source)
    nb.cells = nb.cells[: i + 1]
    return nb


@pytest.fixture
def clone_run():
    """A run name of this test's own in the clone's ``runs/`` (removed afterwards, with ``runs/`` if the
    test made it); and that nothing appears in ``notebooks/runs/``."""
    runs = REPO / "runs"
    had_runs, had_nb_runs = runs.exists(), (NOTEBOOKS / "runs").exists()
    name = f"test-notebook-{uuid.uuid4().hex[:8]}"
    try:
        yield name
    finally:
        for d in runs.glob(f"{name}*"):
            shutil.rmtree(d)
        if not had_runs and runs.exists() and not any(runs.iterdir()):
            runs.rmdir()
    assert had_nb_runs or not (NOTEBOOKS / "runs").exists(), "a notebook wrote into notebooks/runs/"


def test_the_figure_check_catches_a_cell_without_an_image():
    nb = nbformat.v4.new_notebook()
    shown = nbformat.v4.new_code_cell("plt.show()", metadata={"tags": ["figure"]})
    shown.outputs = [nbformat.v4.new_output("display_data", data={"image/png": "iVBOR", "text/plain": "<Figure>"})]
    lost = nbformat.v4.new_code_cell("plt.show()", metadata={"tags": ["figure"]})
    lost.outputs = [nbformat.v4.new_output("stream", name="stdout", text="")]  # what a switched backend leaves
    nb.cells = [shown, lost, nbformat.v4.new_code_cell("1 + 1")]
    assert figure_cells_without_png(nb) == [1]


def test_the_transfer_notebook_states_the_shipped_planners_price():
    """The text of 04 names the price transfer.toml's planner uses, and the values match the config."""
    from torchnav.learn.config import load_config

    cfg = load_config(REPO / "torchnav" / "configs" / "transfer.toml")
    text = nbformat.read(NOTEBOOKS / "04_transfer.ipynb", as_version=4).cells[0].source
    assert (cfg.prior.price, cfg.prior.trust, tuple(cfg.prior.skill_range), cfg.prior.lam) == (
        "absolute", "skill", (0.1, 0.25), 10.0)
    assert '`price = "absolute"`, `trust = "skill"`, `skill_range = [0.1, 0.25]` and the default `lam = 10`' in text
    assert "$1 + \\lambda\\, t\\, q$" in text and "(s - 0.1) / 0.15" in text


def test_the_notebooks_are_what_the_build_script_writes(tmp_path):
    """notebooks/*.ipynb are generated: the script's output is what git holds (no hand edit lost)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("_build_notebooks", NOTEBOOKS / "_build_notebooks.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    script.build(tmp_path)
    for name in REDUCED:
        assert (tmp_path / name).read_text() == (NOTEBOOKS / name).read_text(), f"{name}: run notebooks/_build_notebooks.py"


def test_the_training_notebooks_find_the_clones_runs_folder(tmp_path):
    """03's and 04's first cells in one kernel started in notebooks/ (as jupyter does), then moved to the
    clone's root, then to a folder outside any clone (its runs/, as the torchnav command), then with an
    explicit RUNS (relative to the working folder)."""
    cells = []
    for name, shown in (("03_training.ipynb", "RUNS"), ("04_transfer.ipynb", "run_dir")):
        nb = upto(reduced(name), "RUNS = Path(RUNS)")
        params = next(c for c in nb.cells if "parameters" in c.metadata.get("tags", []))
        setup = [c for c in nb.cells[nb.cells.index(params):] if c.cell_type == "code"]
        for where, runs in ((NOTEBOOKS, None), (REPO, None), (tmp_path, None), (tmp_path, "mine")):
            cells.append(nbformat.v4.new_code_cell(f"import os; os.chdir({str(where)!r})"))
            cells += [nbformat.v4.new_code_cell(c.source.replace("RUNS = None", f"RUNS = {runs!r}")) for c in setup]
            cells.append(nbformat.v4.new_code_cell(f"print('=>', {shown})"))
    nb = nbformat.v4.new_notebook(cells=cells, metadata={"kernelspec": {"name": "python3", "display_name": "Python 3"}})
    got = [ln[3:] for ln in printed(execute(nb, NOTEBOOKS)).splitlines() if ln.startswith("=> ")]
    want = [REPO / "runs", REPO / "runs", tmp_path.resolve() / "runs", tmp_path.resolve() / "mine"]
    assert got == [str(w) for w in want] + [str(w / "nb") for w in want]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["01_world.ipynb", "02_policy.ipynb"])
def test_notebook_runs_and_shows_its_figures(name, tmp_path):
    nb = reduced(name)
    assert any("figure" in c.metadata.get("tags", []) for c in nb.cells)
    execute(nb, tmp_path)  # a working folder outside the clone: these two write nothing
    assert figure_cells_without_png(nb) == [], f"{name}: figure cells without an image"


@pytest.mark.slow
def test_the_training_notebook_writes_into_the_clones_runs(clone_run):
    nb = execute(reduced("03_training.ipynb", clone_run), NOTEBOOKS)
    assert figure_cells_without_png(nb) == []
    assert sorted(x.name for x in (REPO / "runs").glob(f"{clone_run}*")) == [clone_run, f"{clone_run}-tune"]
    assert (REPO / "runs" / clone_run / "checkpoint.pt").exists()


@pytest.mark.slow
def test_the_transfer_notebook_trains_once_then_loads_the_clones_run(clone_run):
    """No run yet: 04 trains it into the clone's runs/ (as `torchnav train --config transfer` would);
    run again from notebooks/, it loads that run and trains nothing."""
    nb = execute(reduced("04_transfer.ipynb", clone_run), NOTEBOOKS)
    assert figure_cells_without_png(nb) == []
    ck = REPO / "runs" / clone_run / "checkpoint.pt"
    assert "training the prior" in printed(nb) and ck.exists()
    stamp = ck.stat().st_mtime_ns
    again = printed(execute(upto(reduced("04_transfer.ipynb", clone_run), "load_run(run_dir)"), NOTEBOOKS))
    assert f"loading the run in {REPO / 'runs' / clone_run}" in again and "training the prior" not in again
    # the price the notebook's text says the shipped planner uses
    assert "the planner: price 'absolute' with trust 'skill', lam = 10" in again
    assert ck.stat().st_mtime_ns == stamp


@pytest.mark.slow
def test_the_accuracy_notebook_shows_where_the_rules_left_pi_L(clone_run):
    nb = execute(reduced("05_accuracy.ipynb", clone_run), NOTEBOOKS)
    assert figure_cells_without_png(nb) == []
    out = printed(nb)
    assert "left pi_L at" in out and "predicts" in out and "fitness" in out
    assert (REPO / "runs" / clone_run / "checkpoint.pt").exists()
