"""Execute the notebooks in place (full mode unless TERCAP_NOTEBOOK_SHORT=1), saving their
outputs and figures: ``python notebooks/run_notebooks.py [NAME ...]``."""

import pathlib
import sys
import time

import nbformat
from nbclient import NotebookClient

HERE = pathlib.Path(__file__).resolve().parent


def main(names) -> int:
    paths = [HERE / f"{n}.ipynb" for n in names] if names else sorted(HERE.glob("0*.ipynb"))
    for p in paths:
        t0 = time.time()
        nb = nbformat.read(p, as_version=4)
        NotebookClient(nb, timeout=None, kernel_name="python3", resources={"metadata": {"path": str(HERE)}}).execute()
        nbformat.write(nb, p)
        print(f"{p.name}: {time.time() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
