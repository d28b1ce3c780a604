"""The notebooks in ``notebooks/`` run top to bottom at the tiny scale, save the figures they
promise, and are committed without outputs.

Each notebook reads ``JAXDQN_NOTEBOOK_SCALE`` ("tiny" here, "quick" for a reader, "full") and
saves its figures under ``JAXDQN_NOTEBOOK_FIGURES``; the kernel inherits both from this process.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.image
import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK_DIR = ROOT / "notebooks"
#: The notebooks the issue asks for (the README links every notebook: test below).
EXPECTED = {
    "maze_tabular_vs_dqn.ipynb",
    "reach_vector_vs_image.ipynb",
    "tank_level_control.ipynb",
    "seed_consistency.ipynb",
}
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))


def test_every_promised_notebook_exists():
    assert EXPECTED <= {p.name for p in NOTEBOOKS}


def test_readme_links_every_notebook():
    readme = (ROOT / "README.md").read_text()
    missing = [p.name for p in NOTEBOOKS if f"notebooks/{p.name}" not in readme]
    assert not missing, f"README.md does not link {missing}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_committed_without_outputs(path):
    notebook = nbformat.read(path, as_version=4)
    dirty = [
        i
        for i, cell in enumerate(notebook.cells)
        if cell.cell_type == "code" and (cell.outputs or cell.execution_count is not None)
    ]
    assert not dirty, f"{path.name}: cells {dirty} hold outputs; run `nbstripout {path}`"
    assert "widgets" not in notebook.metadata, f"{path.name}: widget state in the metadata"


# Slow: each notebook reruns, in a kernel, an experiment that another file here already runs
# end to end (test_experiment_*.py, test_seed_consistency.py); `pytest -m slow` (CI runs it)
# runs them.
@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_runs_at_tiny_scale(path, tmp_path, monkeypatch):
    figures = tmp_path / "figures"
    monkeypatch.setenv("JAXDQN_NOTEBOOK_SCALE", "tiny")
    monkeypatch.setenv("JAXDQN_NOTEBOOK_FIGURES", str(figures))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    notebook = nbformat.read(path, as_version=4)
    client = NotebookClient(
        notebook,
        timeout=600,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    )
    client.execute()  # raises CellExecutionError, with the cell and traceback, on any error

    errors = [
        output
        for cell in notebook.cells
        if cell.cell_type == "code"
        for output in cell.outputs
        if output.output_type == "error"
    ]
    assert not errors, json.dumps(errors, default=str)[:2000]
    saved = sorted(figures.glob("*.png"))
    assert saved, f"{path.name} saved no figure under JAXDQN_NOTEBOOK_FIGURES"
    for png in saved:
        image = matplotlib.image.imread(png)
        assert image.ndim == 3 and image.shape[0] > 50 and image.shape[1] > 50, png.name
