"""Every notebook runs top to bottom at a reduced size (its ``parameters`` cell is replaced)."""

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
}


@pytest.mark.parametrize("name", sorted(REDUCED))
def test_notebook_runs(name, tmp_path):
    nb = nbformat.read(REPO / "notebooks" / name, as_version=4)
    params = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(params) == 1, "each notebook has exactly one parameters cell"
    small = REDUCED[name]
    if small is None:
        overrides = ["generations=1", "train_domains.n=2", "heldout_domains.n=1", "eval_every=1", "paths_every=1"]
        overrides += [f"{t}.{k}=40" for t in ("train_domains", "heldout_domains") for k in ("height", "width")]
        small = f"CONFIG = '../configs/quick.toml'\nOVERRIDES = {json.dumps(overrides)}\nRUNS = {str(tmp_path)!r}\nRUN_NAME = 'nb'\nTUNE_ROUNDS = 1"
    params[0].source = small
    for c in nb.cells:
        if c.cell_type == "code":
            assert not c.outputs, f"{name}: outputs must be stripped in git"
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(REPO / "notebooks")}}).execute()
