"""Every notebook runs top to bottom in its short mode (issue: notebooks)."""

import pathlib

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((pathlib.Path(__file__).resolve().parents[1] / "notebooks").glob("0*.ipynb"))


def test_all_five_notebooks_exist():
    assert [p.stem for p in NOTEBOOKS] == ["01_static_contact", "02_dynamic_contact", "03_stiffness_scale",
                                          "04_gp_map", "05_informative_planning"]


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_in_short_mode(path, tmp_path, monkeypatch):
    monkeypatch.setenv("TERCAP_NOTEBOOK_SHORT", "1")
    monkeypatch.setenv("TERCAP_FIGURE_DIR", str(tmp_path / "figures"))
    monkeypatch.setenv("TERCAP_NOTEBOOK_RUNS", str(tmp_path / "runs"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    figures = list((tmp_path / "figures").glob("*.png"))
    assert figures, "the notebook saved no figure"
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors
