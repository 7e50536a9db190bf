"""Where the package's data lives: the Daisy model, materials, scenarios and the stiffness scale
(``tercap_drake.models``, the checkout's ``models/``) and the recorded runs the notebooks and
the measurement model read (``tercap_drake.notebook_data``, the checkout's ``notebooks/data/``).

Stage: shared. Read through importlib.resources, so an installed wheel finds them as a checkout
does.
"""

from __future__ import annotations

import pathlib
from importlib import resources


def _dir(package: str) -> pathlib.Path:
    return pathlib.Path(str(resources.files(package)))


def models_dir() -> pathlib.Path:
    """The model data: ``daisy/daisy.sdf``, ``materials.yaml``, ``scenarios/``, ``stiffness_scale.yaml``."""
    return _dir("tercap_drake.models")


def notebook_data_dir() -> pathlib.Path:
    """Recorded physics runs (footfalls, calibration, an exploration) the notebooks read."""
    return _dir("tercap_drake.notebook_data")
