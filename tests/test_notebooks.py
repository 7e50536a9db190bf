"""The experiment notebooks: each jupytext script (``notebooks/0*.py``, the source) and its executed
``.ipynb`` hold the same cells, and every script runs top to bottom in its short mode."""

import pathlib

import jupytext
import nbformat
import pytest
from nbclient import NotebookClient

HERE = pathlib.Path(__file__).resolve().parents[1] / "notebooks"
NAMES = ["01_static_contact", "02_dynamic_contact", "03_stiffness_scale", "04_gp_map", "05_informative_planning"]


def _cells(nb):
    return [(c.cell_type, c.source.strip()) for c in nb.cells]


def test_all_five_notebooks_exist_as_script_and_notebook():
    assert sorted(p.stem for p in HERE.glob("0*.py")) == NAMES
    assert sorted(p.stem for p in HERE.glob("0*.ipynb")) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_script_and_notebook_are_in_sync(name):
    """python notebooks/run_notebooks.py NAME rewrites the .ipynb from the script; an edit to
    either alone fails here."""
    script = jupytext.read(HERE / f"{name}.py")
    executed = nbformat.read(HERE / f"{name}.ipynb", as_version=4)
    assert _cells(script) == _cells(executed), (
        f"notebooks/{name}.py and .ipynb differ: run `python notebooks/run_notebooks.py {name}`")
    code = [c for c in executed.cells if c.cell_type == "code"]
    assert all(c.get("execution_count") for c in code), f"notebooks/{name}.ipynb is not executed"
    errors = [o for c in code for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors, f"notebooks/{name}.ipynb holds an error output"


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs_in_short_mode(name, tmp_path, monkeypatch):
    monkeypatch.setenv("TERCAP_NOTEBOOK_SHORT", "1")
    monkeypatch.setenv("TERCAP_FIGURE_DIR", str(tmp_path / "figures"))
    monkeypatch.setenv("TERCAP_NOTEBOOK_RUNS", str(tmp_path / "runs"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = jupytext.read(HERE / f"{name}.py")
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(HERE)}}).execute()
    figures = list((tmp_path / "figures").glob("*.png"))
    assert figures, "the notebook saved no figure"
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors


def test_record_exploration_copies_the_run_and_thins_its_path(tmp_path):
    """Notebook 05's full mode makes its exploration the recorded run of short mode: map,
    metrics and footfalls copied, the trajectory thinned to one sample per 0.25 s (the last
    kept); a folder that is not a finished exploration is refused, naming what is missing."""
    import numpy as np

    from tercap_drake.runs import notebooks as nb
    run, dest = tmp_path / "run", tmp_path / "data"
    run.mkdir()
    dest.mkdir()
    with pytest.raises(FileNotFoundError, match="map.npz, metrics.json, footfalls.csv, trajectory.csv"):
        nb.record_exploration(run, dest)
    for name in nb.EXPLORE_RECORD:
        (run / name).write_text(name)
    t = np.round(np.arange(1, 101) * 0.02, 2)      # 0.02 .. 2.0 s
    with open(run / "trajectory.csv", "w") as f:
        f.write("time,x,y,z\n" + "".join(f"{ti},{ti * 0.1},{-ti},0.2\n" for ti in t))
    written = nb.record_exploration(run, dest)
    assert sorted(p.name for p in written) == sorted([*nb.EXPLORE_RECORD.values(), nb.EXPLORE_PATH])
    assert (dest / "explore_metrics.json").read_text() == "metrics.json"
    path = nb.read_path(dest / nb.EXPLORE_PATH)
    assert path[0, 0] == 0.02 and path[-1, 0] == 2.0
    assert np.all(np.diff(np.floor(path[:-1, 0] / 0.25)) == 1)   # one sample per 0.25 s bin
    assert np.allclose(path[:, 1], 0.1 * path[:, 0]) and np.allclose(path[:, 2], -path[:, 0])
