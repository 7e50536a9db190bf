"""TerCAP on Drake: find stiff objects buried in soft ground by feeling the terrain with a
walking robot's feet (the thesis' Terrain Characterisation Pipeline as a Drake systems diagram).

The package is grouped by stage, each stage a pure numpy/scipy core with a thin LeafSystem:

* ``perception``: localisation (eq. 1), end-effector state observer (eq. 2), contact estimation
  (eq. 3-7), the end-effector state machine (Table 4) and the stiffness extractor (5.4, eq. 8-9);
* ``mapping``: the Gaussian-process stiffness map (6.1-6.3, eq. 10-11) and its scoring;
* ``planning``: the CMA-ES informative path planner (7.1-7.4, eq. 12) and its worker;
* ``locomotion``: the tripod gait controller (7.5, eq. 13-19) and base paths;
* ``robot``: the Daisy's kinematics and model, the simulated plant, terrain and scenarios;
* ``diagrams``: wiring of whole diagrams (the folder ``diagrams/`` of the checkout);
* ``hardware_interface``: the HEBI system, safety and run logs (``hardware_interface/``);
* ``runs``: one simulated or hardware run, its recorders and output files;
* ``cli``: the ``tercap`` command.

Shared vocabulary: ``messages`` (port payloads), ``config`` (typed YAML), ``run_config``.
"""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("tercap-drake")
except _metadata.PackageNotFoundError:  # a checkout used without installing
    __version__ = "0+unknown"
