"""Execute the experiment notebooks from their scripts and save them with their outputs:
``python notebooks/run_notebooks.py [NAME ...]`` (all five by default, in order).

Each notebook's source is its jupytext ``py:percent`` script (``notebooks/0*.py``); this reads
the script, runs it top to bottom in a Jupyter kernel with the notebooks folder as the working
folder (figures go to ``notebooks/figures/``, full-mode runs to ``notebooks/runs/``) and writes
the paired ``.ipynb`` with the outputs, so the pair stays in sync (tests/test_notebooks.py checks
it). Full mode unless ``TERCAP_NOTEBOOK_SHORT=1`` is set; ``--short`` runs the short mode without
writing anything (a smoke test, like the tests'). Prints each notebook's wall time.
"""

import argparse
import os
import pathlib
import sys
import tempfile
import time

import jupytext
from nbclient import NotebookClient

HERE = pathlib.Path(__file__).resolve().parent


def scripts(names) -> list[pathlib.Path]:
    if not names:
        return sorted(HERE.glob("0*.py"))
    out = []
    for n in names:
        p = HERE / f"{pathlib.Path(n).stem}.py"
        if not p.is_file():
            raise SystemExit(f"run_notebooks: no notebook script {p}")
        out.append(p)
    return out


def execute(script: pathlib.Path, timeout=None):
    """The notebook of ``script``, executed (cwd: the notebooks folder)."""
    nb = jupytext.read(script)
    NotebookClient(nb, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(script.parent)}}).execute()
    return nb


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="notebooks to run (e.g. 03_stiffness_scale); default all")
    parser.add_argument("--short", action="store_true", help="short mode, outputs discarded")
    args = parser.parse_args(argv)
    if args.short:
        os.environ["TERCAP_NOTEBOOK_SHORT"] = "1"
        tmp = tempfile.mkdtemp(prefix="tercap_notebooks_")
        os.environ.setdefault("TERCAP_FIGURE_DIR", os.path.join(tmp, "figures"))
        os.environ.setdefault("TERCAP_NOTEBOOK_RUNS", os.path.join(tmp, "runs"))
    for script in scripts(args.names):
        t0 = time.time()
        nb = execute(script)
        if not args.short:
            jupytext.write(nb, script.with_suffix(".ipynb"))
        print(f"{script.stem}: {time.time() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
