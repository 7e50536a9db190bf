"""Footfall markers in Meshcat, coloured by stiffness score like the thesis' Fig 25.

Stage: visualisation (writes to a Meshcat scene only). Markers added during a recorded run are
also keyed into the recording, so the HTML replay shows each footfall from the moment it was
measured.
"""

import numpy as np
from pydrake.geometry import Box, Rgba
from pydrake.math import RigidTransform

from tercap_drake.messages import FootholdMeasurement


def rho_color(rho: float, accepted: bool = True) -> tuple[float, float, float]:
    """Thesis Fig 25 colours: rho = 0 (rigid) blue; soft footfalls from pink (stiffer than the
    mattress) to dark red (as soft as the mattress); rejected footfalls grey."""
    if not accepted or not np.isfinite(rho):
        return (0.55, 0.55, 0.55)
    if rho <= 0.0:
        return (0.12, 0.35, 0.95)
    r = float(np.clip(rho, 0.0, 1.0))
    pink, dark = np.array([1.0, 0.72, 0.80]), np.array([0.60, 0.0, 0.05])
    return tuple(pink + r * (dark - pink))


class FootfallMarkers:
    def __init__(self, meshcat, visualizer=None, prefix: str = "/footfalls", size: float = 0.04):
        self.meshcat, self.visualizer, self.prefix, self.size = meshcat, visualizer, prefix, size

    def add(self, m: FootholdMeasurement, t: float) -> None:
        path = f"{self.prefix}/leg{m.leg}/{m.id}"
        r, g, b = rho_color(m.rho, m.accepted)
        h = 0.012 if m.accepted else 0.004
        self.meshcat.SetObject(path, Box(self.size, self.size, h), Rgba(r, g, b, 0.9))
        self.meshcat.SetTransform(path, RigidTransform([m.x, m.y, 0.02]))
        vis = self.visualizer
        if vis is not None:
            try:
                anim = vis.get_mutable_recording()
            except RuntimeError:
                return
            anim.SetProperty(0, path, "visible", False)
            anim.SetProperty(anim.frame(t), path, "visible", True)
