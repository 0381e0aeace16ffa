"""Every notebook runs top to bottom at a reduced size (its ``parameters`` cell is replaced), from a
working directory outside the repository, and every figure cell shows its figure."""

from __future__ import annotations

import json

import nbformat
import pytest
from nbclient import NotebookClient

from conftest import REPO

REDUCED = {
    "01_world.ipynb": "N_MAPS = 3\nSEED = 0",
    "02_policy.ipynb": "N_MAPS = 2\nSEED = 0",
    "03_training.ipynb": None,  # filled in per test (needs tmp_path)
    "04_transfer.ipynb": None,  # filled in per test
}


def figure_cells_without_png(nb) -> list[int]:
    """Indices of the cells tagged ``figure`` whose outputs hold no ``image/png``."""
    bad = []
    for i, c in enumerate(nb.cells):
        if c.cell_type == "code" and "figure" in c.metadata.get("tags", []):
            if not any("image/png" in o.get("data", {}) for o in c.get("outputs", [])):
                bad.append(i)
    return bad


def test_the_figure_check_catches_a_cell_without_an_image():
    nb = nbformat.v4.new_notebook()
    shown = nbformat.v4.new_code_cell("plt.show()", metadata={"tags": ["figure"]})
    shown.outputs = [nbformat.v4.new_output("display_data", data={"image/png": "iVBOR", "text/plain": "<Figure>"})]
    lost = nbformat.v4.new_code_cell("plt.show()", metadata={"tags": ["figure"]})
    lost.outputs = [nbformat.v4.new_output("stream", name="stdout", text="")]  # what a switched backend leaves
    nb.cells = [shown, lost, nbformat.v4.new_code_cell("1 + 1")]
    assert figure_cells_without_png(nb) == [1]


@pytest.mark.parametrize("name", sorted(REDUCED))
def test_notebook_runs_and_shows_its_figures(name, tmp_path):
    nb = nbformat.read(REPO / "notebooks" / name, as_version=4)
    params = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(params) == 1, "each notebook has exactly one parameters cell"
    small = REDUCED[name]
    if name == "04_transfer.ipynb":  # a tiny transfer run: 40 x 40 floors, a 3-floor prior of width 4, 1 generation
        overrides = ["generations=1", "train_domains.n=2", "heldout_domains.n=2", "prior.domains.n=3", "prior.epochs=1",
                     "prior.channels=4", "frozen_every=1", "paths_every=0"]
        overrides += [f"{t}.{k}=40" for t in ("train_domains", "heldout_domains", "prior.domains") for k in ("height", "width")]
        small = f"CONFIG = 'transfer'\nOVERRIDES = {json.dumps(overrides)}\nRUNS = 'runs'\nRUN_NAME = 'nb'\nN_HELDOUT = 2"
    elif small is None:
        overrides = ["generations=1", "train_domains.n=2", "heldout_domains.n=1", "eval_every=1", "paths_every=1"]
        overrides += [f"{t}.{k}=40" for t in ("train_domains", "heldout_domains") for k in ("height", "width")]
        small = (f"CONFIG = 'quick'\nOVERRIDES = {json.dumps(overrides)}\nRUNS = 'runs'\n"
                 "RUN_NAME = 'nb'\nTUNE_ROUNDS = 1\nCOVER_GENERATIONS = 2")
    params[0].source = small
    for c in nb.cells:
        if c.cell_type == "code":
            assert not c.outputs, f"{name}: outputs must be stripped in git"
    assert any("figure" in c.metadata.get("tags", []) for c in nb.cells)
    cwd = tmp_path / "elsewhere"  # not the notebooks folder: paths must not depend on the working directory
    cwd.mkdir()
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(cwd)}}).execute()
    assert figure_cells_without_png(nb) == [], f"{name}: figure cells without an image"
    if name == "03_training.ipynb":  # runs go into runs/ of the working directory, never into the clone
        assert sorted(x.name for x in (cwd / "runs").iterdir()) == ["nb", "nb-tune"]
    if name == "04_transfer.ipynb":  # trained into runs/nb of the working directory (no run there yet)
        assert (cwd / "runs" / "nb" / "checkpoint.pt").exists()
